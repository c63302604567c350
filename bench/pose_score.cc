#include "bench/pose_score.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <tbb/parallel_for.h>

#include "core/bytes.h"
#include "io/files.h"
#include "pipeline/codec/codec.h"
#include "sim/mocap.h"
#include "sim/scene.h"

namespace voxcap {

namespace {

PoseErrors Summarise(const std::vector<std::array<float, kNumJoints>>& errs) {
  PoseErrors e;
  if (errs.empty()) {
    e.joint_mm.fill(NAN);
    return e;
  }
  Samples all;
  int64_t within = 0;
  for (const auto& s : errs)
    for (int j = 0; j < kNumJoints; ++j) {
      e.joint_mm[j] += s[j];
      all.Add(s[j]);
      within += s[j] <= 100.0f;
    }
  double sum = 0;
  for (int j = 0; j < kNumJoints; ++j) {
    e.joint_mm[j] /= static_cast<double>(errs.size());
    sum += e.joint_mm[j];
  }
  e.mpjpe_mm = sum / static_cast<double>(kNumJoints);
  e.wrist_mm = 0.5 * (e.joint_mm[kLWrist] + e.joint_mm[kRWrist]);
  e.pck100 = static_cast<double>(within) / static_cast<double>(all.size());
  e.median_mm = all.Median();
  e.p95_mm = all.Percentile(0.95);
  return e;
}

}  // namespace

nlohmann::json PoseErrors::ToJson() const {
  nlohmann::json j;
  j["mpjpe_mm"] = Figure(mpjpe_mm);
  j["wrist_mm"] = Figure(wrist_mm);
  j["pck100"] = Figure(pck100);
  j["median_mm"] = Figure(median_mm);
  j["p95_mm"] = Figure(p95_mm);
  nlohmann::json per;
  for (int k = 0; k < kNumJoints; ++k) per[std::string(JointName(k))] = Figure(joint_mm[k]);
  j["per_joint_mm"] = per;
  return j;
}

nlohmann::json PoseScore::ToJson() const {
  nlohmann::json j;
  j["poses"] = poses;
  j["truth_poses"] = truth_poses;
  j["missing_poses"] = missing_poses;
  j["poses_fraction"] = Figure(poses_fraction);
  j["poses_fraction_after_birth"] = Figure(poses_fraction_after_birth);
  j["refined"] = refined.ToJson();
  j["codebook_only"] = decoded.ToJson();
  j["max_joint_jump_m"] = max_jump_m;
  j["truth_max_joint_jump_m"] = truth_max_jump_m;
  j["max_confident_joint_jump_m"] = Figure(max_confident_jump_m);
  j["max_joint_jump_at"] = {{"joint", std::string(JointName(max_jump_joint))}, {"frame", max_jump_frame}};
  j["left_right_swapped_arms"] = arm_swaps;
  j["bone_length_ratio"] = Figure(bone_length_ratio);
  j["confidently_wrong_share"] = Figure(confidently_wrong_share);
  j["confident_error_mm"] = Figure(confident_error_mm);
  j["unconfident_error_mm"] = Figure(unconfident_error_mm);
  j["unconfident_share"] = Figure(unconfident_share);
  for (int k = 0; k < kNumJoints; ++k)
    j["bias_mm"][std::string(JointName(k))] = {bias_mm[k].x(), bias_mm[k].y(), bias_mm[k].z()};
  j["left_right_swapped_legs"] = leg_swaps;
  const char* names[4] = {"feature", "retrieval", "decoding", "refinement"};
  for (int k = 0; k < 4; ++k) {
    j["median_ms"][names[k]] = median_ms[k];
    j["p99_ms"][names[k]] = p99_ms[k];
  }
  return j;
}

void PoseScorer::AddFrame(const FrameTruth& truth, const std::vector<PersonPose>& poses) {
  // The true joints' own largest move between frames: what a jump target
  // at this frame rate can ask of a fast motion.
  if (auto prev = truth_.find(truth.frame - 1); prev != truth_.end()) {
    for (const PersonTruth& t : truth.people)
      for (const PersonTruth& u : prev->second)
        if (u.id == t.id)
          for (int j = 0; j < kNumJoints; ++j) truth_max_jump_m_ = std::max(truth_max_jump_m_, (t.points[j] - u.points[j]).norm());
  }
  truth_[truth.frame] = truth.people;
  truth_poses_ += static_cast<int64_t>(truth.people.size());
  for (const PersonPose& p : poses) {
    auto it = truth_.find(p.frame);
    if (it == truth_.end() || it->second.empty()) continue;
    const PersonTruth* best = nullptr;
    double bd = 1e9;
    for (const PersonTruth& t : it->second) {
      const double d = (t.points[kPelvis].head<2>() - p.joints[kPelvis].head<2>().cast<double>()).norm();
      if (d < bd) bd = d, best = &t;
    }
    if (bd <= 0.5) found_.insert({p.frame, best->id});
    Sample s;
    for (int j = 0; j < kNumJoints; ++j) {
      const Eigen::Vector3f t = best->points[j].cast<float>();
      s.refined_err[j] = 1e3f * (p.joints[j] - t).norm();
      s.decoded_err[j] = 1e3f * (p.decoded[j] - t).norm();
    }
    double est_len = 0, true_len = 0;
    for (int j = 1; j < kNumJoints; ++j) {
      est_len += (p.joints[j] - p.joints[JointParent(j)]).norm();
      true_len += (best->points[j] - best->points[JointParent(j)]).norm();
    }
    s.size_ratio = true_len > 0 ? static_cast<float>(est_len / true_len) : NAN;
    s.confidence = p.confidence;
    // Left-right confusions: the limb error would be lower with sides swapped.
    for (int limb = 0; limb < 2; ++limb) {
      const int l[3] = {limb ? kLHip : kLShoulder, limb ? kLKnee : kLElbow, limb ? kLAnkle : kLWrist};
      double same = 0, swapped = 0;
      for (int k = 0; k < 3; ++k) {
        const int a = l[k], b = JointMirror(l[k]);
        same += (p.joints[a] - best->points[a].cast<float>()).norm() +
                (p.joints[b] - best->points[b].cast<float>()).norm();
        swapped += (p.joints[a] - best->points[b].cast<float>()).norm() +
                   (p.joints[b] - best->points[a].cast<float>()).norm();
      }
      if (swapped < 0.7 * same) ++(limb ? leg_swaps_ : arm_swaps_);
    }
    {
      // Signed error in the true body frame (x forward, y left, z up).
      const Eigen::Vector3d f = FacingDirection(best->points);
      const Eigen::Vector3d l = Eigen::Vector3d::UnitZ().cross(f);
      for (int j = 0; j < kNumJoints; ++j) {
        const Eigen::Vector3d e = p.joints[j].cast<double>() - best->points[j];
        bias_[j] += Eigen::Vector3d(e.dot(f), e.dot(l), e.z());
      }
    }
    if (trace_) {
      int worst = 0;
      double mean = 0;
      for (int j = 0; j < kNumJoints; ++j) {
        mean += s.refined_err[j] / static_cast<double>(kNumJoints);
        if (s.refined_err[j] > s.refined_err[worst]) worst = j;
      }
      std::printf("frame %lld track %d: mean %.0f mm, worst %s %.0f mm (codebook %.0f), entry %d shift %d bc %.3f, "
                  "height %.2f m, size %.2f\n",
                  static_cast<long long>(p.frame), p.track, mean, std::string(JointName(worst)).c_str(),
                  s.refined_err[worst], s.decoded_err[worst], p.entry,
                  static_cast<int>(std::lround(p.heading_rad * kAngleBins / (2 * M_PI))), p.bc, p.height_m,
                  s.size_ratio);
    }
    samples_.push_back(s);
    auto [at, fresh] = last_.try_emplace(p.track);
    Last& last = at->second;
    if (!fresh && last.frame == p.frame - 1) {
      ++consecutive_pairs_;
      for (int j = 0; j < kNumJoints; ++j) {
        const double d = (p.joints[j] - last.joints[j]).norm();
        if (d > max_jump_m_) {
          max_jump_m_ = d;
          max_jump_joint_ = j;
          max_jump_frame_ = p.frame;
        }
        if (p.confidence[j] >= 0.5f && last.confidence[j] >= 0.5f)
          max_confident_jump_m_ = std::max(max_confident_jump_m_, d);
      }
    }
    last = {p.frame, p.joints, p.confidence};
    ms_[0].Add(p.timings.feature_ms);
    ms_[1].Add(p.timings.retrieval_ms);
    ms_[2].Add(p.timings.decoding_ms);
    ms_[3].Add(p.timings.refinement_ms);
  }
  // Keep a few seconds of truth for lagged poses.
  while (!truth_.empty() && truth_.begin()->first < truth.frame - 240) truth_.erase(truth_.begin());
}

PoseScore PoseScorer::Finish() const {
  PoseScore s;
  s.poses = static_cast<int64_t>(samples_.size());
  s.truth_poses = truth_poses_;
  s.missing_poses = truth_poses_ - static_cast<int64_t>(found_.size());
  s.poses_fraction = truth_poses_ ? static_cast<double>(found_.size()) / static_cast<double>(truth_poses_) : NAN;
  // From each person's first pose on (the track is born): the share of
  // their truth frames with a pose. A person never found is not in it.
  std::map<int, int64_t> first;
  for (const auto& [frame, id] : found_) {
    auto [it, fresh] = first.emplace(id, frame);
    if (!fresh) it->second = std::min(it->second, frame);
  }
  int64_t after = 0, after_found = 0;
  for (const auto& [frame, people] : truth_) {
    for (const PersonTruth& t : people) {
      auto it = first.find(t.id);
      if (it == first.end() || frame < it->second) continue;
      ++after;
      after_found += found_.count({frame, t.id});
    }
  }
  s.poses_fraction_after_birth = after ? static_cast<double>(after_found) / static_cast<double>(after) : NAN;
  std::vector<std::array<float, kNumJoints>> r, d;
  for (const Sample& x : samples_) {
    r.push_back(x.refined_err);
    d.push_back(x.decoded_err);
  }
  s.refined = Summarise(r);
  s.decoded = Summarise(d);
  {
    int64_t n = 0, wrong = 0, confident = 0;
    double confident_sum = 0, unconfident_sum = 0;
    for (const Sample& x : samples_) {
      for (int j = 0; j < kNumJoints; ++j) {
        ++n;
        if (x.confidence[j] >= 0.5f) {
          ++confident;
          confident_sum += x.refined_err[j];
          wrong += x.refined_err[j] > 100;
        } else {
          unconfident_sum += x.refined_err[j];
        }
      }
    }
    if (n > 0) {
      s.confidently_wrong_share = static_cast<double>(wrong) / static_cast<double>(n);
      s.unconfident_share = static_cast<double>(n - confident) / static_cast<double>(n);
      if (confident > 0) s.confident_error_mm = confident_sum / static_cast<double>(confident);
      if (n > confident) s.unconfident_error_mm = unconfident_sum / static_cast<double>(n - confident);
    }
  }
  std::vector<float> ratios;
  for (const Sample& x : samples_)
    if (std::isfinite(x.size_ratio)) ratios.push_back(x.size_ratio);
  if (!ratios.empty()) {
    std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
    s.bone_length_ratio = ratios[ratios.size() / 2];
  }
  s.max_jump_m = max_jump_m_;
  s.max_confident_jump_m = consecutive_pairs_ > 0 ? max_confident_jump_m_ : NAN;
  s.truth_max_jump_m = truth_max_jump_m_;
  s.max_jump_joint = max_jump_joint_;
  s.max_jump_frame = max_jump_frame_;
  s.arm_swaps = arm_swaps_;
  for (int j = 0; j < kNumJoints; ++j)
    s.bias_mm[j] = samples_.empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(1e3 * bias_[j] / double(samples_.size()));
  s.leg_swaps = leg_swaps_;
  for (int k = 0; k < 4; ++k) {
    s.median_ms[k] = ms_[k].Median();
    s.p99_ms[k] = ms_[k].Percentile(0.99);
  }
  return s;
}

void DrawSkeleton(const Camera& camera, const JointPositions& joints, const cv::Scalar& colour,
                  cv::Mat* bgr) {
  std::array<Eigen::Vector2d, kNumJoints> px;
  std::array<bool, kNumJoints> ok{};
  for (int j = 0; j < kNumJoints; ++j) ok[j] = camera.Project(joints[j].cast<double>(), &px[j]);
  for (int j = 1; j < kNumJoints; ++j) {
    const int p = JointParent(j);
    if (ok[j] && ok[p])
      cv::line(*bgr, cv::Point2d(px[j].x(), px[j].y()), cv::Point2d(px[p].x(), px[p].y()), colour, 2,
               cv::LINE_AA);
  }
  for (int j = 0; j < kNumJoints; ++j)
    if (ok[j]) cv::circle(*bgr, cv::Point2d(px[j].x(), px[j].y()), 3, colour, cv::FILLED, cv::LINE_AA);
}

namespace {

// A recording (bench only, not a user format): magic, the volume, the rig's
// cameras (a rig document, YAML), then per frame its index, time, true
// people (id, body points), tracks (id, height), tracked voxels (index
// deltas ascending, track id) and the studio detector's detections (per
// view: count, then 17 x (x, y, confidence)). VPR1, still read, has no
// cameras; VPR2 no detections.
constexpr uint32_t kRecordingMagicV1 = 0x31525056;  // "VPR1"
constexpr uint32_t kRecordingMagicV2 = 0x32525056;  // "VPR2"
constexpr uint32_t kRecordingMagic = 0x33525056;    // "VPR3": bump when the layout changes
constexpr uint64_t kMaxRecordedRigBytes = 1 << 22;

Status RecordHeader(const Rig& rig, ByteWriter* b) {
  const Volume& v = *rig.volume;
  b->U32(kRecordingMagic);
  for (int k = 0; k < 3; ++k) b->F64(v.min_corner[k]);
  b->F64(v.voxel_size);
  for (int k = 0; k < 3; ++k) b->Varint(static_cast<uint64_t>(v.dims[k]));
  Rig cameras;
  cameras.cameras = rig.cameras;
  VOXCAP_ASSIGN_OR_RETURN(std::string text, SerializeRig(cameras, ".yaml"));
  if (text.size() > kMaxRecordedRigBytes) return InvalidArgumentError("record: rig too large");
  b->Bytes(text);
  return OkStatus();
}

void RecordFrame(const FrameTruth& truth, const Hull& hull, const LabeledFrame& labels,
                 const std::vector<std::vector<Detection2D>>& detections, ByteWriter* b) {
  b->I64(labels.frame);
  b->I64(truth.timestamp_us);
  b->Varint(truth.people.size());
  for (const PersonTruth& p : truth.people) {
    b->Varint(static_cast<uint64_t>(p.id));
    for (const Eigen::Vector3d& q : p.points)
      for (int k = 0; k < 3; ++k) b->F64(q[k]);
  }
  b->Varint(labels.tracks.size());
  for (const TrackState& t : labels.tracks) {
    b->Varint(static_cast<uint64_t>(t.id));
    b->F64(t.height_m);
  }
  uint64_t n = 0;
  for (int32_t id : labels.voxel_track) n += id > 0;
  b->Varint(n);
  uint32_t last = 0;
  for (size_t i = 0; i < hull.voxels.size(); ++i) {
    if (labels.voxel_track[i] <= 0) continue;
    b->Varint(hull.voxels[i] - last);
    b->Varint(static_cast<uint64_t>(labels.voxel_track[i]));
    last = hull.voxels[i];
  }
  for (const std::vector<Detection2D>& view : detections) {
    b->Varint(view.size());
    for (const Detection2D& d : view)
      for (const Keypoint2D& k : d) {
        b->F32(static_cast<float>(k.x));
        b->F32(static_cast<float>(k.y));
        b->F32(k.confidence);
      }
  }
}

}  // namespace

StatusOr<PoseRun> ReplayPoseScene(const std::string& path, std::shared_ptr<const Codebook> codebook,
                                  const PoseRunOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!codebook) return InvalidArgumentError("replay: no codebook");
  VOXCAP_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes, ReadFileBytes(path));
  ByteReader r(std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
  auto bad = [&](const std::string& what) { return DataLossError(path + ": not a pose recording (" + what + ")"); };
  uint32_t magic = 0;
  if (!r.U32(&magic) || (magic != kRecordingMagic && magic != kRecordingMagicV2 && magic != kRecordingMagicV1))
    return bad("magic");
  if (o.hybrid && magic != kRecordingMagic)
    return FailedPreconditionError(path + ": an older recording without detections: record it again for --hybrid");
  Volume volume;
  for (int k = 0; k < 3; ++k)
    if (!r.F64(&volume.min_corner[k])) return bad("volume");
  if (!r.F64(&volume.voxel_size) || !(volume.voxel_size > 0)) return bad("volume");
  for (int k = 0; k < 3; ++k) {
    uint64_t d = 0;
    if (!r.Varint(&d) || d < 1 || d > 4096) return bad("volume");
    volume.dims[k] = static_cast<int>(d);
  }
  std::vector<Camera> cameras;
  if (magic != kRecordingMagicV1) {
    std::string text;
    if (!r.Bytes(&text, kMaxRecordedRigBytes)) return bad("rig");
    StatusOr<Rig> rig = ParseRig(text, ".yaml", path + " (rig)");
    if (!rig.ok()) return bad(rig.status().message());
    cameras = std::move(rig->cameras);
  }
  const uint64_t voxels_max = static_cast<uint64_t>(volume.NumVoxels());
  VOXCAP_RETURN_IF_ERROR(o.pipeline.pose.Check());
  PoseEstimator est(codebook.get(), volume, o.pipeline.pose);
  est.SetCameras(cameras);
  PoseScorer scorer;
  scorer.set_trace(o.trace);
  PoseRun run;
  std::set<int> people;
  while (!r.done() && (o.max_frames <= 0 || run.frames < o.max_frames)) {
    FrameTruth truth;
    LabeledFrame labels;
    Hull hull;
    uint64_t n = 0;
    if (!r.I64(&labels.frame) || !r.I64(&truth.timestamp_us)) return bad("frame");
    truth.frame = static_cast<int>(labels.frame);
    if (!r.Varint(&n) || n > 64) return bad("people");
    truth.people.resize(n);
    for (PersonTruth& p : truth.people) {
      uint64_t id = 0;
      if (!r.Varint(&id) || id > 255) return bad("person id");
      p.id = static_cast<int>(id);
      people.insert(p.id);
      for (Eigen::Vector3d& q : p.points)
        for (int k = 0; k < 3; ++k)
          if (!r.F64(&q[k])) return bad("body points");
    }
    if (!r.Varint(&n) || n > 1024) return bad("tracks");
    labels.tracks.resize(n);
    for (TrackState& t : labels.tracks) {
      uint64_t id = 0;
      if (!r.Varint(&id) || id < 1 || id > INT32_MAX || !r.F64(&t.height_m)) return bad("track");
      t.id = static_cast<int>(id);
    }
    if (!r.Varint(&n) || n > voxels_max || n > r.left()) return bad("voxels");
    uint64_t at = 0;
    for (uint64_t i = 0; i < n; ++i) {
      uint64_t d = 0, id = 0;
      if (!r.Varint(&d) || !r.Varint(&id) || id < 1 || id > INT32_MAX) return bad("voxel");
      at += d;
      if (at >= voxels_max || (i > 0 && d == 0)) return bad("voxel index");
      hull.voxels.push_back(static_cast<uint32_t>(at));
      labels.voxel_track.push_back(static_cast<int32_t>(id));
    }
    std::vector<std::vector<Detection2D>> detections(magic == kRecordingMagic ? cameras.size() : 0);
    for (std::vector<Detection2D>& view : detections) {
      if (!r.Varint(&n) || n > static_cast<uint64_t>(kMaxDetectionsPerView)) return bad("detections");
      view.resize(n);
      for (Detection2D& d : view)
        for (Keypoint2D& k : d) {
          float x = 0, y = 0;
          if (!r.F32(&x) || !r.F32(&y) || !r.F32(&k.confidence)) return bad("detections");
          k.x = x;
          k.y = y;
        }
    }
    std::vector<PersonPose> poses;
    VOXCAP_RETURN_IF_ERROR(est.Estimate(hull, labels, truth.timestamp_us, &poses, o.hybrid ? &detections : nullptr));
    scorer.AddFrame(truth, poses);
    ++run.frames;
  }
  run.score = scorer.Finish();
  run.people = static_cast<int>(people.size());
  run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return run;
}

