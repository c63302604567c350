#include "pipeline/pose/estimator.h"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <deque>
#include <map>
#include <numbers>

#include <tbb/parallel_for.h>

#include "core/bytes.h"

namespace voxcap {

Status PoseOptions::Check() const {
  VOXCAP_RETURN_IF_ERROR(decode.Check());
  VOXCAP_RETURN_IF_ERROR(refine.Check());
  VOXCAP_RETURN_IF_ERROR(hybrid.Check());
  if (query.k < 1 || query.ann_k < 1) return InvalidArgumentError("pose: query k >= 1");
  if (!(head_area_m2 >= 0) || !std::isfinite(head_area_m2) || !(head_crown_m >= 0) ||
      !std::isfinite(head_crown_m))
    return InvalidArgumentError("pose: head_area_m2 and head_crown_m must be finite and >= 0");
  if (!(max_joint_speed_m_s >= 0) || !std::isfinite(max_joint_speed_m_s))
    return InvalidArgumentError("pose: max_joint_speed_m_s must be finite and >= 0");
  if (body_frames < 0 || body_min_frames < 1)
    return InvalidArgumentError("pose: body_frames >= 0, body_min_frames >= 1");
  if (height_window < 1 || !(height_percentile > 0 && height_percentile <= 1) || min_voxels < 1)
    return InvalidArgumentError(
        "pose: height_window >= 1, 0 < height_percentile <= 1, min_voxels >= 1");
  return OkStatus();
}

JointPositions PlaceEntry(const Codebook& cb, const PoseCandidate& c, float height_m,
                          const Eigen::Vector2f& axis, float floor_z_m) {
  const float yaw = c.shift * (2 * std::numbers::pi_v<float> / kAngleBins);
  const Eigen::Matrix3f r = Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
  const Eigen::Vector3f origin(axis.x(), axis.y(), floor_z_m);
  JointPositions out;
  const CanonicalJoints& j = cb.Joints(c.entry);
  for (int k = 0; k < kNumJoints; ++k) out[k] = origin + r * (height_m * j[k]);
  return out;
}

namespace {

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

float HeadTopZ(std::span<const Eigen::Vector3f> voxels, float voxel, float hull_top_z,
               const PoseOptions& options) {
  if (options.head_area_m2 <= 0 || voxels.empty() || !(voxel > 0)) return hull_top_z;
  // Voxels by slice, on the integer grid of their centres.
  float z0 = voxels[0].z();
  for (const Eigen::Vector3f& v : voxels) z0 = std::min(z0, v.z());
  std::map<int, std::vector<std::pair<int, int>>> slices;  // level -> (x, y)
  for (const Eigen::Vector3f& v : voxels)
    slices[static_cast<int>(std::lround((v.z() - z0) / voxel))].emplace_back(
        static_cast<int>(std::lround(v.x() / voxel)), static_cast<int>(std::lround(v.y() / voxel)));
  const size_t need = static_cast<size_t>(std::ceil(options.head_area_m2 / (voxel * voxel)));
  for (auto it = slices.rbegin(); it != slices.rend(); ++it) {
    std::vector<std::pair<int, int>>& cells = it->second;
    if (cells.size() < need) continue;
    std::sort(cells.begin(), cells.end());
    // The largest blob (flood fill over the sorted cells).
    std::vector<bool> seen(cells.size(), false);
    std::vector<size_t> stack;
    size_t largest = 0;
    for (size_t s0 = 0; s0 < cells.size() && largest < need; ++s0) {
      if (seen[s0]) continue;
      size_t size = 0;
      seen[s0] = true;
      stack.assign(1, s0);
      while (!stack.empty()) {
        const auto [x, y] = cells[stack.back()];
        stack.pop_back();
        ++size;
        // Cells up to two apart are one blob: a hull carved from few views
        // leaves one-voxel gaps inside a head's slice.
        for (int dx = -2; dx <= 2; ++dx)
          for (int dy = -2; dy <= 2; ++dy) {
            const std::pair<int, int> n{x + dx, y + dy};
            const auto f = std::lower_bound(cells.begin(), cells.end(), n);
            if (f == cells.end() || *f != n) continue;
            const size_t k = static_cast<size_t>(f - cells.begin());
            if (!seen[k]) seen[k] = true, stack.push_back(k);
          }
      }
      largest = std::max(largest, size);
    }
    if (largest >= need) {
      const float slice_top = z0 + (static_cast<float>(it->first) + 0.5f) * voxel;
      return std::min(hull_top_z, slice_top + options.head_crown_m);
    }
  }
  return hull_top_z;
}

void HoldUnconfidentJoints(const JointPositions& reported, const Eigen::Vector3f& moved,
                           PersonPose* r) {
  for (int j = 0; j < kNumJoints; ++j) {
    const Eigen::Vector3f base = reported[j] + moved;
    r->joints[j] = base + std::clamp(r->confidence[j], 0.0f, 1.0f) * (r->joints[j] - base);
  }
}

void HoldBackJoints(const JointPositions& previous, float dt, const PoseOptions& options,
                    PersonPose* r) {
  if (options.max_joint_speed_m_s <= 0) return;
  const float reach = options.max_joint_speed_m_s * dt;
  for (int j = 0; j < kNumJoints; ++j) {
    const Eigen::Vector3f want = r->joints[j] - previous[j];
    const float len = want.norm();
    if (len <= reach) continue;
    r->joints[j] = previous[j] + (reach / len) * want;
    r->confidence[j] *= reach / len;
  }
}

struct PoseEstimator::Person {
  Person(const Codebook* cb, const DecodeOptions& o) : decoder(cb, o) {}
  struct Pending {
    int64_t frame = 0, timestamp_us = 0;
    std::vector<Eigen::Vector3f> voxels;
    Eigen::Vector2f axis{0, 0};
    float height_m = 0;
    PoseTimings timings;
    std::vector<JointRay> rays;  // hybrid mode: the frame's keypoint rays of the person
    int views_with_keypoints = 0;
  };
  PoseDecoder decoder;
  std::deque<float> heights;
  std::deque<Pending> pending;  // frames the decoder has not decided yet (oldest first)
  // Bone lengths as fractions of the standing height: a running mean over
  // the decoded poses (refined over frames), the codebook mean at first.
  std::array<double, kNumJoints> bone_sum{};
  int bone_frames = 0;
  float trunk_scale = 1.0f;
  // The body fit (PoseOptions::body_frames): the fitted bone lengths of the
  // person's confident frames (m; [0] holds the standing height they imply),
  // and their per-bone median once body_min_frames are in.
  std::vector<std::array<float, kNumJoints>> body_samples;
  bool has_body = false;
  std::array<float, kNumJoints> body{};  // [0]: standing height, m
  // Hybrid mode (HybridOptions::body_from_keypoints): the limb bones the
  // keypoints measured, per group (upper arm, forearm, thigh, shin; left
  // and right pooled), newest last; and the body they make.
  std::array<std::deque<float>, 4> keypoint_bones;
  bool has_keypoint_body = false;
  std::array<float, kNumJoints> keypoint_body{};  // [0]: standing height, m
  bool have_previous = false;
  JointPositions previous{};  // the track: the previous fit
  JointPositions reported{};  // the previous report (hold_unconfident)
  bool have_reported = false;
  Eigen::Vector2f previous_axis{0, 0};  // the voxels' axis at the previous pose
  int64_t previous_us = 0;
  int64_t last_frame = 0;
  // Work of this frame.
  std::vector<Eigen::Vector3f> voxels;
  double frame_height = 0;
  bool present = false;
  bool produced = false;
  PersonPose result;
  Status status;

