#include "server/session_manager.h"

#include <google/protobuf/util/json_util.h>

#include <charconv>
#include <climits>

#include "core/joints.h"
#include "core/text.h"
#include "server/convert.h"
#include "server/log.h"

namespace voxcap {

namespace {

constexpr int kDefaultPageSize = 500;
constexpr int kMaxPageSize = 10000;

int64_t EndOfTime(int64_t to_us) { return to_us == 0 ? INT64_MAX : to_us; }

// The CreateSessionRequest a stored session was made with, rig included.
StatusOr<pb::CreateSessionRequest> StoredRequest(const SessionRecord& record) {
  pb::CreateSessionRequest request;
  google::protobuf::util::JsonParseOptions po;
  po.ignore_unknown_fields = true;
  if (!google::protobuf::util::JsonStringToMessage(record.options_json, &request, po).ok()) {
    return DataLossError("session " + std::to_string(record.id) + ": stored options are not readable");
  }
  request.set_rig(record.rig);
  return request;
}

}  // namespace

SessionManager::SessionManager(Store* store, std::shared_ptr<const Codebook> codebook,
                               const ServerLimits& limits, Metrics* metrics, MemoryBudget* budget)
    : store_(store), codebook_(std::move(codebook)), limits_(limits), metrics_(metrics), budget_(budget) {}

SessionManager::~SessionManager() { Shutdown(); }

Status ServerLimits::Check() const {
  if (max_sessions < 1) return InvalidArgumentError("max_sessions is " + std::to_string(max_sessions) + " (at least 1)");
  return session.Check();
}

StatusOr<pb::Session> SessionManager::Create(const pb::CreateSessionRequest& request) {
  if (!request.name().empty()) {
    if (std::string bad = CheckName(request.name(), kMaxSessionNameBytes); !bad.empty()) {
      return InvalidArgumentError("name: " + bad);
    }
  }
  VOXCAP_ASSIGN_OR_RETURN(Rig rig, RigFromRequest(request));
  // What is stored: the request without the rig (the rig has its own column).
  pb::CreateSessionRequest stored = request;
  stored.clear_rig();
  std::string options_json;
  google::protobuf::util::JsonPrintOptions jo;
  jo.preserve_proto_field_names = true;
  if (!google::protobuf::util::MessageToJsonString(stored, &options_json, jo).ok()) {
    return InternalError("session options: cannot encode");
  }
  // The pipeline is built before anything is stored (a bad rig or volume leaves no trace).
  VOXCAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveSession> live, Build(request, rig));
  SessionRecord rec;
  rec.name = request.name();
  rec.rig = request.rig();
  rec.options_json = options_json;
  VOXCAP_ASSIGN_OR_RETURN(int64_t id, store_->CreateSession(rec));
  live->set_id(id);
  {
    std::lock_guard<std::mutex> l(mu_);
    live_[id] = live;
  }
  metrics_->sessions_created.fetch_add(1, std::memory_order_relaxed);
  const Volume& v = *rig.volume;
  LogInfo("session_open", {{"id", std::to_string(id)},
                           {"name", request.name()},
                           {"cameras", std::to_string(rig.cameras.size())},
                           {"volume", std::to_string(v.dims[0]) + "x" + std::to_string(v.dims[1]) + "x" +
                                          std::to_string(v.dims[2])},
                           {"voxel_m", std::to_string(v.voxel_size)}});
  return Get(id);
}

