// voxcap-server: the capture service (docs/server.md).
#include <csignal>
#include <cstdlib>
#include <iostream>

#include <CLI/CLI.hpp>

#include "server/log.h"
#include "server/server.h"

int main(int argc, char** argv) {
  voxcap::ServerOptions o;
  o.codebook_path = VOXCAP_DEFAULT_CODEBOOK;
  o.web_root = VOXCAP_DEFAULT_WEB_ROOT;
  CLI::App app{"voxcap-server: markerless multi-person 3D pose capture over gRPC and HTTP"};
  app.add_option("--grpc", o.grpc_address, "gRPC listen address (host:port; port 0 = any free port)")
      ->capture_default_str();
  app.add_option("--http", o.http_address, "HTTP/WebSocket listen address (empty = off)")
      ->capture_default_str();
  app.add_option("--db", o.db_path, "SQLite database file")->capture_default_str();
  app.add_option("--codebook", o.codebook_path, "pose codebook (empty = no skeletons)")
      ->capture_default_str();
  app.add_option("--web-root", o.web_root, "directory of static files served at / (empty = none)")
      ->capture_default_str();
  app.add_option("--token", o.token, "API token every call must carry (or set VOXCAP_TOKEN)");
  app.add_flag("--allow-insecure-remote", o.allow_insecure_remote,
               "allow a non-loopback address without a token or without TLS");
  app.add_option("--tls-cert", o.tls_cert, "TLS certificate chain (PEM) for gRPC and HTTP/WebSocket");
  app.add_option("--tls-key", o.tls_key, "TLS private key (PEM)");
  app.add_option("--tls-client-ca", o.tls_client_ca,
                 "CA certificate (PEM) client certificates must be signed by (mutual TLS)");
  app.add_option("--max-message-bytes", o.max_message_bytes, "largest gRPC message / HTTP body")
      ->capture_default_str();
  app.add_option("--grpc-window-bytes", o.grpc_stream_window_bytes,
                 "HTTP/2 receive window per stream (0 = gRPC's adaptive window)")
      ->capture_default_str();
  app.add_option("--max-streams", o.streams.max_streams,
                 "long-lived gRPC calls at once (streams, uploads, subscriptions, exports)")
      ->capture_default_str();
  app.add_option("--stream-idle-ms", o.streams.idle_timeout_ms,
                 "cancel a frame or background stream that sends nothing for this long")
      ->capture_default_str();
  app.add_option("--grpc-threads", o.streams.workers,
                 "threads for the blocking work of gRPC calls (storage, sessions, decoding); calls beyond wait")
      ->capture_default_str();
  app.add_option("--http-connections", o.http_max_connections,
                 "HTTP connections at once (the idlest is closed to admit a new one)")
      ->capture_default_str();
  app.add_option("--http-header-timeout-ms", o.http_header_timeout_ms,
                 "time to receive a request's headers (idle keep-alive included)")
      ->capture_default_str();
  app.add_option("--max-sessions", o.limits.max_sessions, "open sessions at once")->capture_default_str();
  app.add_option("--checkpoint-frames", o.limits.session.checkpoint_frames,
                 "a session checkpoint at least this often (frames), and whenever someone enters or leaves")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--max-subscribers", o.limits.session.max_subscribers, "live subscribers per session")
      ->capture_default_str();
  app.add_option("--queue-depth", o.limits.session.default_queue_depth,
                 "frame sets a session queues before stage 1 (default for new sessions)")
      ->capture_default_str();
  app.add_option("--batch-frames", o.storage.batch_frames, "frames per SQLite transaction (at most)")
      ->capture_default_str();
  app.add_option("--batch-ms", o.storage.batch_ms, "longest wait for a batch to fill")
      ->capture_default_str();
  std::string memory_budget;
  app.add_option("--memory-budget", memory_budget,
                 "memory the whole server may use, e.g. 8G (default: 75% of the machine's)");
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (voxcap::Status s = voxcap::InitLog(log_level); !s.ok()) {
    std::cerr << "voxcap-server: --log-level: " << s.message() << "\n";
    return 1;
  }
  if (!memory_budget.empty()) {
    auto bytes = voxcap::ParseBytes(memory_budget);
    if (!bytes.ok()) {
      std::cerr << "voxcap-server: --memory-budget: " << bytes.status().message() << "\n";
      return 1;
    }
    o.memory_budget = *bytes;
  }
  if (o.token.empty()) {
    if (const char* t = std::getenv("VOXCAP_TOKEN")) o.token = t;
  }

  // Signals are taken synchronously by this thread (sigwait), so shutdown
  // runs in normal code, not in a handler.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto server = voxcap::VoxcapServer::Start(o);
  if (!server.ok()) {
    voxcap::LogFailure("start_failed", server.status());
    std::cerr << "voxcap-server: " << server.status().ToString() << "\n";
    return 1;
  }
  // The listening lines and then `ready` (the last start-up line): scripts
  // and tests wait for "database" and read the ports from "gRPC on host:port".
  const std::string host = o.grpc_address.substr(0, o.grpc_address.rfind(':'));
  voxcap::LogInfo("gRPC on " + host + ":" + std::to_string((*server)->grpc_port()),
                  {{"tls", o.tls_cert.empty() ? "off" : "on"}});
  if (!o.http_address.empty() && (*server)->http_port() > 0) {
    const std::string hh = o.http_address.substr(0, o.http_address.rfind(':'));
    voxcap::LogInfo("HTTP on " + hh + ":" + std::to_string((*server)->http_port()),
                    {{"web_root", o.web_root.empty() ? "none" : o.web_root}});
  }
  voxcap::LogInfo("ready", {{"database", o.db_path},
                            {"token", o.token.empty() ? "none" : "required"},
                            {"memory_budget", voxcap::FormatBytes((*server)->budget().total())},
                            {"memory_used", voxcap::FormatBytes((*server)->budget().used())},
                            {"codebook", o.codebook_path.empty() ? "none" : o.codebook_path}});
  int sig = 0;
  sigwait(&signals, &sig);
  voxcap::LogInfo("shutdown", {{"signal", std::to_string(sig)}, {"action", "draining sessions"}});
  (*server)->Shutdown();
  voxcap::LogInfo("stopped");
  return 0;
}