  // The codebook's proportions so far (bone / standing height).
  float Fraction(int j) const {
    return bone_frames > 0 ? static_cast<float>(bone_sum[j] / bone_frames) : 0.0f;
  }
  // A body sample's standing height: its legs, spine and head against the
  // same chain of the codebook's proportions.
  float ImpliedHeight(const std::array<float, kNumJoints>& bone_m) const {
    const int chain[] = {kChest, kNeck, kHead, kHeadTop};
    double body = 0.5 * (bone_m[kLKnee] + bone_m[kRKnee] + bone_m[kLAnkle] + bone_m[kRAnkle]);
    double frac = 0.5 * (Fraction(kLKnee) + Fraction(kRKnee) + Fraction(kLAnkle) + Fraction(kRAnkle));
    for (int j : chain) body += bone_m[j], frac += Fraction(j);
    return frac > 0 ? static_cast<float>(body / frac) : 0.0f;
  }
  void AddBodySample(const std::array<float, kNumJoints>& bone_m, int min_frames) {
    std::array<float, kNumJoints> s = bone_m;
    s[0] = ImpliedHeight(bone_m);
    if (!(s[0] > 0)) return;
    body_samples.push_back(s);
    if (static_cast<int>(body_samples.size()) < min_frames) return;
    for (int j = 0; j < kNumJoints; ++j) {
      std::vector<float> v;
      for (const auto& b : body_samples) v.push_back(b[j]);
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      body[j] = v[v.size() / 2];
    }
    body[0] = std::clamp(body[0], 0.8f, 2.3f);
    has_body = true;
  }