StatusOr<std::shared_ptr<LiveSession>> SessionManager::Build(const pb::CreateSessionRequest& request,
                                                            const Rig& rig) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (shut_down_) return UnavailableError("the server is shutting down");
    if (static_cast<int>(live_.size()) >= limits_.max_sessions) {
      metrics_->requests_refused.fetch_add(1, std::memory_order_relaxed);
      return ResourceExhaustedError(std::to_string(live_.size()) +
                                    " sessions are open (the server's limit); close one first");
    }
  }
  // The session's memory is reserved before anything is built (a session
  // that does not fit costs nothing).
  MemoryBudget::Lease lease;
  if (budget_) {
    const int64_t need = CapturePipeline::EstimateBytes(rig, LiveSession::kInFlight);
    StatusOr<MemoryBudget::Lease> l = budget_->Reserve(
        need, "a session of " + std::to_string(rig.cameras.size()) + " cameras and " +
                  std::to_string(rig.volume->NumVoxels()) + " voxels");
    if (!l.ok()) {
      metrics_->requests_refused.fetch_add(1, std::memory_order_relaxed);
      return l.status();
    }
    lease = std::move(*l);
  }
  return LiveSession::Create(request, rig, codebook_, store_, metrics_, limits_.session, budget_,
                             std::move(lease));
}

StatusOr<pb::Session> SessionManager::Resume(int64_t id) {
  std::lock_guard<std::mutex> one(resume_mu_);
  {
    std::lock_guard<std::mutex> l(mu_);
    if (shut_down_) return UnavailableError("the server is shutting down");
  }
  if (Live(id).ok()) return Get(id);  // open already: nothing to do
  VOXCAP_ASSIGN_OR_RETURN(SessionRecord rec, store_->GetSession(id));
  const std::string name = "session " + std::to_string(id);
  if (rec.closed) {
    return FailedPreconditionError(name + " was closed by a client; its history is kept, but it "
                                          "cannot capture again");
  }
  VOXCAP_ASSIGN_OR_RETURN(pb::CreateSessionRequest request, StoredRequest(rec));
  StatusOr<Rig> rig = RigFromRequest(request);
  if (!rig.ok()) return rig.status().WithPrefix(name + ": the stored rig");
  VOXCAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveSession> live, Build(request, *rig));
  live->set_id(id);
  VOXCAP_ASSIGN_OR_RETURN(std::vector<std::string> background, store_->Background(id));
  StatusOr<CheckpointRecord> checkpoint = store_->Checkpoint(id);
  if (!checkpoint.ok() && checkpoint.status().code() != StatusCode::kNotFound) return checkpoint.status();
  // Ids already in the history are never handed out again.
  VOXCAP_ASSIGN_OR_RETURN(std::vector<TrackRecord> tracks, store_->Tracks(id));
  VOXCAP_ASSIGN_OR_RETURN(std::vector<EventRecord> events, store_->Events(id, INT64_MIN, INT64_MAX));
  int next_id = 1;
  for (const TrackRecord& t : tracks) next_id = std::max(next_id, t.track + 1);
  for (const EventRecord& e : events) next_id = std::max({next_id, e.track + 1, e.other + 1});
  VOXCAP_ASSIGN_OR_RETURN(int64_t last_frame, store_->LastFrame(id));
  VOXCAP_RETURN_IF_ERROR(
      live->Resume(background, checkpoint.ok() ? &*checkpoint : nullptr, next_id, last_frame));
  {
    std::lock_guard<std::mutex> l(mu_);
    if (shut_down_) return UnavailableError("the server is shutting down");
    if (static_cast<int>(live_.size()) >= limits_.max_sessions) {
      return ResourceExhaustedError(std::to_string(live_.size()) +
                                    " sessions are open (the server's limit); close one first");
    }
    live_[id] = live;
  }
  metrics_->sessions_resumed.fetch_add(1, std::memory_order_relaxed);
  LogInfo("session_resume", {{"id", std::to_string(id)},
                             {"last_frame", std::to_string(last_frame)},
                             {"checkpoint", checkpoint.ok() ? std::to_string(checkpoint->frame) : "none"}});
  return Get(id);
}

