// One live capture session: its pipeline run as docs/architecture.md's three
// overlapping stages, its bounded input queue, and the fan-out of every
// result to the stream that sent the frame set (once the result is stored),
// to live subscribers and to the store.
//
//   stage 1  decode every view (views in parallel) → segment (or the client's masks)
//   stage 2  carve → label (tracks, ids, events)
//   stage 3  skeletons (people in parallel) → result → store → reply
//
// Each stage is a serial node of a oneTBB flow graph, so frame t can be in
// stage 3 while t+1 is carved and t+2 decoded; no thread ever blocks inside
// the graph, so sessions share the worker threads without starving each other.
// A session's failures stay in the session: a bad frame set gets a result
// with `error` set; nothing in it can stop another session.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <climits>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "pipeline/pipeline.h"
#include "server/result_queue.h"
#include "proto/voxcap.pb.h"
#include "server/memory_budget.h"
#include "server/metrics.h"
#include "storage/store.h"

namespace voxcap {

namespace pb = ::voxcap::v1;

struct SessionLimits {
  int max_views = 64;               // views per frame set (and cameras per rig)
  int default_queue_depth = 8;      // frame sets waiting before stage 1
  int max_queue_depth = 256;
  int max_subscribers = 32;         // live subscribers per session
  int subscriber_buffer = 64;       // results buffered per subscriber before the oldest go
  int max_background_frames = 100;  // per upload; decoded as they arrive, charged to the budget
  int64_t max_volume_voxels = int64_t{16} << 20;
  // A checkpoint (tracks, skeleton history) goes with every frame in which
  // someone enters or leaves, and at least every this many frames; the
  // store writes only the newest of each batch, so with 1 (the default) a
  // resumed session goes on from exactly its last stored frame.
  int checkpoint_frames = 1;
  // The empty-room frame sets stored for a resume take at most this much of
  // the database per session; a larger upload keeps evenly spaced ones.
  int64_t max_stored_background_bytes = int64_t{256} << 20;
  // INVALID_ARGUMENT naming the first field out of range.
  Status Check() const;
};

// Evenly spaced items of `all` whose sizes add up to at most `cap` (the
// first one at least, whatever its size), in order: the background frame
// sets a session keeps for a resume.
std::vector<std::string> KeepWithin(const std::vector<std::string>& all, int64_t cap);

class LiveSession {
 public:
  // `request` is the validated CreateSessionRequest; `store`, `metrics` and
  // `budget` (null: no budget) outlive the session. `lease` holds the
  // session's own memory (CapturePipeline::EstimateBytes) until it is gone.
  static StatusOr<std::shared_ptr<LiveSession>> Create(const pb::CreateSessionRequest& request,
                                                       const Rig& rig,
                                                       std::shared_ptr<const Codebook> codebook,
                                                       Store* store, Metrics* metrics,
                                                       const SessionLimits& limits,
                                                       MemoryBudget* budget = nullptr,
                                                       MemoryBudget::Lease lease = {});
  // Frame sets a session has in its stages at once.
  static constexpr int kInFlight = 4;
  ~LiveSession();

  // The stored session's id; set once, before the first frame set.
  void set_id(int64_t id) { id_ = id; }
  int64_t id() const { return id_; }
  const Rig& rig() const { return pipeline_->rig(); }

  // Queues one frame set whose result goes to `sink`. Under backpressure it
  // waits while the queue is full; with drop-oldest it drops instead.
  // Errors: FAILED_PRECONDITION once the session is closing.
  Status Submit(pb::FrameSet frames, const std::shared_ptr<ResultQueue>& sink);
  // The same without waiting: false when a backpressure session's queue is
  // full, `frames` left as it is and `when_room` kept, to be called once
  // there is room (or the session closes) so the caller offers again. It is
  // called with the session's lock held: it must only hand work on (post
  // it), never call the session.
  StatusOr<bool> Offer(pb::FrameSet& frames, const std::shared_ptr<ResultQueue>& sink,
                       std::function<void()> when_room);
  // A background upload in progress: each frame set is checked and decoded
  // as it arrives (so its encoded bytes can go at once) and its decoded
  // images are charged to the memory budget until the model is built.
  class BackgroundUpload {
   public:
    // INVALID_ARGUMENT naming the frame set and view; RESOURCE_EXHAUSTED
    // past the frame limit or the budget.
    Status Add(const pb::FrameSet& frames);
    int frames() const { return frames_; }

