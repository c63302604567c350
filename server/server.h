// One voxcap server process: the store, the codebook, the sessions, and the
// front ends (gRPC with health + reflection; HTTP/WebSocket), with graceful
// shutdown (stop accepting, drain every session, commit the store).
//
//   ServerOptions o;  o.grpc_address = "127.0.0.1:0";
//   auto server = VoxcapServer::Start(o);
//   std::cout << (*server)->grpc_port();
//   (*server)->Shutdown();
#pragma once

#include <memory>
#include <string>

#include "server/grpc_service.h"
#include "server/memory_budget.h"
#include "server/session_manager.h"
#include "storage/sqlite_store.h"

namespace voxcap {

struct ServerOptions {
  std::string grpc_address = "127.0.0.1:50051";
  std::string http_address = "127.0.0.1:8080";  // empty = no HTTP front end
  std::string db_path = "voxcap.db";
  std::string codebook_path;  // empty = no skeletons
  std::string web_root;       // static files served at / (empty = none)
  std::string token;          // API token; empty = none
  // Beyond loopback the server needs a token and TLS (the token must never
  // cross a network in clear); this allows either to be missing.
  bool allow_insecure_remote = false;
  // TLS for gRPC and HTTP/WebSocket (PEM files); with a client CA, mutual TLS.
  std::string tls_cert, tls_key, tls_client_ca;
  int max_message_bytes = 64 << 20;    // one gRPC message or HTTP body
  int grpc_shutdown_grace_ms = 5000;   // streams still open after this are cancelled
  int grpc_stream_window_bytes = 1 << 20;  // HTTP/2 receive window per stream (0 = gRPC's adaptive)
  ServerLimits limits;
  StreamLimits streams;       // long-lived gRPC calls: cap and idle timeout
  int grpc_max_streams_per_connection = 100;
  int http_max_connections = 256;
  int http_header_timeout_ms = 10000;
  // Bytes the whole process may use (0 = 75% of the machine's memory):
  // what the server holds at start, gRPC's transport buffers (a quarter of
  // the budget, capped at 2 GiB), HTTP bodies, sessions, queued frame sets
  // and background uploads are all charged to it.
  int64_t memory_budget = 0;
  // Results go to their uploader only once committed, so the batch wait is
  // part of every frame's latency: 5 ms here (the store's own default, 100 ms,
  // suits bulk loads). Under load batches still fill up to batch_frames.
  SqliteOptions storage = {.batch_frames = 30, .batch_ms = 5, .queue_limit = 1024};
  // Every field against its range and the others (TLS files in pairs, a
  // token of safe characters, a token and TLS beyond loopback, streams below
  // threads); INVALID_ARGUMENT or FAILED_PRECONDITION naming the flag.
  Status Check() const;
};

// True for 127.0.0.0/8, ::1 and "localhost" (host part of host:port).
bool IsLoopbackAddress(const std::string& host_port);

class VoxcapServer {
 public:
  static StatusOr<std::unique_ptr<VoxcapServer>> Start(const ServerOptions& options);
  ~VoxcapServer();

  int grpc_port() const;
  int http_port() const;
  SessionManager& sessions();
  const MemoryBudget& budget() const;
  // Stop accepting, drain, commit. Safe to call twice.
  void Shutdown();

 private:
  struct Impl;
  explicit VoxcapServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace voxcap
