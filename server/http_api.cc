#include "server/http_api.h"

#include "storage/export.h"

#include <atomic>
#include <climits>
#include <memory>

#include "core/text.h"

namespace voxcap {

namespace {

constexpr http::verb kGet = http::verb::get;
constexpr http::verb kPost = http::verb::post;

std::vector<std::string> Pattern(std::string_view p) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i <= p.size()) {
    const size_t j = std::min(p.find('/', i), p.size());
    out.emplace_back(p.substr(i, j - i));
    i = j + 1;
  }
  return out;
}

bool IsParam(const std::string& seg) {
  return seg.size() >= 2 && seg.front() == '{' && seg.back() == '}';
}

bool PathMatches(const std::vector<std::string>& pattern,
                 const std::vector<std::string>& segments) {
  if (pattern.size() != segments.size()) return false;
  for (size_t k = 0; k < pattern.size(); ++k) {
    if (!IsParam(pattern[k]) && pattern[k] != segments[k]) return false;
  }
  return true;
}

// GET routes answer HEAD too (the headers only, MakeResponse).
bool MethodMatches(http::verb route, http::verb request) {
  return route == request || (route == kGet && request == http::verb::head);
}

template <typename T>
HttpResponse Reply(const StatusOr<T>& x, const HttpRequest& req) {
  return x.ok() ? JsonResponse(*x, req) : ErrorResponse(x.status(), req);
}

}  // namespace

HttpApi::HttpApi(SessionManager* sessions, size_t max_body_bytes, Post post)
    : sessions_(sessions), max_body_bytes_(max_body_bytes), post_(std::move(post)) {
  const std::string s = "v1/sessions/{session}";
  routes_ = {
      {kGet, Pattern("v1/sessions"), &HttpApi::ListSessions},
      {kPost, Pattern("v1/sessions"), &HttpApi::CreateSession},
      {kGet, Pattern(s), &HttpApi::GetSession},
      {kPost, Pattern(s + "/close"), &HttpApi::CloseSession},
      {kPost, Pattern(s + "/resume"), &HttpApi::ResumeSession},
      {kPost, Pattern(s + "/background"), &HttpApi::UploadBackground},
      {kPost, Pattern(s + "/frames"), nullptr, &HttpApi::SubmitFrames},
      {kGet, Pattern(s + "/tracks"), &HttpApi::ListTracks},
      {kGet, Pattern(s + "/tracks/{track}/poses"), &HttpApi::GetPoses},
      {kGet, Pattern(s + "/presence"), &HttpApi::GetPresence},
      {kGet, Pattern(s + "/events"), &HttpApi::ListEvents},
      {kGet, Pattern(s + "/export"), &HttpApi::Export},
  };
}

void HttpApi::Handle(const HttpRequest& req, const Target& t, Done done) const {
  std::string allow;  // methods of the routes whose path matches
  for (const Route& r : routes_) {
    if (!PathMatches(r.pattern, t.segments)) continue;
    if (!MethodMatches(r.method, req.method())) {
      if (!allow.empty()) allow += ", ";
      allow += std::string(http::to_string(r.method));
      if (r.method == kGet) allow += ", HEAD";
      continue;
    }
    Call c{req, t, 0, {}};
    for (size_t k = 0; k < r.pattern.size(); ++k) {
      if (r.pattern[k] == "{session}") {
        StatusOr<int64_t> id = ParseInt("session id", t.segments[k]);
        if (!id.ok()) return done(ErrorResponse(id.status(), req));
        c.session = *id;
      } else if (IsParam(r.pattern[k])) {
        c.params.push_back(&t.segments[k]);
      }
    }
    if (r.async) return (this->*r.async)(c, std::move(done));
    return done((this->*r.handler)(c));
  }
  if (!allow.empty()) return done(MethodNotAllowed(req, t, allow));
  done(ErrorResponse(NotFoundError("no API at " + Printable(t.path)), req));
}

HttpResponse HttpApi::ListSessions(const Call& c) const {
  return Reply(sessions_->List(), c.req);
}

HttpResponse HttpApi::CreateSession(const Call& c) const {
  pb::CreateSessionRequest r;
  Status st = FromJson(c.req.body(), &r);
  if (!st.ok()) return ErrorResponse(st, c.req);
  return Reply(sessions_->Create(r), c.req);
}

HttpResponse HttpApi::GetSession(const Call& c) const {
  return Reply(sessions_->Get(c.session), c.req);
}
HttpResponse HttpApi::CloseSession(const Call& c) const {
  return Reply(sessions_->Close(c.session), c.req);
}
HttpResponse HttpApi::ResumeSession(const Call& c) const {
  return Reply(sessions_->Resume(c.session), c.req);
}

HttpResponse HttpApi::UploadBackground(const Call& c) const {
  pb::BackgroundUpload up;
  Status st = FromJson(c.req.body(), &up);
  if (!st.ok()) return ErrorResponse(st, c.req);
  StatusOr<std::shared_ptr<LiveSession>> live = sessions_->Live(c.session);
  if (!live.ok()) return ErrorResponse(live.status(), c.req);
  std::vector<pb::FrameSet> frames(up.frame_sets().begin(), up.frame_sets().end());
  st = (*live)->SetBackground(frames);
  if (!st.ok()) return ErrorResponse(st, c.req);
  pb::BackgroundSummary out;
  out.set_session_id(c.session);
  out.set_frames(static_cast<int32_t>(frames.size()));
  return JsonResponse(out, c.req);
}