   private:
    friend class LiveSession;
    explicit BackgroundUpload(const LiveSession* s);
    const LiveSession* session_;
    std::vector<std::vector<cv::Mat>> per_view_;
    std::vector<std::string> encoded_;  // each frame set as sent, to be stored
    std::vector<MemoryBudget::Lease> leases_;
    int frames_ = 0;
  };
  BackgroundUpload StartBackground() const { return BackgroundUpload(this); }
  // Builds the background model from an upload and stores the upload's
  // frame sets (a resumed session rebuilds it from them). Waits until the
  // frames in flight are through, so no frame is segmented half and half.
  Status SetBackground(BackgroundUpload upload);
  // The same from whole frame sets at once (the HTTP mirror's one request).
  Status SetBackground(const std::vector<pb::FrameSet>& frames);
  // Puts a session that was interrupted back where its store left it,
  // before any frame set is submitted: the background model rebuilt from
  // the stored frame sets, the tracks and skeleton history from the newest
  // checkpoint (none: they start afresh), new people numbered from
  // `next_track_id` on, and frames accepted after `last_frame` only.
  // DATA_LOSS when what was stored cannot be read back.
  Status Resume(const std::vector<std::string>& background, const CheckpointRecord* checkpoint,
                int next_track_id, int64_t last_frame);
  // Stops accepting, lets everything queued through, commits it. With
  // `mark_closed` the session is closed in the store (a client's close);
  // without, it stays open there (server shutdown: it will read as interrupted).
  Status Close(bool mark_closed);

  StatusOr<std::shared_ptr<Subscription>> Subscribe();
  void Unsubscribe(const std::shared_ptr<Subscription>& s);

  // Live counters into a Session message (state, counts, queue depth, background).
  void FillInfo(pb::Session* out) const;
  int queue_depth() const;
  int in_flight() const;
  // Frames must come after this one (-1: any).
  int64_t last_frame() const { return last_frame_seen_.load(std::memory_order_relaxed); }
  // Results per second over the last (up to 32) results; 0 when idle for 2 s.
  double fps() const;
  int subscribers() const;
  // Of the last good result's views: the largest predicted-empty and
  // ambiguous shares (NaN where no view had the figure).
  void WorstQuality(double* predicted_empty, double* ambiguous) const;

 public:
  struct Job;  // one frame set on its way through the stages

 private:
  struct Graph;
  using Clock = std::chrono::steady_clock;
  LiveSession() = default;

  // The stages (each called in frame order by its serial graph node).
  void Stage1(Job& job);
  void Stage2(Job& job);
  void Stage3(Job& job);
  void Finish(std::shared_ptr<Job> job);
  Status SetBackground(BackgroundUpload upload, bool persist);
  // Moves queued jobs into the graph while fewer than kInFlight are in it.
  void FeedLocked();
  StatusOr<bool> Enqueue(pb::FrameSet& frames, const std::shared_ptr<ResultQueue>& sink,
                         std::function<void()>* when_room);

  int64_t id_ = 0;
  pb::SessionOptions options_;
  SessionLimits limits_;
  MemoryBudget* budget_ = nullptr;
  MemoryBudget::Lease lease_;  // the session's own tables and models
  int depth_ = 8;
  std::unique_ptr<CapturePipeline> pipeline_;
  Store* store_ = nullptr;
  Metrics* metrics_ = nullptr;
  std::unique_ptr<Graph> graph_;
  // Stage 1's own state: the kind of frame sets the session takes (set by
  // its first accepted one), the last frame set accepted.
  enum class Mode { kUnknown, kImages, kKeypoints };
  Mode mode_ = Mode::kUnknown;
  int64_t last_frame_ = -1;
  int64_t last_timestamp_us_ = INT64_MIN;
  std::atomic<int64_t> last_frame_seen_{-1};  // last_frame_, for other threads
  // Stage 2's own state: the frame of the last checkpoint taken.
  int64_t checkpoint_frame_ = -1;

  mutable std::mutex mu_;
  std::vector<pb::ViewQuality> last_views_;  // the last good result's, under mu_
  std::condition_variable cv_;  // queue space, idle
  std::deque<std::shared_ptr<Job>> pending_;
  int in_graph_ = 0;
  bool closing_ = false, closed_ = false, paused_ = false;
  bool has_background_ = false;
  int64_t received_ = 0, processed_ = 0, dropped_ = 0, failed_ = 0, stored_ = 0;
  int64_t unstored_ = 0;  // results appended, commit not yet confirmed
  // The newest good result, and whether a checkpoint went with it: a
  // session stopped by the server checkpoints there if not.
  int64_t last_good_frame_ = -1, last_good_us_ = 0;
  bool checkpointed_ = true;
  std::vector<std::shared_ptr<Subscription>> subscribers_;
  std::vector<std::function<void()>> room_waiters_;  // Offer() callers waiting for room
  std::deque<Clock::time_point> finished_at_;  // the last results' times
};

}  // namespace voxcap
