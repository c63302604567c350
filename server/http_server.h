// The HTTP front end (Boost.Beast): the REST/JSON mirror of the gRPC API
// under /v1/ (docs/api.md, /openapi.json), a WebSocket live stream per
// session, the static files of web/, /healthz and /metrics.
//
// Asynchronous on one I/O thread; request handlers that may wait (a frame
// set's result, a session's close, an export) run on a small worker pool, so
// a slow request never stalls the others.
#pragma once

#include <memory>
#include <string>

#include "server/session_manager.h"

namespace voxcap {

struct HttpOptions {
  std::string address = "127.0.0.1:8080";
  std::string web_root;               // static files; empty = none
  std::string token;                  // empty = none
  size_t max_body_bytes = 64 << 20;
  int max_connections = 256;
  int workers = 4;
};

// HTTP status for a status code (INVALID_ARGUMENT -> 400, NOT_FOUND -> 404, ...).
int HttpStatusFor(StatusCode code);

class HttpServer {
 public:
  static StatusOr<std::unique_ptr<HttpServer>> Start(const HttpOptions& options, SessionManager* sessions);
  ~HttpServer();
  int port() const;
  // Stops accepting and closes every connection (WebSockets get a close frame).
  void Shutdown();

  struct Impl;  // public so the connection classes in the .cc can see it

 private:
  explicit HttpServer(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

}  // namespace voxcap
