// The REST mirror of the gRPC API under /v1/ (docs/api.md, /openapi.json),
// as a route table: each route is a method, a path pattern and a handler,
// so the set of routes reads in one place and a path that exists with
// another method is answered 405 with the methods it has.
//
//   HttpApi api(sessions, max_body_bytes);
//   HttpResponse res = api.Handle(req, ParseTarget(req.target()));
#pragma once

#include "server/http_message.h"
#include "server/session_manager.h"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace voxcap {

class HttpApi {
 public:
  // Runs a piece of work later on another thread (the HTTP worker pool).
  using Post = std::function<void(std::function<void()>)>;
  // `max_body_bytes`: an export answered in one body is refused past 4x this.
  HttpApi(SessionManager* sessions, size_t max_body_bytes, Post post);

  // The answer, given to `done` once (on any thread). `t.segments[0]` is
  // "v1". Handlers run on the calling thread and may take a while (a close
  // drains its session), so call this off the I/O thread; a frame upload
  // never waits in it: it is answered from the session's thread when its
  // result is stored, and waits for room in a full queue without a thread.
  using Done = std::function<void(HttpResponse)>;
  void Handle(const HttpRequest& req, const Target& t, Done done) const;

  // One request as a handler sees it: the session id of the path when the
  // route has one, the other path parameters in order.
  struct Call {
    const HttpRequest& req;
    const Target& t;
    int64_t session = 0;
    std::vector<const std::string*> params;
  };
  using Handler = HttpResponse (HttpApi::*)(const Call&) const;
  using AsyncHandler = void (HttpApi::*)(const Call&, Done) const;
  struct Route {
    http::verb method;
    // "v1/sessions/{session}/tracks/{track}/poses": "{session}" is parsed as
    // the session id (400 when it is not an integer), other "{...}" are
    // passed on as they are.
    std::vector<std::string> pattern;
    Handler handler = nullptr;    // answers at once ...
    AsyncHandler async = nullptr;  // ... or later, through `done`
  };

 private:
  HttpResponse ListSessions(const Call& c) const;
  HttpResponse CreateSession(const Call& c) const;
  HttpResponse GetSession(const Call& c) const;
  HttpResponse CloseSession(const Call& c) const;
  HttpResponse ResumeSession(const Call& c) const;
  HttpResponse UploadBackground(const Call& c) const;
  void SubmitFrames(const Call& c, Done done) const;
  HttpResponse ListTracks(const Call& c) const;
  HttpResponse GetPoses(const Call& c) const;
  HttpResponse GetPresence(const Call& c) const;
  HttpResponse ListEvents(const Call& c) const;
  HttpResponse Export(const Call& c) const;

  SessionManager* sessions_;
  size_t max_body_bytes_;
  Post post_;
  std::vector<Route> routes_;
};

}  // namespace voxcap