StatusOr<PoseRun> RunPoseScene(const std::string& scene_path,
                               std::shared_ptr<const Codebook> codebook,
                               const PoseRunOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  VOXCAP_ASSIGN_OR_RETURN(SceneSpec scene, LoadScene(scene_path));
  if (o.cameras > 0) VOXCAP_RETURN_IF_ERROR(UseRingOf(o.cameras, &scene));
  if (o.voxel_size_m > 0) {
    Volume v = *scene.rig.volume;
    const Eigen::Vector3d extent = v.voxel_size * v.dims.cast<double>();
    v.voxel_size = o.voxel_size_m;
    v.dims = (extent / o.voxel_size_m).array().ceil().cast<int>();
    scene.rig.volume = v;
  }
  VOXCAP_ASSIGN_OR_RETURN(std::unique_ptr<Studio> studio, Studio::Create(scene));
  const int views = studio->num_views();
  VOXCAP_ASSIGN_OR_RETURN(std::unique_ptr<CapturePipeline> pipe,
                          CapturePipeline::Create(studio->rig(), o.pipeline, codebook));
  std::vector<std::vector<cv::Mat>> bgs(views);
  tbb::parallel_for(0, views, [&](int v) {
    for (int k = 0; k < scene.num_background_frames; ++k) {
      cv::Mat img;
      studio->RenderBackground(k, v, &img);
      StatusOr<cv::Mat> j = JpegRoundTrip(img, scene.jpeg_quality);
      if (j.ok()) bgs[v].push_back(*j);
    }
  });
  VOXCAP_RETURN_IF_ERROR(pipe->SetBackground(bgs));
  PoseScorer scorer;
  scorer.set_trace(o.trace);
  ByteWriter recording;
  if (!o.record_path.empty()) VOXCAP_RETURN_IF_ERROR(RecordHeader(studio->rig(), &recording));
  const int frames = o.max_frames > 0 ? std::min(o.max_frames, studio->num_frames())
                                      : studio->num_frames();
  const SyntheticDetector detector(studio->rig(), o.faults);
  std::vector<Status> errors(views);
  PoseRun quality;  // its quality figures, filled frame by frame
  for (int f = 0; f < frames; ++f) {
    const FrameTruth truth = studio->Truth(f);
    std::vector<cv::Mat> images(views);
    tbb::parallel_for(0, views, [&](int v) {
      cv::Mat img;
      studio->RenderView(truth, v, &img, nullptr);
      StatusOr<cv::Mat> j = JpegRoundTrip(img, scene.jpeg_quality);
      if (j.ok()) images[v] = *j;
      else errors[v] = j.status();
    });
    for (const Status& s : errors) VOXCAP_RETURN_IF_ERROR(s);
    FrameOutput out;
    KeypointFrame detected;
    if (o.hybrid || !o.record_path.empty()) detected = detector.Detect(truth);
    VOXCAP_RETURN_IF_ERROR(pipe->Process(images, f, truth.timestamp_us, &out, o.hybrid ? &detected.views : nullptr));
    scorer.AddFrame(truth, out.poses);
    if (!o.record_path.empty()) RecordFrame(truth, out.hull, out.labels, detected.views, &recording);
    for (const ViewQuality& q : out.views) {
      if (std::isfinite(q.predicted_empty_fraction)) quality.predicted_empty.push_back(q.predicted_empty_fraction);
      if (std::isfinite(q.ambiguous_fraction)) quality.ambiguous.push_back(q.ambiguous_fraction);
    }
    for (const LabelEvent& e : out.labels.events) quality.segmentation_lost += e.kind == LabelEvent::kSegmentationLost;
    if (std::find(o.dump_frames.begin(), o.dump_frames.end(), f) != o.dump_frames.end()) {
      cv::Mat img = images[0].clone();
      for (const PersonTruth& t : truth.people) {
        JointPositions tj;
        for (int j = 0; j < kNumJoints; ++j) tj[j] = t.points[j].cast<float>();
        DrawSkeleton(studio->rig().cameras[0], tj, cv::Scalar(0, 200, 0), &img);
      }
      for (const PersonPose& p : out.poses) {
        DrawSkeleton(studio->rig().cameras[0], p.decoded, cv::Scalar(255, 80, 0), &img);
        DrawSkeleton(studio->rig().cameras[0], p.joints, cv::Scalar(0, 0, 255), &img);
      }
      // Zoomed on the first person (3x), for looking at limbs.
      if (!truth.people.empty()) {
        cv::Rect box;
        for (int j = 0; j < kNumJoints; ++j) {
          Eigen::Vector2d px;
          if (!studio->rig().cameras[0].Project(truth.people[0].points[j], &px)) continue;
          const cv::Rect pt(static_cast<int>(px.x()), static_cast<int>(px.y()), 1, 1);
          box = box.area() == 0 ? pt : (box | pt);
        }
        box = cv::Rect(box.x - 40, box.y - 40, box.width + 80, box.height + 80) &
              cv::Rect(0, 0, img.cols, img.rows);
        if (box.area() > 0) cv::resize(img(box).clone(), img, cv::Size(), 3, 3, cv::INTER_NEAREST);
      }
      cv::imwrite(o.dump_dir + "/" + scene.name + "_" + std::to_string(f) + ".png", img);
    }
  }
  if (!o.record_path.empty()) {
    const std::string bytes = recording.Take();
    VOXCAP_RETURN_IF_ERROR(WriteFileAtomic(o.record_path, bytes.data(), bytes.size()));
  }
  PoseRun run = std::move(quality);
  run.score = scorer.Finish();
  run.people = static_cast<int>(scene.people.size());
  run.frames = frames;
  run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return run;
}

}  // namespace voxcap
