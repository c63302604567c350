// Storage of capture sessions: every frame's result, the tracks (people) and
// their poses, and events, behind an interface; SQLite is the embedded
// default (sqlite_store.h), PostgreSQL can sit behind the same interface.
//
// Writes are queued and committed in batches by one writer (Append returns at
// once); reads see everything committed. Flush() waits until everything
// queued so far is committed.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"

namespace voxcap {

struct SessionRecord {
  int64_t id = 0;
  std::string name;
  int64_t created_us = 0;     // wall clock of creation (not a capture time)
  std::string rig;            // rig file contents (YAML/JSON) as sent
  std::string options_json;
  bool closed = false;
};

struct PoseRecord {
  int track = 0;
  std::vector<float> joints;      // x y z per joint, metres, world frame
  std::vector<float> confidence;  // per joint, [0, 1]
  float centroid[3] = {0, 0, 0};
  int voxels = 0;
};

struct EventRecord {
  int64_t frame = 0;
  int64_t timestamp_us = 0;
  std::string kind;  // enter, leave, contact_start, contact_end, segmentation_lost
  int track = 0;
  int other = 0;
};

// One frame's result: what the pipeline produced for a FrameSet.
struct FrameRecord {
  int64_t session = 0;
  int64_t frame = 0;
  int64_t timestamp_us = 0;   // the client's capture time
  std::string timings_json;   // per-stage milliseconds
  std::vector<PoseRecord> poses;
  std::vector<EventRecord> events;
  // Not empty: the session's pipeline state after this frame (opaque bytes),
  // committed in the same transaction as the frame, replacing the last one
  // (of several in one batch, only the newest is written).
  std::string checkpoint;
};

// A session's newest pipeline state, for resuming it after a restart.
struct CheckpointRecord {
  int64_t frame = -1;  // the frame it is the state after (-1: before any)
  int64_t timestamp_us = 0;
  std::string state;
};

struct TrackRecord {
  int64_t session = 0;
  int track = 0;
  int64_t first_frame = 0, last_frame = 0;
  int64_t first_us = 0, last_us = 0;
  int64_t frames = 0;
  float height_m = 0;  // the tallest the person stood
};

// A stretch of frames in which one person was seen (gaps of at most
// `max_gap_frames` frames are bridged).
struct PresenceInterval {
  int track = 0;
  int64_t first_frame = 0, last_frame = 0;
  int64_t first_us = 0, last_us = 0;
  int64_t frames = 0;  // frames with a pose inside the interval
};

struct StoredPose {
  int64_t frame = 0;
  int64_t timestamp_us = 0;
  PoseRecord pose;
};

class Store {
 public:
  virtual ~Store() = default;
  virtual StatusOr<int64_t> CreateSession(const SessionRecord& s) = 0;
  virtual StatusOr<SessionRecord> GetSession(int64_t id) = 0;
  virtual StatusOr<std::vector<SessionRecord>> ListSessions() = 0;
  virtual Status CloseSession(int64_t id) = 0;
  // Called once the frame's batch is committed (OK) or has failed; on the
  // writer's thread, so it must be quick and must not call the store.
  using CommitCallback = std::function<void(const Status&)>;
  // Queues one frame's result; the writer commits it with the next batch.
  virtual Status Append(FrameRecord frame, CommitCallback on_commit) = 0;
  Status Append(FrameRecord frame) { return Append(std::move(frame), nullptr); }
  virtual Status Flush() = 0;
  // Empty while the store can write; otherwise why it cannot (disk full, I/O
  // error, the file read-only, deleted or replaced). A store recovers by
  // itself from what can pass (space freed); the rest needs a restart.
  virtual std::string Health() const = 0;
  virtual StatusOr<std::vector<TrackRecord>> Tracks(int64_t session) = 0;
  // Poses of one track in [from_us, to_us], in frame order, at most `limit`,
  // starting after frame `after_frame` (paging: pass the last frame seen).
  virtual StatusOr<std::vector<StoredPose>> Poses(int64_t session, int track, int64_t from_us,
                                                  int64_t to_us, int64_t after_frame,
                                                  int limit) = 0;
  virtual StatusOr<std::vector<EventRecord>> Events(int64_t session, int64_t from_us,
                                                    int64_t to_us) = 0;
  virtual StatusOr<int64_t> FrameCount(int64_t session) = 0;
  // The highest frame index stored for the session; -1 when none is.
  virtual StatusOr<int64_t> LastFrame(int64_t session) = 0;

  // Resuming sessions. A checkpoint written now (after Flush: a server
  // stopping), replacing the last one; the newest (NOT_FOUND when the
  // session has none).
  virtual Status SaveCheckpoint(int64_t session, const CheckpointRecord& c) = 0;
  virtual StatusOr<CheckpointRecord> Checkpoint(int64_t session) = 0;
  // The empty-room frame sets the session's background model was built
  // from (opaque bytes each), replacing earlier ones; in upload order.
  virtual Status SaveBackground(int64_t session, const std::vector<std::string>& frame_sets) = 0;
  virtual StatusOr<std::vector<std::string>> Background(int64_t session) = 0;
  // Presence of one track (track 0 = every track), in track then frame order.
  virtual StatusOr<std::vector<PresenceInterval>> Presence(int64_t session, int track,
                                                           int max_gap_frames) = 0;
};

}  // namespace voxcap
