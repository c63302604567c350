#include "bench/pose_score.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <tbb/parallel_for.h>

#include "sim/jpeg.h"
#include "sim/scene.h"

namespace voxcap {

namespace {

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

template <typename Get>
PoseErrors Summarise(const std::vector<std::array<float, kNumJoints>>& errs, Get) {
  PoseErrors e;
  if (errs.empty()) return e;
  std::vector<double> all;
  all.reserve(errs.size() * kNumJoints);
  int64_t within = 0;
  for (const auto& s : errs)
    for (int j = 0; j < kNumJoints; ++j) {
      e.joint_mm[j] += s[j];
      all.push_back(s[j]);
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
  e.median_mm = Percentile(all, 0.5);
  e.p95_mm = Percentile(all, 0.95);
  return e;
}

}  // namespace

nlohmann::json PoseErrors::ToJson() const {
  nlohmann::json j;
  j["mpjpe_mm"] = mpjpe_mm;
  j["wrist_mm"] = wrist_mm;
  j["pck100"] = pck100;
  j["median_mm"] = median_mm;
  j["p95_mm"] = p95_mm;
  nlohmann::json per;
  for (int k = 0; k < kNumJoints; ++k) per[std::string(JointName(k))] = joint_mm[k];
  j["per_joint_mm"] = per;
  return j;
}

nlohmann::json PoseScore::ToJson() const {
  nlohmann::json j;
  j["poses"] = poses;
  j["truth_poses"] = truth_poses;
  j["refined"] = refined.ToJson();
  j["codebook_only"] = decoded.ToJson();
  j["max_joint_jump_m"] = max_jump_m;
  const char* names[4] = {"feature", "retrieval", "decoding", "refinement"};
  for (int k = 0; k < 4; ++k) {
    j["median_ms"][names[k]] = median_ms[k];
    j["p99_ms"][names[k]] = p99_ms[k];
  }
  return j;
}

void PoseScorer::AddFrame(const FrameTruth& truth, const std::vector<PersonPose>& poses) {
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
    Sample s;
    for (int j = 0; j < kNumJoints; ++j) {
      const Eigen::Vector3f t = best->points[j].cast<float>();
      s.refined_err[j] = 1e3f * (p.joints[j] - t).norm();
      s.decoded_err[j] = 1e3f * (p.decoded[j] - t).norm();
    }
    samples_.push_back(s);
    auto& last = last_[p.track];
    if (last.first == p.frame - 1)
      for (int j = 0; j < kNumJoints; ++j)
        max_jump_m_ = std::max(max_jump_m_, double((p.joints[j] - last.second[j]).norm()));
    last = {p.frame, p.joints};
    ms_[0].push_back(p.timings.feature_ms);
    ms_[1].push_back(p.timings.retrieval_ms);
    ms_[2].push_back(p.timings.decoding_ms);
    ms_[3].push_back(p.timings.refinement_ms);
  }
  // Keep a few seconds of truth for lagged poses.
  while (!truth_.empty() && truth_.begin()->first < truth.frame - 240) truth_.erase(truth_.begin());
}

PoseScore PoseScorer::Finish() const {
  PoseScore s;
  s.poses = static_cast<int64_t>(samples_.size());
  s.truth_poses = truth_poses_;
  std::vector<std::array<float, kNumJoints>> r, d;
  for (const Sample& x : samples_) {
    r.push_back(x.refined_err);
    d.push_back(x.decoded_err);
  }
  s.refined = Summarise(r, 0);
  s.decoded = Summarise(d, 0);
  s.max_jump_m = max_jump_m_;
  for (int k = 0; k < 4; ++k) {
    s.median_ms[k] = Percentile(ms_[k], 0.5);
    s.p99_ms[k] = Percentile(ms_[k], 0.99);
  }
  return s;
}

StatusOr<PoseRun> RunPoseScene(const std::string& scene_path,
                               std::shared_ptr<const Codebook> codebook,
                               const PoseRunOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  VOXCAP_ASSIGN_OR_RETURN(SceneSpec scene, LoadScene(scene_path));
  if (o.cameras > 0) {
    if (!scene.ring) return InvalidArgumentError(scene_path + ": camera count needs a ring rig");
    RingSpec ring = *scene.ring;
    ring.cameras = o.cameras;
    Rig rig = MakeRingRig(ring, scene.seed);
    rig.volume = scene.rig.volume;
    scene.rig = rig;
    scene.ring = ring;
  }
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
  const int frames = o.max_frames > 0 ? std::min(o.max_frames, studio->num_frames())
                                      : studio->num_frames();
  std::vector<Status> errors(views);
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
    VOXCAP_RETURN_IF_ERROR(pipe->Process(images, f, truth.timestamp_us, &out));
    scorer.AddFrame(truth, out.poses);
  }
  PoseRun run;
  run.score = scorer.Finish();
  run.people = static_cast<int>(scene.people.size());
  run.frames = frames;
  run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return run;
}

}  // namespace voxcap