StatusOr<pb::Session> SessionManager::Describe(const SessionRecord& record) {
  pb::Session s;
  s.set_id(record.id);
  s.set_name(record.name);
  s.set_created_us(record.created_us);
  VOXCAP_ASSIGN_OR_RETURN(pb::CreateSessionRequest request, StoredRequest(record));
  *s.mutable_options() = request.options();
  StatusOr<Rig> rig = RigFromRequest(request);
  if (rig.ok()) {
    for (const Camera& c : rig->cameras) {
      pb::Camera* pc = s.add_cameras();
      pc->set_name(c.name);
      pc->set_width(c.width);
      pc->set_height(c.height);
    }
    FromVolume(*rig->volume, s.mutable_volume());
  }
  for (int j = 0; j < kNumJoints; ++j) {
    s.add_joint_names(std::string(JointName(j)));
    s.add_joint_parents(JointParent(j));
  }
  std::shared_ptr<LiveSession> live;
  {
    std::lock_guard<std::mutex> l(mu_);
    auto it = live_.find(record.id);
    if (it != live_.end()) live = it->second;
  }
  if (live) {
    live->FillInfo(&s);
    s.set_last_frame(live->last_frame());
  } else {
    s.set_state(record.closed ? pb::SESSION_CLOSED : pb::SESSION_INTERRUPTED);
    VOXCAP_ASSIGN_OR_RETURN(int64_t last, store_->LastFrame(record.id));
    s.set_last_frame(last);
  }
  VOXCAP_ASSIGN_OR_RETURN(int64_t stored, store_->FrameCount(record.id));
  s.set_frames_stored(stored);
  return s;
}

StatusOr<pb::Session> SessionManager::Get(int64_t id) {
  VOXCAP_ASSIGN_OR_RETURN(SessionRecord rec, store_->GetSession(id));
  return Describe(rec);
}

StatusOr<pb::ListSessionsResponse> SessionManager::List() {
  VOXCAP_ASSIGN_OR_RETURN(std::vector<SessionRecord> recs, store_->ListSessions());
  pb::ListSessionsResponse out;
  for (const SessionRecord& r : recs) {
    VOXCAP_ASSIGN_OR_RETURN(*out.add_sessions(), Describe(r));
  }
  return out;
}

StatusOr<std::shared_ptr<LiveSession>> SessionManager::Live(int64_t id) {
  {
    std::lock_guard<std::mutex> l(mu_);
    auto it = live_.find(id);
    if (it != live_.end()) return it->second;
  }
  VOXCAP_ASSIGN_OR_RETURN(SessionRecord rec, store_->GetSession(id));
  if (rec.closed) return FailedPreconditionError("session " + std::to_string(id) + " is closed");
  return FailedPreconditionError("session " + std::to_string(id) +
                                 " was interrupted by a server restart; resume it (ResumeSession) "
                                 "to capture again");
}

StatusOr<pb::Session> SessionManager::Close(int64_t id) {
  std::shared_ptr<LiveSession> live;
  {
    std::lock_guard<std::mutex> l(mu_);
    auto it = live_.find(id);
    if (it != live_.end()) live = it->second;
  }
  if (live) {
    // Closed while still listed, so a concurrent Get reads "closed", never
    // "interrupted"; its frame sets drain first.
    Status s = live->Close(true);
    {
      std::lock_guard<std::mutex> l(mu_);
      live_.erase(id);
    }
    VOXCAP_RETURN_IF_ERROR(s);
  } else {
    VOXCAP_ASSIGN_OR_RETURN(SessionRecord rec, store_->GetSession(id));
    if (!rec.closed) VOXCAP_RETURN_IF_ERROR(store_->CloseSession(id));
  }
  StatusOr<pb::Session> closed = Get(id);
  if (closed.ok()) {
    LogInfo("session_close", {{"id", std::to_string(id)},
                              {"frames_stored", std::to_string(closed->frames_stored())},
                              {"frames_failed", std::to_string(closed->frames_failed())}});
  }
  return closed;
}

void SessionManager::Shutdown() {
  std::map<int64_t, std::shared_ptr<LiveSession>> live;
  {
    std::lock_guard<std::mutex> l(mu_);
    shut_down_ = true;
    live.swap(live_);
  }
  for (auto& [id, s] : live) {
    Status st = s->Close(false);
    if (st.ok()) LogInfo("session_interrupted", {{"id", std::to_string(id)}, {"resumable", "yes"}});
    else LogFailure("session_interrupted", st, {{"id", std::to_string(id)}});
  }
  if (Status st = store_->Flush(); !st.ok()) LogFailure("store_flush", st);
}

