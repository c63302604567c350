// All sessions of one server: the live ones (with a pipeline) and the stored
// ones (history only). Both front ends (gRPC and HTTP) call this, so they
// behave the same and map the same errors.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "pipeline/pose/codebook.h"
#include "proto/voxcap.pb.h"
#include "server/metrics.h"
#include "server/session.h"
#include "storage/store.h"

namespace voxcap {

// Longest session name (bytes of UTF-8, no control characters).
constexpr size_t kMaxSessionNameBytes = 256;

struct ServerLimits {
  SessionLimits session;
  int max_sessions = 16;  // open sessions at once
  Status Check() const;
};

class SessionManager {
 public:
  // `budget` (null: none) is charged each session's memory before it is built.
  SessionManager(Store* store, std::shared_ptr<const Codebook> codebook, const ServerLimits& limits,
                 Metrics* metrics, MemoryBudget* budget = nullptr);
  ~SessionManager();

  StatusOr<pb::Session> Create(const pb::CreateSessionRequest& request);
  StatusOr<pb::Session> Get(int64_t id);
  StatusOr<pb::ListSessionsResponse> List();
  StatusOr<pb::Session> Close(int64_t id);
  // An interrupted session (open when the server stopped) made live again
  // from what its store holds: background, checkpoint, ids. The session as
  // it is when already open; FAILED_PRECONDITION for a closed one; the
  // limits and the budget as for Create.
  StatusOr<pb::Session> Resume(int64_t id);
  // The live session; NOT_FOUND for an unknown id, FAILED_PRECONDITION for a
  // closed or interrupted one.
  StatusOr<std::shared_ptr<LiveSession>> Live(int64_t id);
  // Stops every session (drain, commit) without closing them in the store.
  void Shutdown();

  // History queries; NOT_FOUND for an unknown session.
  StatusOr<pb::ListTracksResponse> Tracks(const pb::ListTracksRequest& r);
  StatusOr<pb::GetPosesResponse> Poses(const pb::GetPosesRequest& r);
  StatusOr<pb::GetPresenceResponse> Presence(const pb::GetPresenceRequest& r);
  StatusOr<pb::ListEventsResponse> Events(const pb::ListEventsRequest& r);

  // For /metrics: the live sessions' gauges.
  std::vector<SessionGauge> Gauges() const;
  Store* store() const { return store_; }
  Metrics* metrics() const { return metrics_; }
  MemoryBudget* budget() const { return budget_; }  // null: none
  const ServerLimits& limits() const { return limits_; }

 private:
  StatusOr<pb::Session> Describe(const SessionRecord& record);
  // A live session for a validated request, within the session limit and
  // the memory budget (not yet listed).
  StatusOr<std::shared_ptr<LiveSession>> Build(const pb::CreateSessionRequest& request, const Rig& rig);

  Store* store_;
  std::shared_ptr<const Codebook> codebook_;
  ServerLimits limits_;
  Metrics* metrics_;
  MemoryBudget* budget_;
  std::mutex resume_mu_;  // one resume at a time (a session is never built twice)
  mutable std::mutex mu_;
  std::map<int64_t, std::shared_ptr<LiveSession>> live_;
  bool shut_down_ = false;
};

}  // namespace voxcap
