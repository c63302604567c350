#include "server/http_api.h"

#include "storage/export.h"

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

HttpApi::HttpApi(SessionManager* sessions, size_t max_body_bytes)
    : sessions_(sessions), max_body_bytes_(max_body_bytes) {
  const std::string s = "v1/sessions/{session}";
  routes_ = {
      {kGet, Pattern("v1/sessions"), &HttpApi::ListSessions},
      {kPost, Pattern("v1/sessions"), &HttpApi::CreateSession},
      {kGet, Pattern(s), &HttpApi::GetSession},
      {kPost, Pattern(s + "/close"), &HttpApi::CloseSession},
      {kPost, Pattern(s + "/resume"), &HttpApi::ResumeSession},
      {kPost, Pattern(s + "/background"), &HttpApi::UploadBackground},
      {kPost, Pattern(s + "/frames"), &HttpApi::SubmitFrames},
      {kGet, Pattern(s + "/tracks"), &HttpApi::ListTracks},
      {kGet, Pattern(s + "/tracks/{track}/poses"), &HttpApi::GetPoses},
      {kGet, Pattern(s + "/presence"), &HttpApi::GetPresence},
      {kGet, Pattern(s + "/events"), &HttpApi::ListEvents},
      {kGet, Pattern(s + "/export"), &HttpApi::Export},
  };
}

HttpResponse HttpApi::Handle(const HttpRequest& req, const Target& t) const {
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
        if (!id.ok()) return ErrorResponse(id.status(), req);
        c.session = *id;
      } else if (IsParam(r.pattern[k])) {
        c.params.push_back(&t.segments[k]);
      }
    }
    return (this->*r.handler)(c);
  }
  if (!allow.empty()) return MethodNotAllowed(req, t, allow);
  return ErrorResponse(NotFoundError("no API at " + Printable(t.path)), req);
}

HttpResponse HttpApi::ListSessions(const Call& c) const {
  StatusOr<std::vector<pb::Session>> all = sessions_->List();
  if (!all.ok()) return ErrorResponse(all.status(), c.req);
  pb::ListSessionsResponse out;
  for (pb::Session& x : *all) *out.add_sessions() = std::move(x);
  return JsonResponse(out, c.req);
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

HttpResponse HttpApi::SubmitFrames(const Call& c) const {
  pb::FrameSet fs;
  Status st = FromJson(c.req.body(), &fs);
  if (!st.ok()) return ErrorResponse(st, c.req);
  StatusOr<std::shared_ptr<LiveSession>> live = sessions_->Live(c.session);
  if (!live.ok()) return ErrorResponse(live.status(), c.req);
  fs.set_session_id(c.session);
  auto sink = std::make_shared<ResultQueue>();
  st = (*live)->Submit(std::move(fs), sink);
  if (!st.ok()) return ErrorResponse(st, c.req);
  sink->Finish();
  ResultPtr r;
  if (!sink->Pop(&r)) {
    return ErrorResponse(
        Status(StatusCode::kAborted, "the frame set was dropped (drop-oldest session)"), c.req);
  }
  if (r->has_error() && r->error().code() != 0) {
    return ErrorResponse(
        Status(static_cast<StatusCode>(r->error().code()),
               "frame " + std::to_string(r->frame()) + ": " + r->error().message()),
        c.req);
  }
  return JsonResponse(*r, c.req);
}

HttpResponse HttpApi::ListTracks(const Call& c) const {
  pb::ListTracksRequest r;
  r.set_session_id(c.session);
  return Reply(sessions_->Tracks(r), c.req);
}

HttpResponse HttpApi::GetPoses(const Call& c) const {
  pb::GetPosesRequest r;
  r.set_session_id(c.session);
  StatusOr<int64_t> track = ParseInt("track", *c.params[0]);
  StatusOr<int64_t> from = QueryInt(c.t, "from_us", 0), to = QueryInt(c.t, "to_us", 0),
                    size = QueryInt(c.t, "page_size", 0);
  for (const Status& e : {track.status(), from.status(), to.status(), size.status()}) {
    if (!e.ok()) return ErrorResponse(e, c.req);
  }
  r.set_track(static_cast<int32_t>(*track));
  r.set_from_us(*from);
  r.set_to_us(*to);
  r.set_page_size(static_cast<int32_t>(*size));
  if (auto p = c.t.query.find("page_token"); p != c.t.query.end()) r.set_page_token(p->second);
  return Reply(sessions_->Poses(r), c.req);
}

HttpResponse HttpApi::GetPresence(const Call& c) const {
  pb::GetPresenceRequest r;
  r.set_session_id(c.session);
  StatusOr<int64_t> track = QueryInt(c.t, "track", 0), gap = QueryInt(c.t, "max_gap_frames", 0);
  if (!track.ok()) return ErrorResponse(track.status(), c.req);
  if (!gap.ok()) return ErrorResponse(gap.status(), c.req);
  r.set_track(static_cast<int32_t>(*track));
  r.set_max_gap_frames(static_cast<int32_t>(*gap));
  return Reply(sessions_->Presence(r), c.req);
}

HttpResponse HttpApi::ListEvents(const Call& c) const {
  pb::ListEventsRequest r;
  r.set_session_id(c.session);
  StatusOr<int64_t> from = QueryInt(c.t, "from_us", 0), to = QueryInt(c.t, "to_us", 0);
  if (!from.ok()) return ErrorResponse(from.status(), c.req);
  if (!to.ok()) return ErrorResponse(to.status(), c.req);
  r.set_from_us(*from);
  r.set_to_us(*to);
  return Reply(sessions_->Events(r), c.req);
}

HttpResponse HttpApi::Export(const Call& c) const {
  const auto f = c.t.query.find("format");
  StatusOr<ExportFormat> format = ParseExportFormat(f == c.t.query.end() ? "" : f->second);
  if (!format.ok()) return ErrorResponse(format.status(), c.req);
  StatusOr<int64_t> track = QueryInt(c.t, "track", 0);
  if (!track.ok()) return ErrorResponse(track.status(), c.req);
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