StatusOr<pb::ListTracksResponse> SessionManager::Tracks(const pb::ListTracksRequest& r) {
  VOXCAP_RETURN_IF_ERROR(store_->GetSession(r.session_id()).status());
  VOXCAP_ASSIGN_OR_RETURN(std::vector<TrackRecord> tracks, store_->Tracks(r.session_id()));
  pb::ListTracksResponse out;
  for (const TrackRecord& t : tracks) FromTrack(t, out.add_tracks());
  return out;
}

StatusOr<pb::GetPosesResponse> SessionManager::Poses(const pb::GetPosesRequest& r) {
  VOXCAP_RETURN_IF_ERROR(store_->GetSession(r.session_id()).status());
  if (r.page_size() < 0 || r.page_size() > kMaxPageSize) {
    return InvalidArgumentError("page_size: " + std::to_string(r.page_size()) + " (allowed 0 to " +
                                std::to_string(kMaxPageSize) + ")");
  }
  if (r.track() <= 0) return InvalidArgumentError("track: a track id (> 0) is required");
  int64_t after = -1;
  if (!r.page_token().empty()) {
    const std::string& t = r.page_token();
    auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), after);
    if (ec != std::errc() || end != t.data() + t.size()) {
      return InvalidArgumentError("page_token: " + Printable(t) + " is not a token this server gave");
    }
  }
  const int limit = r.page_size() ? r.page_size() : kDefaultPageSize;
  VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> poses,
                          store_->Poses(r.session_id(), r.track(), r.from_us(), EndOfTime(r.to_us()),
                                        after, limit + 1));
  if (poses.empty() && after < 0) {
    // Nothing in the range: NOT_FOUND when the track has no poses at all
    // (unknown id, or a track no skeleton was estimated for).
    VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> any,
                            store_->Poses(r.session_id(), r.track(), INT64_MIN, INT64_MAX, -1, 1));
    if (any.empty()) {
      return NotFoundError("session " + std::to_string(r.session_id()) + " has no poses of track " +
                           std::to_string(r.track()));
    }
  }
  pb::GetPosesResponse out;
  const bool more = static_cast<int>(poses.size()) > limit;
  if (more) poses.resize(limit);
  for (const StoredPose& p : poses) FromStoredPose(p, out.add_poses());
  if (more) out.set_next_page_token(std::to_string(poses.back().frame));
  return out;
}

StatusOr<pb::GetPresenceResponse> SessionManager::Presence(const pb::GetPresenceRequest& r) {
  VOXCAP_RETURN_IF_ERROR(store_->GetSession(r.session_id()).status());
  VOXCAP_ASSIGN_OR_RETURN(std::vector<PresenceInterval> iv,
                          store_->Presence(r.session_id(), r.track(), r.max_gap_frames()));
  pb::GetPresenceResponse out;
  for (const PresenceInterval& p : iv) FromPresence(p, out.add_intervals());
  return out;
}

StatusOr<pb::ListEventsResponse> SessionManager::Events(const pb::ListEventsRequest& r) {
  VOXCAP_RETURN_IF_ERROR(store_->GetSession(r.session_id()).status());
  VOXCAP_ASSIGN_OR_RETURN(std::vector<EventRecord> ev,
                          store_->Events(r.session_id(), r.from_us(), EndOfTime(r.to_us())));
  pb::ListEventsResponse out;
  for (const EventRecord& e : ev) FromEvent(e, out.add_events());
  return out;
}

std::vector<SessionGauge> SessionManager::Gauges() const {
  std::lock_guard<std::mutex> l(mu_);
  std::vector<SessionGauge> out;
  for (const auto& [id, s] : live_) {
    SessionGauge g{id, s->queue_depth(), s->in_flight(), s->fps(), s->subscribers()};
    s->WorstQuality(&g.worst_predicted_empty, &g.worst_ambiguous);
    out.push_back(g);
  }
  return out;
}

}  // namespace voxcap