  // Hybrid mode: one frame's placed joints (RayPoints) add their limb
  // bones; the body follows once every group has `min_frames`.
  void AddKeypointBones(const std::array<Eigen::Vector3d, kNumJoints>& at, const std::array<bool, kNumJoints>& placed,
                        int min_frames, int window) {
    constexpr int kBones[4][2][2] = {{{kLShoulder, kLElbow}, {kRShoulder, kRElbow}},
                                     {{kLElbow, kLWrist}, {kRElbow, kRWrist}},
                                     {{kLHip, kLKnee}, {kRHip, kRKnee}},
                                     {{kLKnee, kLAnkle}, {kRKnee, kRAnkle}}};
    for (int g = 0; g < 4; ++g)
      for (const auto& bone : kBones[g]) {
        if (!placed[bone[0]] || !placed[bone[1]]) continue;
        keypoint_bones[g].push_back(static_cast<float>((at[bone[1]] - at[bone[0]]).norm()));
        while (static_cast<int>(keypoint_bones[g].size()) > window) keypoint_bones[g].pop_front();
      }
    if (bone_frames == 0) return;
    std::array<float, 4> median{};
    for (int g = 0; g < 4; ++g) {
      if (static_cast<int>(keypoint_bones[g].size()) < min_frames) return;
      std::vector<float> v(keypoint_bones[g].begin(), keypoint_bones[g].end());
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      median[g] = v[v.size() / 2];
    }
    // The height these bones imply against the codebook's proportions.
    double measured = 0, fraction = 0;
    for (int g = 0; g < 4; ++g)
      for (const auto& bone : kBones[g]) measured += median[g], fraction += Fraction(bone[1]);
    if (!(fraction > 0)) return;
    const float height = std::clamp(static_cast<float>(measured / fraction), 0.8f, 2.3f);
    keypoint_body[0] = height;
    for (int j = 1; j < kNumJoints; ++j) keypoint_body[j] = Fraction(j) * height;
    for (int g = 0; g < 4; ++g)
      for (const auto& bone : kBones[g]) keypoint_body[bone[1]] = median[g];
    has_keypoint_body = true;
  }