namespace {

// One POST /frames in flight: offered to the session (again when a full
// queue has room), answered when its result is stored. No thread waits for
// it: the session calls back.
struct FrameUpload : std::enable_shared_from_this<FrameUpload> {
  HttpRequest head;  // the request's version, keep-alive and method, for the answer
  HttpApi::Done done;
  HttpApi::Post post;
  std::shared_ptr<LiveSession> live;
  std::shared_ptr<ResultQueue> sink = std::make_shared<ResultQueue>();
  pb::FrameSet frames;
  std::atomic<bool> answered{false};

  void Start() {
    // The notify keeps the upload alive until it is answered (Answer clears it).
    sink->SetNotify([self = shared_from_this()] { self->OnResult(); });
    sink->Finish();  // one frame set: nothing more is expected after it
    Offer();
  }
  void Offer() {
    auto self = shared_from_this();
    // Called under the session's lock when room frees: only posts.
    StatusOr<bool> accepted = live->Offer(frames, sink, [self] { self->post([self] { self->Offer(); }); });
    if (!accepted.ok()) Answer(ErrorResponse(accepted.status(), head));
    // accepted: OnResult answers; not yet: Offer runs again when there is room.
  }
  void OnResult() {
    ResultPtr r;
    if (!sink->Pop(&r)) {  // never waits here: a result was pushed, or the frame set was dropped
      return Answer(ErrorResponse(Status(StatusCode::kAborted, "the frame set was dropped (drop-oldest session)"), head));
    }
    if (r->has_error() && r->error().code() != 0) {
      return Answer(ErrorResponse(Status(static_cast<StatusCode>(r->error().code()),
                                         "frame " + std::to_string(r->frame()) + ": " + r->error().message()),
                                  head));
    }
    Answer(JsonResponse(*r, head));
  }
  void Answer(HttpResponse res) {
    if (answered.exchange(true)) return;
    HttpApi::Done d = std::move(done);
    sink->SetNotify(nullptr);  // breaks the cycle through the notify
    d(std::move(res));
  }
};

}  // namespace

void HttpApi::SubmitFrames(const Call& c, Done done) const {
  auto up = std::make_shared<FrameUpload>();
  up->head.version(c.req.version());
  up->head.keep_alive(c.req.keep_alive());
  up->head.method(c.req.method());
  Status st = FromJson(c.req.body(), &up->frames);
  if (!st.ok()) return done(ErrorResponse(st, c.req));
  StatusOr<std::shared_ptr<LiveSession>> live = sessions_->Live(c.session);
  if (!live.ok()) return done(ErrorResponse(live.status(), c.req));
  up->frames.set_session_id(c.session);
  up->live = std::move(*live);
  up->done = std::move(done);
  up->post = post_;
  up->Start();
}

HttpResponse HttpApi::ListTracks(const Call& c) const {
  pb::ListTracksRequest r;
  r.set_session_id(c.session);
  return Reply(sessions_->Tracks(r), c.req);
}


// The GETs below mirror their gRPC requests: the query's keys are the
// request's fields (QueryToMessage).
template <typename Request>
StatusOr<Request> FromQuery(const HttpApi::Call& c) {
  Request r;
  VOXCAP_RETURN_IF_ERROR(QueryToMessage(c.t, &r));
  r.set_session_id(c.session);
  return r;
}

HttpResponse HttpApi::GetPoses(const Call& c) const {
  StatusOr<pb::GetPosesRequest> r = FromQuery<pb::GetPosesRequest>(c);
  if (!r.ok()) return ErrorResponse(r.status(), c.req);
  StatusOr<int64_t> track = ParseInt("track", *c.params[0]);
  if (!track.ok()) return ErrorResponse(track.status(), c.req);
  if (*track < INT32_MIN || *track > INT32_MAX) return ErrorResponse(InvalidArgumentError("track: out of range"), c.req);
  r->set_track(static_cast<int32_t>(*track));
  return Reply(sessions_->Poses(*r), c.req);
}

HttpResponse HttpApi::GetPresence(const Call& c) const {
  StatusOr<pb::GetPresenceRequest> r = FromQuery<pb::GetPresenceRequest>(c);
  return r.ok() ? Reply(sessions_->Presence(*r), c.req) : ErrorResponse(r.status(), c.req);
}

HttpResponse HttpApi::ListEvents(const Call& c) const {
  StatusOr<pb::ListEventsRequest> r = FromQuery<pb::ListEventsRequest>(c);
  return r.ok() ? Reply(sessions_->Events(*r), c.req) : ErrorResponse(r.status(), c.req);
}

HttpResponse HttpApi::Export(const Call& c) const {
  const auto f = c.t.query.find("format");
  StatusOr<ExportFormat> format = ParseExportFormat(f == c.t.query.end() ? "" : f->second);
  if (!format.ok()) return ErrorResponse(format.status(), c.req);
  StatusOr<int64_t> track = QueryInt(c.t, "track", 0);
  if (!track.ok()) return ErrorResponse(track.status(), c.req);
  if (*track < 0 || *track > INT32_MAX) return ErrorResponse(InvalidArgumentError("track: out of range"), c.req);
  StatusOr<ExportInfo> info = DescribeExport(c.session, static_cast<int>(*track), *format);
  if (!info.ok()) return ErrorResponse(info.status(), c.req);
  std::string body;
  Status st = WriteExport(*sessions_->store(), c.session, static_cast<int>(*track), *format,
                          [&](const std::string& chunk) {
                            body += chunk;
                            return body.size() <= max_body_bytes_ * 4;
                          });
  if (!st.ok()) return ErrorResponse(st, c.req);
  HttpResponse res = MakeResponse(200, std::move(body), info->content_type, c.req);
  res.set(http::field::content_disposition, "attachment; filename=\"" + info->filename + "\"");
  return res;
}

}  // namespace voxcap
