#include "pipeline/pose/keypoint_rays.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <Eigen/Dense>

#include "core/joints.h"

namespace voxcap {

// The COCO limb keypoints carry the voxcap joints' indices (shoulders to
// ankles, left before right, in both orders).
constexpr bool SameIndex(int coco, int joint) { return coco == joint; }
static_assert(SameIndex(kCocoLShoulder, kLShoulder) && SameIndex(kCocoRShoulder, kRShoulder) &&
              SameIndex(kCocoLElbow, kLElbow) && SameIndex(kCocoRWrist, kRWrist) && SameIndex(kCocoLHip, kLHip) &&
              SameIndex(kCocoRAnkle, kRAnkle));

Status HybridOptions::Check() const {
  if (!(min_confidence >= 0 && min_confidence <= 1) || !(min_share > 0 && min_share <= 1) || cell_px < 1 ||
      cell_px > 256 || max_voxels < 1)
    return InvalidArgumentError(
        "hybrid: 0 <= min_confidence <= 1, 0 < min_share <= 1, 1 <= cell_px <= 256, max_voxels >= 1");
  if (body_min_frames < 1 || body_window < body_min_frames || !(max_ray_rms_m > 0) || !std::isfinite(max_ray_rms_m))
    return InvalidArgumentError("hybrid: 1 <= body_min_frames <= body_window, max_ray_rms_m > 0");
  return OkStatus();
}

int RayPoints(std::span<const JointRay> rays, double max_rms_m, std::array<Eigen::Vector3d, kNumJoints>* points,
              std::array<bool, kNumJoints>* placed) {
  std::array<Eigen::Matrix3d, kNumJoints> a;
  std::array<Eigen::Vector3d, kNumJoints> b;
  std::array<int, kNumJoints> views{};
  for (int j = 0; j < kNumJoints; ++j) a[j].setZero(), b[j].setZero();
  for (const JointRay& r : rays) {
    if (!(r.confidence > 0) || r.joint < 0 || r.joint >= kNumJoints) continue;
    const Eigen::Matrix3d m = r.confidence * (Eigen::Matrix3d::Identity() - r.direction * r.direction.transpose());
    a[r.joint] += m;
    b[r.joint] += m * r.origin;
    ++views[r.joint];
  }
  placed->fill(false);
  int n = 0;
  for (int j = 0; j < kNumJoints; ++j) {
    if (views[j] < 2) continue;
    // Rays nearly parallel (two views from one side) fix no point.
    const double t = a[j].trace();
    if (!(a[j].determinant() >= 1e-6 * t * t * t)) continue;
    const Eigen::Vector3d x = a[j].ldlt().solve(b[j]);
    if (!x.allFinite()) continue;
    double ss = 0;
    int k = 0;
    for (const JointRay& r : rays) {
      if (r.joint != j || !(r.confidence > 0)) continue;
      const Eigen::Vector3d v = x - r.origin;
      ss += (v - v.dot(r.direction) * r.direction).squaredNorm();
      ++k;
    }
    if (std::sqrt(ss / k) > max_rms_m) continue;
    (*points)[j] = x;
    (*placed)[j] = true;
    ++n;
  }
  return n;
}

Status AssignDetections(const std::vector<Camera>& cameras, const std::vector<std::span<const Eigen::Vector3f>>& people,
                        float voxel_size_m, const std::vector<std::vector<Detection2D>>& detections,
                        const HybridOptions& o, std::vector<std::vector<int>>* assigned) {
  assigned->assign(people.size(), std::vector<int>(cameras.size(), -1));
  VOXCAP_RETURN_IF_ERROR(o.Check());
  VOXCAP_RETURN_IF_ERROR(CheckDetections(cameras, detections));
  if (!(voxel_size_m > 0)) return InvalidArgumentError("hybrid: the voxel size must be positive");
  const int n = static_cast<int>(people.size());
  std::vector<float> depth;
  std::vector<int> owner;
  for (size_t v = 0; v < cameras.size(); ++v) {
    if (detections[v].empty() || n == 0) continue;
    const Camera& cam = cameras[v];
    // At most kMaxCells cells whatever the image size (a 16384-pixel square
    // camera would otherwise take 134 MB of buffer): larger cells beyond.
    constexpr double kMaxCells = 1 << 20;
    const int cell = std::max(o.cell_px, static_cast<int>(std::ceil(std::sqrt(double(cam.width) * cam.height / kMaxCells))));
    const int cw = (cam.width + cell - 1) / cell, ch = (cam.height + cell - 1) / cell;
    depth.assign(static_cast<size_t>(cw) * ch, std::numeric_limits<float>::infinity());
    owner.assign(depth.size(), -1);
    const double fold = cam.FoldRadius2();
    const double f = 0.5 * (cam.fx + cam.fy);
    for (int p = 0; p < n; ++p) {
      const std::span<const Eigen::Vector3f> vox = people[p];
      const size_t step = std::max<size_t>(1, (vox.size() + o.max_voxels - 1) / o.max_voxels);
      for (size_t i = 0; i < vox.size(); i += step) {
        const Eigen::Vector3d x = vox[i].cast<double>();
        Eigen::Vector2d px;
        if (!cam.ProjectInView(x, fold, &px)) continue;
        const float z = static_cast<float>((cam.cam_from_world * x).z());
        // Half the voxel's projected width (a subsampled person's voxels
        // stand for `step` of them: their footprint grows by its cube root).
        const double half = 0.5 * f * voxel_size_m * std::cbrt(double(step)) / z;
        // At most 16 cells either way: a voxel a few centimetres from a lens
        // (a volume drawn through a camera) would otherwise cover the image.
        const int r = static_cast<int>(std::min(half / cell, 16.0));
        const int cx = static_cast<int>((px.x() + 0.5) / cell), cy = static_cast<int>((px.y() + 0.5) / cell);
        for (int y = std::max(0, cy - r); y <= std::min(ch - 1, cy + r); ++y)
          for (int xx = std::max(0, cx - r); xx <= std::min(cw - 1, cx + r); ++xx) {
            const size_t c = static_cast<size_t>(y) * cw + xx;
            if (z < depth[c]) depth[c] = z, owner[c] = p;
          }
      }
    }
    // Each detection's vote per person: the share of its confident
    // keypoints' confidence falling on the person's cells.
    struct Vote {
      float share;
      int detection, person;
    };
    std::vector<Vote> votes;
    std::vector<float> score(n);
    for (size_t d = 0; d < detections[v].size(); ++d) {
      std::fill(score.begin(), score.end(), 0.0f);
      float total = 0;
      for (const Keypoint2D& k : detections[v][d]) {
        if (!(k.confidence >= o.min_confidence)) continue;
        total += k.confidence;
        if (!cam.InImage(Eigen::Vector2d(k.x, k.y))) continue;
        const int cx = static_cast<int>((k.x + 0.5) / cell), cy = static_cast<int>((k.y + 0.5) / cell);
        if (cx < 0 || cy < 0 || cx >= cw || cy >= ch) continue;
        const int who = owner[static_cast<size_t>(cy) * cw + cx];
        if (who >= 0) score[who] += k.confidence;
      }
      if (total <= 0) continue;
      for (int p = 0; p < n; ++p)
        if (score[p] / total >= o.min_share) votes.push_back({score[p] / total, static_cast<int>(d), p});
    }
    std::sort(votes.begin(), votes.end(), [](const Vote& a, const Vote& b) {
      return a.share != b.share ? a.share > b.share : a.detection != b.detection ? a.detection < b.detection
                                                                               : a.person < b.person;
    });
    std::vector<bool> used(detections[v].size(), false);
    for (const Vote& x : votes) {
      if (used[x.detection] || (*assigned)[x.person][v] >= 0) continue;
      used[x.detection] = true;
      (*assigned)[x.person][v] = x.detection;
    }
  }
  return OkStatus();
}

void KeypointRays(const std::vector<Camera>& cameras, const std::vector<std::vector<Detection2D>>& detections,
                  const std::vector<int>& assigned, const HybridOptions& o, std::vector<JointRay>* rays) {
  rays->clear();
  for (size_t v = 0; v < cameras.size() && v < assigned.size() && v < detections.size(); ++v) {
    const int d = assigned[v];
    if (d < 0 || d >= static_cast<int>(detections[v].size())) continue;
    const Camera& cam = cameras[v];
    const Detection2D& det = detections[v][d];
    const Eigen::Vector3d centre = cam.CenterWorld();
    auto add = [&](int joint, const Eigen::Vector2d& px, float confidence) {
      if (!cam.InImage(px)) return;
      const Eigen::Vector3d dir = cam.RayWorld(px);
      if (!dir.allFinite()) return;
      rays->push_back({joint, centre, dir.normalized(), confidence, static_cast<int>(v)});
    };
    for (int k = kCocoLShoulder; k < kCocoKeypoints; ++k)
      if (det[k].confidence >= o.min_confidence) add(k, Eigen::Vector2d(det[k].x, det[k].y), det[k].confidence);
    const Keypoint2D& l = det[kCocoLEar];
    const Keypoint2D& r = det[kCocoREar];
    if (l.confidence >= o.min_confidence && r.confidence >= o.min_confidence)
      add(kHead, Eigen::Vector2d(0.5 * (l.x + r.x), 0.5 * (l.y + r.y)), std::min(l.confidence, r.confidence));
  }
}

}  // namespace voxcap