  float StandingHeight(float pct) const {
    std::vector<float> h(heights.begin(), heights.end());
    if (h.empty()) return 1.7f;
    const size_t k = std::min(h.size() - 1, static_cast<size_t>(pct * (h.size() - 1) + 0.5));
    std::nth_element(h.begin(), h.begin() + k, h.end());
    return std::clamp(h[k], 0.8f, 2.3f);
  }
};

PoseEstimator::PoseEstimator(const Codebook* codebook, const Volume& volume,
                             const PoseOptions& options)
    : cb_(codebook), volume_(volume), options_(options) {}
PoseEstimator::~PoseEstimator() = default;

Status PoseEstimator::Estimate(const Hull& hull, const LabeledFrame& labels,
                               int64_t timestamp_us, std::vector<PersonPose>* out,
                               const std::vector<std::vector<Detection2D>>* detections) {
  VOXCAP_RETURN_IF_ERROR(options_.Check());
  if (detections != nullptr) {
    if (cameras_.empty()) return FailedPreconditionError("pose: keypoints need the rig's cameras");
    VOXCAP_RETURN_IF_ERROR(CheckDetections(cameras_, *detections));
  }
  if (cb_ == nullptr || !cb_->finalized()) return FailedPreconditionError("pose: no codebook");
  if (labels.voxel_track.size() != hull.voxels.size())
    return InvalidArgumentError("pose: labels do not belong to this hull (" +
                                std::to_string(labels.voxel_track.size()) + " labels, " +
                                std::to_string(hull.voxels.size()) + " voxels)");
  for (auto& [id, p] : people_) {
    p->present = false;
    p->produced = false;
    p->voxels.clear();
  }
  for (const TrackState& t : labels.tracks) {
    auto& p = people_[t.id];
    if (!p) p = std::make_unique<Person>(cb_, options_.decode);
    p->present = true;
    p->frame_height = t.height_m;
    p->last_frame = labels.frame;
  }
  for (size_t i = 0; i < hull.voxels.size(); ++i) {
    const int id = labels.voxel_track[i];
    if (id == 0) continue;
    auto it = people_.find(id);
    if (it == people_.end() || !it->second->present) continue;
    it->second->voxels.push_back(volume_.Center(static_cast<int64_t>(hull.voxels[i])).cast<float>());
  }
  // People gone for longer than the labeler keeps tracks are forgotten.
  for (auto it = people_.begin(); it != people_.end();) {
    if (!it->second->present && labels.frame - it->second->last_frame > 120) it = people_.erase(it);
    else ++it;
  }
  std::vector<Person*> work;
  std::vector<int> ids;
  for (auto& [id, p] : people_)
    if (p->present && static_cast<int>(p->voxels.size()) >= options_.min_voxels) {
      work.push_back(p.get());
      ids.push_back(id);
    }
  const float voxel = static_cast<float>(volume_.voxel_size);
  // Hybrid mode: each detection to the person it falls on.
  std::vector<std::vector<int>> assigned;
  if (detections != nullptr) {
    std::vector<std::span<const Eigen::Vector3f>> voxels;
    for (Person* p : work) voxels.emplace_back(p->voxels);
    VOXCAP_RETURN_IF_ERROR(AssignDetections(cameras_, voxels, voxel, *detections, options_.hybrid, &assigned));
  }
  tbb::parallel_for(0, static_cast<int>(work.size()), [&](int w) {
    Person& p = *work[w];
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    p.heights.push_back(HeadTopZ(p.voxels, voxel, static_cast<float>(p.frame_height), options_));
    while (static_cast<int>(p.heights.size()) > options_.height_window) p.heights.pop_front();
    // A body restored from a checkpoint counts only while the body fit is
    // on; the keypoints' body (hybrid mode) takes precedence.
    const bool keypoint_body = p.has_keypoint_body && options_.hybrid.body_from_keypoints;
    const bool body = keypoint_body || (p.has_body && options_.body_frames > 0);
    const std::array<float, kNumJoints>& bones = keypoint_body ? p.keypoint_body : p.body;
    const float height = keypoint_body || (body && options_.body_height) ? bones[0]
                                                                         : p.StandingHeight(options_.height_percentile);
    CylinderFeature f;
    ComputeCylinderFeature(p.voxels, options_.floor_z_m, height, &f);
    const auto t1 = Clock::now();
    std::vector<PoseCandidate> cands;
    cb_->Query(f.values.data(), options_.query, &cands);
    const auto t2 = Clock::now();
    p.decoder.Push(f.values.data(), cands);
    Person::Pending pend;
    pend.frame = labels.frame;
    pend.timestamp_us = timestamp_us;
    pend.voxels = std::move(p.voxels);
    pend.axis = f.axis;
    pend.height_m = height;
    if (!assigned.empty()) {
      KeypointRays(cameras_, *detections, assigned[w], options_.hybrid, &pend.rays);
      for (int d : assigned[w]) pend.views_with_keypoints += d >= 0;
      if (options_.hybrid.body_from_keypoints) {
        std::array<Eigen::Vector3d, kNumJoints> at;
        std::array<bool, kNumJoints> placed;
        if (RayPoints(pend.rays, options_.hybrid.max_ray_rms_m, &at, &placed) > 0)
          p.AddKeypointBones(at, placed, options_.hybrid.body_min_frames, options_.hybrid.body_window);
      }
    }
    p.pending.push_back(std::move(pend));
    PoseCandidate decided;
    const bool ready = p.decoder.Decided(&decided);
    const auto t3 = Clock::now();
    while (static_cast<int>(p.pending.size()) > options_.decode.lag + 1) p.pending.pop_front();
    if (!ready) return;
    Person::Pending& use = p.pending.front();
    PersonPose& r = p.result;
    r = PersonPose{};
    r.track = ids[w];
    r.frame = use.frame;
    r.timestamp_us = use.timestamp_us;
    r.entry = decided.entry;
    r.bc = decided.bc;
    r.height_m = use.height_m;
    r.keypoint_views = use.views_with_keypoints;
    r.heading_rad = decided.shift * (2 * std::numbers::pi_v<float> / kAngleBins);
    r.decoded = PlaceEntry(*cb_, decided, use.height_m, use.axis, options_.floor_z_m);
    r.joints = r.decoded;
    JointPositions fit = r.joints;  // what the track keeps: the fit, before the report holds joints
    r.confidence.fill(0);
    const auto t4 = Clock::now();
    if (options_.refine_enabled) {
      const CanonicalJoints& cj = cb_->Joints(decided.entry);
      for (int j = 1; j < kNumJoints; ++j) p.bone_sum[j] += (cj[j] - cj[JointParent(j)]).norm();
      ++p.bone_frames;
      BodyModel model;
      model.height_m = use.height_m;
      model.trunk_scale = p.trunk_scale;
      for (int j = 1; j < kNumJoints; ++j)
        model.bone_m[j] = body ? bones[j] : p.Fraction(j) * use.height_m;
      RefineResult rr;
      const float dt = p.have_previous ? (use.timestamp_us - p.previous_us) * 1e-6f : 1.0f;
      // Alternatives for limb recombination: the frame's runners-up in the
      // decoder (placed like the decoded pose) and the previous refined pose.
      std::vector<PoseCandidate> runners;
      p.decoder.RunnersUp(options_.recombine_candidates, &runners);
      std::vector<JointPositions> alts;
      for (const PoseCandidate& c : runners)
        alts.push_back(PlaceEntry(*cb_, c, use.height_m, use.axis, options_.floor_z_m));
      const bool recent = p.have_previous && dt < 0.5f;
      if (recent) alts.push_back(p.previous);
      // The previous pose moved with the person (the voxels' axis).
      JointPositions predicted = p.previous;
      const Eigen::Vector3f moved(use.axis.x() - p.previous_axis.x(), use.axis.y() - p.previous_axis.y(), 0);
      for (Eigen::Vector3f& j : predicted) j += moved;
      RefineOptions ro = options_.refine;
      ro.fit_body = static_cast<int>(p.body_samples.size()) < options_.body_frames;
      PoseRefiner refiner(ro);
      p.status = refiner.Refine(use.voxels, voxel, model, r.decoded, alts,
                                recent ? &p.previous : nullptr, dt, &rr, recent ? &predicted : nullptr,
                                cameras_, use.rays);
      if (p.status.ok()) {
        r.joints = rr.joints;
        r.confidence = rr.confidence;
        // Trunk thickness, refined over frames: the hull of an average build
        // shows trunk_excess_voxels of excess (studio walk, 8 cameras); more
        // means a heavier trunk.
        const float r_ref = 0.11f * use.height_m / 1.75f;
        const float err = rr.trunk_excess_m - options_.trunk_excess_voxels * voxel;
        p.trunk_scale = std::clamp(p.trunk_scale + options_.trunk_rate * err / r_ref, 0.8f, 1.5f);
        if (rr.body_fitted) p.AddBodySample(rr.body_bone_m, options_.body_min_frames);
        fit = r.joints;
        if (recent && options_.hold_unconfident && p.have_reported)
          HoldUnconfidentJoints(p.reported, moved, &r);
        if (recent) HoldBackJoints(p.reported, dt, options_, &r);
      }
    }
    const auto t5 = Clock::now();
    r.timings.feature_ms = Ms(t0, t1);
    r.timings.retrieval_ms = Ms(t1, t2);
    r.timings.decoding_ms = Ms(t2, t3);
    r.timings.refinement_ms = Ms(t4, t5);
    p.reported = r.joints;
    p.have_reported = true;
    p.previous = options_.hold_unconfident ? fit : r.joints;
    p.previous_axis = use.axis;
    p.previous_us = r.timestamp_us;
    p.have_previous = true;
    p.produced = true;
  });
  for (Person* p : work) {
    VOXCAP_RETURN_IF_ERROR(p->status);
    if (p->produced) out->push_back(p->result);
  }
  return OkStatus();
}

// ---------------------------------------------------------------- checkpoints

namespace {

constexpr uint32_t kPoseStateMagic = 0x36455056;  // "VPE6": bump when the layout changes
// The layout before the keypoints' bones (read: none measured yet).
constexpr uint32_t kPoseStateMagicV5 = 0x35455056;  // "VPE5"
// The layout before the body fit (read: no body yet, the fit starts afresh).
constexpr uint32_t kPoseStateMagicV4 = 0x34455056;  // "VPE4"
// The layout before the previous report was kept (read: the report is
// taken as the previous pose).
constexpr uint32_t kPoseStateMagicV3 = 0x33455056;  // "VPE3"
// The layout before the previous axis was kept (read: the axis is taken as
// the previous pose's pelvis), so sessions checkpointed by the last release resume.
constexpr uint32_t kPoseStateMagicV2 = 0x32455056;  // "VPE2"
constexpr uint64_t kMaxPeople = 0xffff;
constexpr uint64_t kMaxBodySamples = 100000;

}  // namespace

std::string PoseEstimator::SaveState() const {
  ByteWriter b;
  b.U32(kPoseStateMagic);
  b.Varint(kNumJoints);
  b.Varint(people_.size());
  for (const auto& [id, p] : people_) {
    b.Varint(static_cast<uint64_t>(id));
    b.Varint(p->heights.size());
    for (float h : p->heights) b.F32(h);
    for (double s : p->bone_sum) b.F64(s);
    b.Varint(static_cast<uint64_t>(p->bone_frames));
    b.F32(p->trunk_scale);
    b.U8(p->have_previous);
    for (const Eigen::Vector3f& j : p->previous) {
      for (int k = 0; k < 3; ++k) b.F32(j[k]);
    }
    b.F32(p->previous_axis.x());
    b.F32(p->previous_axis.y());
    b.U8(p->have_reported);
    for (const Eigen::Vector3f& j : p->reported) {
      for (int k = 0; k < 3; ++k) b.F32(j[k]);
    }
    b.I64(p->previous_us);
    b.I64(p->last_frame);
    // The decoder's newest layer, with lag 0 only: with a lag, the frames it
    // has not decided would need their voxels too, which are not kept.
    const bool decoder = options_.decode.lag == 0;
    b.U8(decoder);
    if (decoder) p->decoder.SaveNewest(&b);
    // The body fit (from VPE5 on).
    b.U8(p->has_body);
    if (p->has_body)
      for (float v : p->body) b.F32(v);
    b.Varint(p->body_samples.size());
    for (const auto& sample : p->body_samples)
      for (float v : sample) b.F32(v);
    // The keypoints' bones (hybrid mode, from VPE6 on): the samples; the
    // body they make is computed again from them.
    for (const auto& group : p->keypoint_bones) {
      b.Varint(group.size());
      for (float v : group) b.F32(v);
    }
    b.U8(p->has_keypoint_body);
    if (p->has_keypoint_body)
      for (float v : p->keypoint_body) b.F32(v);
  }
  return b.Take();
}

Status PoseEstimator::RestoreState(std::string_view state) {
  auto bad = [](const std::string& what) {
    return DataLossError("pose state: " + what + " (not a checkpoint written by this build)");
  };
  ByteReader r(state);
  uint32_t magic = 0;
  uint64_t joints = 0, count = 0;
  if (!r.U32(&magic) || (magic != kPoseStateMagic && magic != kPoseStateMagicV5 && magic != kPoseStateMagicV4 &&
                         magic != kPoseStateMagicV3 && magic != kPoseStateMagicV2))
    return bad("unknown format");
  const bool has_axis = magic != kPoseStateMagicV2;
  const bool has_report = magic == kPoseStateMagic || magic == kPoseStateMagicV5 || magic == kPoseStateMagicV4;
  const bool has_body = magic == kPoseStateMagic || magic == kPoseStateMagicV5;
  const bool has_keypoint_bones = magic == kPoseStateMagic;
  if (!r.Varint(&joints) || joints != kNumJoints) return bad("another joint set");
  if (!r.Varint(&count) || count > kMaxPeople || count > r.left()) return bad("person count");
  std::map<int, std::unique_ptr<Person>> people;
  for (uint64_t i = 0; i < count; ++i) {
    uint64_t id, nh, bone_frames;
    if (!r.Varint(&id) || id == 0 || id > INT32_MAX || people.count(static_cast<int>(id))) return bad("person id");
    auto p = std::make_unique<Person>(cb_, options_.decode);
    if (!r.Varint(&nh) || nh > static_cast<uint64_t>(std::max(options_.height_window, 0)) || nh * 4 > r.left()) {
      return bad("heights");
    }
    for (uint64_t k = 0; k < nh; ++k) {
      float h;
      if (!r.F32(&h) || !std::isfinite(h)) return bad("heights");
      p->heights.push_back(h);
    }
    for (double& s : p->bone_sum) {
      if (!r.F64(&s) || !std::isfinite(s)) return bad("bone lengths");
    }
    if (!r.Varint(&bone_frames) || bone_frames > INT32_MAX) return bad("bone lengths");
    p->bone_frames = static_cast<int>(bone_frames);
    uint8_t have_previous = 0;
    if (!r.F32(&p->trunk_scale) || !std::isfinite(p->trunk_scale) || !r.U8(&have_previous) ||
        have_previous > 1) {
      return bad("truncated");
    }
    p->have_previous = have_previous != 0;
    for (Eigen::Vector3f& j : p->previous) {
      for (int k = 0; k < 3; ++k) {
        if (!r.F32(&j[k]) || !std::isfinite(j[k])) return bad("previous pose");
      }
    }
    if (!has_axis) {
      p->previous_axis = p->previous[kPelvis].head<2>();
    } else if (!r.F32(&p->previous_axis.x()) || !r.F32(&p->previous_axis.y()) ||
               !std::isfinite(p->previous_axis.x()) || !std::isfinite(p->previous_axis.y())) {
      return bad("previous axis");
    }
    if (has_report) {
      uint8_t have_reported = 0;
      if (!r.U8(&have_reported) || have_reported > 1) return bad("truncated");
      p->have_reported = have_reported != 0;
      for (Eigen::Vector3f& j : p->reported) {
        for (int k = 0; k < 3; ++k) {
          if (!r.F32(&j[k]) || !std::isfinite(j[k])) return bad("previous report");
        }
      }
    } else {
      p->have_reported = p->have_previous;
      p->reported = p->previous;
    }
    if (!r.I64(&p->previous_us) || !r.I64(&p->last_frame)) return bad("truncated");
    uint8_t decoder = 0;
    if (!r.U8(&decoder) || decoder > 1) return bad("truncated");
    if (decoder && !p->decoder.RestoreNewest(&r)) return bad("decoder");
    if (decoder && options_.decode.lag != 0) p->decoder.Reset();  // a lag now: start afresh
    if (has_body) {
      uint8_t known = 0;
      if (!r.U8(&known) || known > 1) return bad("body");
      p->has_body = known != 0;
      auto body_value = [&](int j, float* v) {
        // Lengths are positive; [0] is a height the estimator clamps.
        return r.F32(v) && std::isfinite(*v) && *v > 0 && *v < 10 && (j != 0 || (*v >= 0.8f && *v <= 2.3f));
      };
      if (p->has_body)
        for (int j = 0; j < kNumJoints; ++j)
          if (!body_value(j, &p->body[j])) return bad("body");
      uint64_t samples = 0;
      if (!r.Varint(&samples) || samples > kMaxBodySamples || samples * 4 * kNumJoints > r.left())
        return bad("body samples");
      p->body_samples.resize(samples);
      for (auto& sample : p->body_samples)
        for (float& v : sample)
          if (!r.F32(&v) || !std::isfinite(v) || !(v > 0) || v >= 10) return bad("body samples");
    }
    if (has_keypoint_bones) {
      for (auto& group : p->keypoint_bones) {
        uint64_t n = 0;
        if (!r.Varint(&n) || n > static_cast<uint64_t>(options_.hybrid.body_window) || n * 4 > r.left())
          return bad("keypoint bones");
        for (uint64_t k = 0; k < n; ++k) {
          float v = 0;
          if (!r.F32(&v) || !std::isfinite(v) || !(v >= 0) || v >= 10) return bad("keypoint bones");
          group.push_back(v);
        }
      }
      uint8_t known = 0;
      if (!r.U8(&known) || known > 1) return bad("keypoint body");
      p->has_keypoint_body = known != 0;
      if (p->has_keypoint_body)
        for (int j = 0; j < kNumJoints; ++j) {
          float& v = p->keypoint_body[j];
          if (!r.F32(&v) || !std::isfinite(v) || !(v >= 0) || v >= 10 || (j == 0 && !(v >= 0.8f && v <= 2.3f)))
            return bad("keypoint body");
        }
    }
    people[static_cast<int>(id)] = std::move(p);
  }
  if (!r.done()) return bad("trailing bytes");
  people_ = std::move(people);
  return OkStatus();
}

}  // namespace voxcap
