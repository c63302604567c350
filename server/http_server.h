// The HTTP front end (Boost.Beast): the REST/JSON mirror of the gRPC API
// under /v1/ (docs/api.md, /openapi.json), a WebSocket live stream per
// session, the static files of web/, /healthz and /metrics.
//
// Asynchronous on one I/O thread; request handlers that may wait (a frame
// set's result, a session's close, an export) run on a small worker pool, so
// a slow request never stalls the others.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "server/memory_budget.h"
#include "server/session_manager.h"

namespace voxcap {

struct HttpOptions {
  std::string address = "127.0.0.1:8080";
  std::string web_root;               // static files; empty = none
  std::string token;                  // empty = none
  size_t max_body_bytes = 64 << 20;
  uint32_t max_header_bytes = 16 << 10;  // request line + headers
  // Connections at once; at the cap the one that has waited longest for a
  // request is closed to make room (only when all are busy is one refused).
  int max_connections = 256;
  int header_timeout_ms = 10000;  // to receive a request's headers (idle keep-alive included)
  int body_timeout_ms = 120000;   // to receive its body
  // Charged twice a request's body (the body, then its parsed form) from its
  // headers until its answer is written; null = no budget.
  MemoryBudget* budget = nullptr;
  // TLS (HTTPS and WSS) when a certificate chain and key are given (PEM
  // files); with a client CA, every client must present a certificate it
  // signed (mutual TLS).
  std::string tls_cert_file, tls_key_file, tls_client_ca_file;
  int workers = 4;
  // INVALID_ARGUMENT naming the first field out of range.
  Status Check() const;
};

// The file a static request names: `segments` (percent-decoded path parts)
// under the canonical `root`, with symlinks resolved; NOT_FOUND for anything
// that is not a regular file inside the root (dot segments, encoded
// separators, NUL, hidden names, links that leave the root).
StatusOr<std::filesystem::path> ResolveStaticPath(const std::filesystem::path& root,
                                                  const std::vector<std::string>& segments);


class HttpServer {
 public:
  static StatusOr<std::unique_ptr<HttpServer>> Start(const HttpOptions& options, SessionManager* sessions);
  ~HttpServer();
  int port() const;
  // Stops accepting and closes every connection (WebSockets get a close frame).
  void Shutdown();
  // Answers one raw HTTP/1.1 request as a connection would (same parser
  // limits, same routes) and returns the serialised response; "" when the
  // bytes are not one complete request. For the HTTP fuzzer.
  std::string Respond(std::string_view request);

  struct Impl;  // public so the connection classes in the .cc can see it

 private:
  explicit HttpServer(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

}  // namespace voxcap
