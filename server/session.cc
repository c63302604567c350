#include "server/session.h"

#include <limits>

#include <exception>

#include <tbb/flow_graph.h>
#include <tbb/parallel_for.h>

#include "pipeline/codec/codec.h"
#include "core/bytes.h"
#include "server/convert.h"

namespace voxcap {

namespace {

// Jobs inside the graph at once (LiveSession::kInFlight): one per stage plus
// one ready to start stage 1 the moment it is free. More would only wait in
// the nodes' buffers, where drop-oldest cannot reach them.

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// A session checkpoint as stored: the labeler's and the pose stage's states.
constexpr uint32_t kCheckpointMagic = 0x314b4356;  // "VCK1"

std::string EncodeCheckpoint(const std::string& label, const std::string& pose) {
  ByteWriter w;
  w.U32(kCheckpointMagic);
  w.Bytes(label);
  w.Bytes(pose);
  return w.Take();
}

Status DecodeCheckpoint(const std::string& bytes, std::string* label, std::string* pose) {
  ByteReader r(bytes);
  uint32_t magic = 0;
  if (!r.U32(&magic) || magic != kCheckpointMagic || !r.Bytes(label, r.left()) ||
      !r.Bytes(pose, r.left()) || !r.done()) {
    return DataLossError("the stored checkpoint is not one this server version wrote");
  }
  return OkStatus();
}

}  // namespace

Status SessionLimits::Check() const {
  auto at_least = [](const char* name, int64_t v, int64_t lo) {
    return v >= lo ? OkStatus()
                   : InvalidArgumentError(std::string("session limits: ") + name + " is " + std::to_string(v) +
                                          " (at least " + std::to_string(lo) + ")");
  };
  VOXCAP_RETURN_IF_ERROR(at_least("max_views", max_views, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("default_queue_depth", default_queue_depth, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("max_queue_depth", max_queue_depth, default_queue_depth));
  VOXCAP_RETURN_IF_ERROR(at_least("max_subscribers", max_subscribers, 0));
  VOXCAP_RETURN_IF_ERROR(at_least("subscriber_buffer", subscriber_buffer, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("max_background_frames", max_background_frames, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("max_volume_voxels", max_volume_voxels, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("checkpoint_frames", checkpoint_frames, 1));
  return at_least("max_stored_background_bytes", max_stored_background_bytes, 0);
}

std::vector<std::string> KeepWithin(const std::vector<std::string>& all, int64_t cap) {
  int64_t total = 0;
  for (const std::string& f : all) total += static_cast<int64_t>(f.size());
  if (total <= cap || all.empty()) return all;
  const size_t keep = std::max<size_t>(1, static_cast<size_t>(static_cast<double>(all.size()) * cap / total));
  std::vector<std::string> out;
  int64_t used = 0;
  for (size_t k = 0; k < keep; ++k) {
    const std::string& f = all[k * all.size() / keep];
    if (!out.empty() && used + static_cast<int64_t>(f.size()) > cap) break;
    used += static_cast<int64_t>(f.size());
    out.push_back(f);
  }
  return out;
}

// ---------------------------------------------------------------- session

struct LiveSession::Job {
  pb::FrameSet input;
  std::shared_ptr<ResultQueue> sink;
  Clock::time_point received, started;
  Status status;
  std::vector<BitMask> masks;
  std::vector<double> ambiguous;  // per view, from stage 1 (empty when the client sent masks)
  std::vector<BitMask> undecided;  // per view, from stage 1 when guided carving is on
  FrameOutput out;
  bool keypoints = false;  // a keypoint frame set: detections instead of images
  std::vector<std::vector<Detection2D>> detections;
  double decode_ms = 0, segment_ms = 0;
  // A checkpoint goes with this frame's result: each stage's state right
  // after this frame, taken on the stage's own thread.
  bool checkpoint = false;
  std::string label_state, pose_state;
  MemoryBudget::Lease lease;  // the encoded input and its decoded images, until stage 1 is done
};

using JobPtr = std::shared_ptr<LiveSession::Job>;

struct LiveSession::Graph {
  tbb::flow::graph g;
  tbb::flow::function_node<JobPtr, JobPtr> s1, s2;
  tbb::flow::function_node<JobPtr, tbb::flow::continue_msg> s3;

  // A stage's body never lets an exception out: it becomes the frame's error.
  template <typename F>
  static void Guard(Job& j, F f) {
    if (!j.status.ok()) return;
    try {
      f();
    } catch (const std::exception& e) {
      j.status = InternalError(std::string("pipeline: ") + e.what());
    }
  }

  explicit Graph(LiveSession* s)
      : s1(g, tbb::flow::serial,
           [s](JobPtr j) {
             Guard(*j, [&] { s->Stage1(*j); });
             // Stage 1 is done with the images: their memory goes back.
             j->input.clear_views();
             j->lease.Release();
             return j;
           }),
        s2(g, tbb::flow::serial, [s](JobPtr j) { Guard(*j, [&] { s->Stage2(*j); }); return j; }),
        s3(g, tbb::flow::serial, [s](JobPtr j) {
          Guard(*j, [&] { s->Stage3(*j); });
          s->Finish(std::move(j));
          return tbb::flow::continue_msg();
        }) {
    tbb::flow::make_edge(s1, s2);
    tbb::flow::make_edge(s2, s3);
  }
  ~Graph() { g.wait_for_all(); }
};

StatusOr<std::shared_ptr<LiveSession>> LiveSession::Create(
    const pb::CreateSessionRequest& request, const Rig& rig,
    std::shared_ptr<const Codebook> codebook, Store* store, Metrics* metrics,
    const SessionLimits& limits, MemoryBudget* budget, MemoryBudget::Lease lease) {
  if (static_cast<int>(rig.cameras.size()) > limits.max_views) {
    return InvalidArgumentError("rig: " + std::to_string(rig.cameras.size()) +
                                " cameras (the server's limit is " + std::to_string(limits.max_views) + ")");
  }
  if (rig.volume && rig.volume->NumVoxels() > limits.max_volume_voxels) {
    return InvalidArgumentError("volume: " + std::to_string(rig.volume->NumVoxels()) +
                                " voxels (the server's limit is " +
                                std::to_string(limits.max_volume_voxels) + ")");
  }
  const pb::SessionOptions& o = request.options();
  if (o.queue_depth() < 0 || o.queue_depth() > limits.max_queue_depth) {
    return InvalidArgumentError("options.queue_depth: " + std::to_string(o.queue_depth()) +
                                " (allowed 0 to " + std::to_string(limits.max_queue_depth) + ")");
  }
  PipelineOptions popt;
  auto pipe = CapturePipeline::Create(rig, popt, o.no_skeletons() ? nullptr : std::move(codebook));
  if (!pipe.ok()) return Status(StatusCode::kInvalidArgument, pipe.status().message());
  std::shared_ptr<LiveSession> s(new LiveSession());
  s->options_ = o;
  s->limits_ = limits;
  s->depth_ = o.queue_depth() > 0 ? o.queue_depth() : limits.default_queue_depth;
  s->options_.set_queue_depth(s->depth_);
  s->pipeline_ = std::move(*pipe);
  s->store_ = store;
  s->metrics_ = metrics;
  s->budget_ = budget;
  s->lease_ = std::move(lease);
  s->graph_ = std::make_unique<Graph>(s.get());
  return s;
}

LiveSession::~LiveSession() {
  static_cast<void>(Close(false));
  graph_.reset();
}

Status LiveSession::Submit(pb::FrameSet frames, const std::shared_ptr<ResultQueue>& sink) {
  return Enqueue(frames, sink, nullptr).status();
}

StatusOr<bool> LiveSession::Offer(pb::FrameSet& frames, const std::shared_ptr<ResultQueue>& sink,
                                  std::function<void()> when_room) {
  return Enqueue(frames, sink, &when_room);
}

// Submit (`when_room` null: waits while the queue is full) and Offer.
StatusOr<bool> LiveSession::Enqueue(pb::FrameSet& frames, const std::shared_ptr<ResultQueue>& sink,
                                    std::function<void()>* when_room) {
  if (when_room) {
    // An Offer that would wait leaves the frame set with its caller.
    std::lock_guard<std::mutex> l(mu_);
    if (!closing_ && options_.overflow() != pb::OVERFLOW_DROP_OLDEST && static_cast<int>(pending_.size()) >= depth_) {
      room_waiters_.push_back(std::move(*when_room));
      return false;
    }
  }
  // Charged to the budget until stage 1 is done with it: the encoded frame
  // set and its decoded images. Refused, it gets an error result and the
  // stream goes on.
  MemoryBudget::Lease lease;
  if (budget_) {
    StatusOr<MemoryBudget::Lease> l = budget_->Reserve(
        static_cast<int64_t>(frames.ByteSizeLong()) + CapturePipeline::FrameSetBytes(pipeline_->rig()),
        "frame set " + std::to_string(frames.frame()) + " of session " + std::to_string(id_));
    if (!l.ok()) {
      auto r = std::make_shared<pb::FrameResult>();
      r->set_session_id(id_);
      r->set_frame(frames.frame());
      r->set_timestamp_us(frames.timestamp_us());
      r->mutable_error()->set_code(static_cast<int>(l.status().code()));
      r->mutable_error()->set_message(l.status().message());
      metrics_->frames_failed.fetch_add(1, std::memory_order_relaxed);
      metrics_->requests_refused.fetch_add(1, std::memory_order_relaxed);
      sink->Expect();
      sink->Push(std::move(r));
      return true;
    }
    lease = std::move(*l);
  }
  auto job = std::make_shared<Job>();
  job->lease = std::move(lease);
  job->input = std::move(frames);
  job->sink = sink;
  job->received = Clock::now();
  std::unique_lock<std::mutex> l(mu_);
  if (closing_) {
    return FailedPreconditionError("session " + std::to_string(id_) + " is closed");
  }
  ++received_;
  metrics_->frames_received.fetch_add(1, std::memory_order_relaxed);
  sink->Expect();
  // A ResultQueue's Forget and Push call its reader back synchronously, and
  // a gRPC stream's reader holds its own lock while it calls Offer (which
  // takes mu_): so no queue is told anything while mu_ is held.
  std::shared_ptr<ResultQueue> forgotten;
  if (static_cast<int>(pending_.size()) >= depth_) {
    if (options_.overflow() == pb::OVERFLOW_DROP_OLDEST) {
      std::shared_ptr<Job> victim = std::move(pending_.front());
      pending_.pop_front();
      forgotten = std::move(victim->sink);
      ++dropped_;
      metrics_->frames_dropped.fetch_add(1, std::memory_order_relaxed);
    } else {
      // (An Offer gets here only when the queue filled since it looked: it
      // waits that little instead.)
      cv_.wait(l, [&] { return static_cast<int>(pending_.size()) < depth_ || closing_; });
      if (closing_) {
        l.unlock();
        sink->Forget();
        return FailedPreconditionError("session " + std::to_string(id_) + " closed while the frame set waited");
      }
    }
  }
  pending_.push_back(std::move(job));
  FeedLocked();
  l.unlock();
  if (forgotten) forgotten->Forget();
  return true;
}

void LiveSession::FeedLocked() {
  while (!paused_ && in_graph_ < kInFlight && !pending_.empty()) {
    std::shared_ptr<Job> j = std::move(pending_.front());
    pending_.pop_front();
    ++in_graph_;
    // Under the lock, so the graph sees the jobs in submission order.
    graph_->s1.try_put(std::move(j));
  }
  cv_.notify_all();
  if (!room_waiters_.empty() && (static_cast<int>(pending_.size()) < depth_ || closing_)) {
    std::vector<std::function<void()>> waiters;
    waiters.swap(room_waiters_);
    for (auto& w : waiters) w();
  }
}

void LiveSession::Stage1(Job& j) {
  j.started = Clock::now();
  const pb::FrameSet& fs = j.input;
  const std::vector<Camera>& cams = pipeline_->rig().cameras;
  const int nc = static_cast<int>(cams.size());
  if (fs.views_size() != nc) {
    j.status = InvalidArgumentError("frame set has " + std::to_string(fs.views_size()) +
                                    " views, the rig has " + std::to_string(nc) + " cameras");
    return;
  }
  if (fs.frame() <= last_frame_ || fs.timestamp_us() < last_timestamp_us_) {
    j.status = InvalidArgumentError(
        "frame " + std::to_string(fs.frame()) + " at " + std::to_string(fs.timestamp_us()) +
        " us comes after frame " + std::to_string(last_frame_) + " at " +
        std::to_string(last_timestamp_us_) + " us: frame indices must increase and timestamps "
        "must not go back");
    return;
  }
  int with_data = 0, with_detections = 0;
  for (const pb::View& v : fs.views()) {
    with_data += v.data_case() != pb::View::DATA_NOT_SET;
    with_detections += v.detections_size() > 0;
  }
  const Mode mode = with_data == 0 ? Mode::kKeypoints : Mode::kImages;
  if (mode_ != Mode::kUnknown && mode != mode_) {
    j.status = InvalidArgumentError(
        "session " + std::to_string(id_) + " takes " +
        (mode_ == Mode::kImages ? "images (or masks)" : "keypoints (detections, no image data)") +
        "; this frame set carries " + (mode == Mode::kImages ? "images" : "no image data") +
        ": a session's frame sets are all of one kind");
    return;
  }
  if (mode == Mode::kKeypoints) {
    j.status = DetectionsFromProto(fs, cams, &j.detections);
    if (!j.status.ok()) return;
    j.keypoints = true;
    // A frame set with no detections at all (nobody seen, or a client's
    // empty views) does not yet make a session a keypoint session.
    if (with_detections > 0) mode_ = mode;
    j.input.clear_views();
    last_frame_ = fs.frame();
    last_timestamp_us_ = fs.timestamp_us();
    last_frame_seen_.store(last_frame_, std::memory_order_relaxed);
    return;
  }
  // Hybrid mode: detections beside the images (or masks) join the
  // skeletons' fits; checked before anything is decoded.
  if (with_detections > 0) {
    j.status = DetectionsFromProto(fs, cams, &j.detections);
    if (!j.status.ok()) return;
  }
  int masks = 0;
  for (const pb::View& v : fs.views()) masks += v.has_mask();
  if (masks != 0 && masks != nc) {
    j.status = InvalidArgumentError("frame set mixes masks and images (" + std::to_string(masks) +
                                    " masks, " + std::to_string(nc - masks) + " images)");
    return;
  }
  j.masks.resize(nc);
  if (masks == nc) {
    for (int c = 0; c < nc; ++c) {
      Status s = MaskFromProto(fs.views(c).mask(), cams[c].width, cams[c].height, &j.masks[c]);
      if (!s.ok()) {
        j.status = s.WithPrefix("view " + std::to_string(c) + " (" + cams[c].name + ")");
        return;
      }
    }
    j.input.clear_views();
    mode_ = mode;
    last_frame_ = fs.frame();
    last_timestamp_us_ = fs.timestamp_us();
    last_frame_seen_.store(last_frame_, std::memory_order_relaxed);
    return;
  }
  // Headers first: a wrong size is refused before anything is decoded.
  StatusOr<std::vector<ViewPayload>> payloads = ProbeViews(fs, cams, "");
  if (!payloads.ok()) {
    j.status = payloads.status();
    return;
  }
  if (!pipeline_->has_background()) {
    j.status = FailedPreconditionError(
        "session " + std::to_string(id_) + " has no background: upload empty-room frames first "
        "(UploadBackground), or send masks");
    return;
  }
  std::vector<cv::Mat> images;
  const auto t0 = Clock::now();
  Status decoded = DecodeViews(*payloads, cams, "", &images);
  j.decode_ms = Ms(t0, Clock::now());
  if (!decoded.ok()) {
    j.status = decoded;
    return;
  }
  j.input.clear_views();
  mode_ = mode;
  last_frame_ = fs.frame();
  last_timestamp_us_ = fs.timestamp_us();
  last_frame_seen_.store(last_frame_, std::memory_order_relaxed);
  j.status = pipeline_->Segment(images, &j.masks, &j.segment_ms, &j.ambiguous, &j.undecided);
}

void LiveSession::Stage2(Job& j) {
  if (j.keypoints) {
    j.status = pipeline_->ProcessKeypoints(j.detections, j.input.frame(), j.input.timestamp_us(), &j.out);
    j.detections.clear();
  } else {
    j.status = pipeline_->CarveAndLabel(j.masks, j.input.frame(), j.input.timestamp_us(), &j.out,
                                        j.ambiguous.empty() ? nullptr : &j.ambiguous, &j.undecided);
    j.masks.clear();
    j.undecided.clear();
    j.out.detections = std::move(j.detections);  // hybrid mode: for stage 3's fits
    j.detections.clear();
  }
  if (!j.status.ok()) return;
  // Someone entered or left: the ids a resumed session must know changed.
  bool people_changed = false;
  for (const LabelEvent& e : j.out.labels.events) {
    people_changed |= e.kind == LabelEvent::kEnter || e.kind == LabelEvent::kLeave;
  }
  if (people_changed || checkpoint_frame_ < 0 ||
      j.input.frame() - checkpoint_frame_ >= limits_.checkpoint_frames) {
    j.checkpoint = true;
    j.label_state = pipeline_->LabelState();
    checkpoint_frame_ = j.input.frame();
  }
}

void LiveSession::Stage3(Job& j) {
  if (j.keypoints) return;  // the keypoint path made its skeletons in stage 2
  j.status = pipeline_->EstimatePoses(&j.out);
  if (j.status.ok() && j.checkpoint) j.pose_state = pipeline_->PoseState();
}

void LiveSession::Finish(std::shared_ptr<Job> job) {
  Job& j = *job;
  auto r = std::make_shared<pb::FrameResult>();
  if (j.status.ok()) {
    FillResult(j.out, r.get());
  } else {
    r->set_frame(j.input.frame());
    r->set_timestamp_us(j.input.timestamp_us());
    r->mutable_error()->set_code(static_cast<int>(j.status.code()));
    r->mutable_error()->set_message(j.status.message());
  }
  r->set_session_id(id_);
  const auto now = Clock::now();
  if (j.started == Clock::time_point()) j.started = now;
  pb::StageTimings* t = r->mutable_timings();
  t->set_queue_ms(Ms(j.received, j.started));
  t->set_decode_ms(j.decode_ms);
  t->set_segment_ms(j.segment_ms);
  t->set_total_ms(Ms(j.received, now));
  // The store keeps the pipeline's output (a failed frame: its timings and error).
  FrameRecord record;
  if (j.status.ok()) {
    record = ToRecord(id_, j.out);
  } else {
    record.session = id_;
    record.frame = r->frame();
    record.timestamp_us = r->timestamp_us();
  }
  record.timings_json = TimingsJson(*t, r->has_error() ? &r->error() : nullptr);
  j.out = FrameOutput();  // the hull and labels are not needed any more

  std::vector<std::shared_ptr<Subscription>> subs;
  {
    std::lock_guard<std::mutex> l(mu_);
    ++processed_;
    if (!j.status.ok()) ++failed_;
    if (j.status.ok()) last_views_.assign(r->views().begin(), r->views().end());
    r->set_dropped_frames(dropped_);
    subs = subscribers_;
    ++unstored_;
    finished_at_.push_back(now);
    if (finished_at_.size() > 32) finished_at_.pop_front();
  }
  Metrics& m = *metrics_;
  m.frames_processed.fetch_add(1, std::memory_order_relaxed);
  if (!j.status.ok()) {
    m.frames_failed.fetch_add(1, std::memory_order_relaxed);
  } else {
    m.queue.Observe(t->queue_ms());
    m.decode.Observe(t->decode_ms());
    m.segment.Observe(t->segment_ms());
    m.carve.Observe(t->carve_ms());
    m.label.Observe(t->label_ms());
    m.pose.Observe(t->pose_ms());
    m.total.Observe(t->total_ms());
    for (const pb::Event& e : r->events()) {
      if (e.kind() == "segmentation_lost") m.segmentation_lost.fetch_add(1, std::memory_order_relaxed);
    }
  }
  ResultPtr result = r;
  if (!subs.empty()) {
    // Live: before the commit; one shared copy (and one JSON) for every viewer.
    auto published = std::make_shared<const Published>(result);
    for (const auto& s : subs) s->Push(published);
  }

  const bool checkpoint = j.checkpoint && j.status.ok();
  if (checkpoint) record.checkpoint = EncodeCheckpoint(j.label_state, j.pose_state);
  if (j.status.ok()) {
    std::lock_guard<std::mutex> l(mu_);
    last_good_frame_ = r->frame();
    last_good_us_ = r->timestamp_us();
    checkpointed_ = checkpoint;
  }
  const int64_t poses = static_cast<int64_t>(record.poses.size());
  std::shared_ptr<ResultQueue> sink = j.sink;
  Status appended = store_->Append(std::move(record), [this, result, sink, poses, checkpoint](const Status& s) {
    ResultPtr reply = result;
    if (s.ok()) {
      if (checkpoint) metrics_->checkpoints.fetch_add(1, std::memory_order_relaxed);
      metrics_->frames_stored.fetch_add(1, std::memory_order_relaxed);
      metrics_->poses_stored.fetch_add(static_cast<uint64_t>(poses), std::memory_order_relaxed);
    } else {
      metrics_->store_errors.fetch_add(1, std::memory_order_relaxed);
      auto copy = std::make_shared<pb::FrameResult>(*result);
      copy->mutable_error()->set_code(static_cast<int>(StatusCode::kUnavailable));
      copy->mutable_error()->set_message("the result was not stored: " + s.message());
      reply = copy;
    }
    sink->Push(reply);
    std::lock_guard<std::mutex> l(mu_);
    if (s.ok()) ++stored_;
    --unstored_;
    cv_.notify_all();
  });
  if (!appended.ok()) {
    metrics_->store_errors.fetch_add(1, std::memory_order_relaxed);
    auto copy = std::make_shared<pb::FrameResult>(*r);
    copy->mutable_error()->set_code(static_cast<int>(StatusCode::kUnavailable));
    copy->mutable_error()->set_message("the result was not stored: " + appended.message());
    sink->Push(copy);  // outside mu_ (see Enqueue)
  }
  std::lock_guard<std::mutex> l(mu_);
  if (!appended.ok()) --unstored_;
  --in_graph_;
  FeedLocked();
}

LiveSession::BackgroundUpload::BackgroundUpload(const LiveSession* s)
    : session_(s), per_view_(s->pipeline_->rig().cameras.size()) {}

Status LiveSession::BackgroundUpload::Add(const pb::FrameSet& fs) {
  const LiveSession& s = *session_;
  const std::vector<Camera>& cams = s.pipeline_->rig().cameras;
  const int nc = static_cast<int>(cams.size());
  const std::string set = "background frame set " + std::to_string(frames_);
  if (frames_ >= s.limits_.max_background_frames) {
    return InvalidArgumentError("background: more than " + std::to_string(s.limits_.max_background_frames) +
                                " frame sets (the server's limit)");
  }
  if (fs.views_size() != nc) {
    return InvalidArgumentError(set + " has " + std::to_string(fs.views_size()) + " views, the rig has " +
                                std::to_string(nc) + " cameras");
  }
  // Headers first, so a wrong size is refused before anything is decoded or charged.
  VOXCAP_ASSIGN_OR_RETURN(std::vector<ViewPayload> payloads, ProbeViews(fs, cams, set + ", "));
  // Kept as sent (without the session id) to be stored with the model.
  pb::FrameSet kept = fs;
  kept.clear_session_id();
  std::string encoded = kept.SerializeAsString();
  if (s.budget_) {
    VOXCAP_ASSIGN_OR_RETURN(
        MemoryBudget::Lease l,
        s.budget_->Reserve(CapturePipeline::FrameSetBytes(s.pipeline_->rig()) + static_cast<int64_t>(encoded.size()),
                           set + " of session " + std::to_string(s.id_)));
    leases_.push_back(std::move(l));
  }
  std::vector<cv::Mat> images;
  Status decoded = DecodeViews(payloads, cams, set + ", ", &images);
  if (!decoded.ok()) {
    if (!leases_.empty()) leases_.pop_back();
    return decoded;
  }
  for (int c = 0; c < nc; ++c) per_view_[c].push_back(std::move(images[c]));
  encoded_.push_back(std::move(encoded));
  ++frames_;
  return OkStatus();
}

Status LiveSession::SetBackground(const std::vector<pb::FrameSet>& frames) {
  BackgroundUpload up = StartBackground();
  for (const pb::FrameSet& fs : frames) VOXCAP_RETURN_IF_ERROR(up.Add(fs));
  return SetBackground(std::move(up));
}

Status LiveSession::SetBackground(BackgroundUpload upload) { return SetBackground(std::move(upload), true); }

Status LiveSession::SetBackground(BackgroundUpload upload, bool persist) {
  if (upload.session_ != this) return InternalError("background: the upload belongs to another session");
  if (upload.frames_ == 0) return InvalidArgumentError("background: no frame sets");
  // Pause the graph and wait until it is empty, so stage 1 never runs on
  // half-replaced models.
  std::unique_lock<std::mutex> l(mu_);
  if (closing_) return FailedPreconditionError("session " + std::to_string(id_) + " is closed");
  paused_ = true;
  cv_.wait(l, [&] { return in_graph_ == 0; });
  l.unlock();
  Status s = pipeline_->SetBackground(upload.per_view_);
  upload.per_view_.clear();  // (its leases go when the upload does, after the store)
  Status stored = OkStatus();
  if (s.ok() && persist) stored = store_->SaveBackground(id_, KeepWithin(upload.encoded_, limits_.max_stored_background_bytes));
  l.lock();
  if (s.ok()) has_background_ = true;
  paused_ = false;
  FeedLocked();
  if (!s.ok()) return Status(StatusCode::kInvalidArgument, s.message());
  if (!stored.ok()) {
    return UnavailableError("the background model is built and in use, but its frames could not be stored "
                            "(a resumed session would have no background): " + stored.message());
  }
  return OkStatus();
}

Status LiveSession::Resume(const std::vector<std::string>& background, const CheckpointRecord* checkpoint,
                           int next_track_id, int64_t last_frame) {
  const std::string where = "session " + std::to_string(id_);
  if (!background.empty()) {
    BackgroundUpload up = StartBackground();
    for (const std::string& bytes : background) {
      pb::FrameSet fs;
      if (!fs.ParseFromString(bytes)) return DataLossError(where + ": a stored background frame set is unreadable");
      Status s = up.Add(fs);
      if (!s.ok()) {
        // Budget refusals pass as they are; the rest means the stored frames are bad.
        if (s.code() == StatusCode::kResourceExhausted) return s;
        return DataLossError(where + ": the stored background: " + s.message());
      }
    }
    VOXCAP_RETURN_IF_ERROR(SetBackground(std::move(up), false));
  }
  int64_t after = last_frame;
  if (checkpoint) {
    std::string label, pose;
    VOXCAP_RETURN_IF_ERROR(DecodeCheckpoint(checkpoint->state, &label, &pose).WithPrefix(where));
    VOXCAP_RETURN_IF_ERROR(pipeline_->RestoreState(label, pose, next_track_id).WithPrefix(where));
    after = std::max(after, checkpoint->frame);
    last_timestamp_us_ = checkpoint->timestamp_us;
    checkpoint_frame_ = checkpoint->frame;
  } else {
    VOXCAP_RETURN_IF_ERROR(pipeline_->RestoreState({}, {}, next_track_id));
  }
  last_frame_ = after;
  last_frame_seen_.store(after, std::memory_order_relaxed);
  return OkStatus();
}

Status LiveSession::Close(bool mark_closed) {
  std::unique_lock<std::mutex> l(mu_);
  if (closed_) return OkStatus();
  closing_ = true;
  cv_.notify_all();
  {
    // Offers waiting for room try again and hear that the session closed.
    std::vector<std::function<void()>> waiters;
    waiters.swap(room_waiters_);
    for (auto& w : waiters) w();
  }
  cv_.wait(l, [&] { return pending_.empty() && in_graph_ == 0 && unstored_ == 0; });
  l.unlock();
  graph_->g.wait_for_all();
  Status s = store_->Flush();
  if (s.ok() && mark_closed) s = store_->CloseSession(id_);
  // Stopped by the server: the stages are idle now, so their state is that
  // of the last frame, and a resume goes on from exactly there.
  if (s.ok() && !mark_closed && !checkpointed_ && last_good_frame_ >= 0) {
    s = store_->SaveCheckpoint(
        id_, {last_good_frame_, last_good_us_, EncodeCheckpoint(pipeline_->LabelState(), pipeline_->PoseState())});
    if (s.ok()) metrics_->checkpoints.fetch_add(1, std::memory_order_relaxed);
  }
  l.lock();
  closed_ = true;
  std::vector<std::shared_ptr<Subscription>> subs;
  subs.swap(subscribers_);
  l.unlock();
  for (const auto& sub : subs) sub->Close();  // outside mu_ (see Enqueue)
  return s;
}

StatusOr<std::shared_ptr<Subscription>> LiveSession::Subscribe() {
  std::lock_guard<std::mutex> l(mu_);
  if (closing_) return FailedPreconditionError("session " + std::to_string(id_) + " is closed");
  if (static_cast<int>(subscribers_.size()) >= limits_.max_subscribers) {
    return ResourceExhaustedError("session " + std::to_string(id_) + " has " +
                                  std::to_string(subscribers_.size()) +
                                  " subscribers (the server's limit)");
  }
  auto s = std::make_shared<Subscription>(limits_.subscriber_buffer);
  subscribers_.push_back(s);
  return s;
}

void LiveSession::Unsubscribe(const std::shared_ptr<Subscription>& s) {
  {
    std::lock_guard<std::mutex> l(mu_);
    std::erase(subscribers_, s);
  }
  s->Close();
}

void LiveSession::FillInfo(pb::Session* out) const {
  std::lock_guard<std::mutex> l(mu_);
  out->set_state(closed_ || closing_ ? pb::SESSION_CLOSED : pb::SESSION_OPEN);
  *out->mutable_options() = options_;
  out->set_has_background(has_background_);
  out->set_frames_received(received_);
  out->set_frames_processed(processed_);
  out->set_frames_dropped(dropped_);
  out->set_frames_failed(failed_);
  out->set_queue_depth(static_cast<int32_t>(pending_.size()));
}

int LiveSession::queue_depth() const {
  std::lock_guard<std::mutex> l(mu_);
  return static_cast<int>(pending_.size());
}

double LiveSession::fps() const {
  std::lock_guard<std::mutex> l(mu_);
  if (finished_at_.size() < 2 || Clock::now() - finished_at_.back() > std::chrono::seconds(2)) return 0;
  const double s = std::chrono::duration<double>(finished_at_.back() - finished_at_.front()).count();
  return s > 0 ? (finished_at_.size() - 1) / s : 0;
}

void LiveSession::WorstQuality(double* predicted_empty, double* ambiguous) const {
  std::lock_guard<std::mutex> l(mu_);
  *predicted_empty = *ambiguous = std::numeric_limits<double>::quiet_NaN();
  for (const pb::ViewQuality& v : last_views_) {
    if (v.has_predicted_empty_fraction() && !(v.predicted_empty_fraction() <= *predicted_empty)) {
      *predicted_empty = v.predicted_empty_fraction();
    }
    if (v.has_ambiguous_fraction() && !(v.ambiguous_fraction() <= *ambiguous)) *ambiguous = v.ambiguous_fraction();
  }
}

int LiveSession::subscribers() const {
  std::lock_guard<std::mutex> l(mu_);
  return static_cast<int>(subscribers_.size());
}

int LiveSession::in_flight() const {
  std::lock_guard<std::mutex> l(mu_);
  return in_graph_;
}

}  // namespace voxcap
