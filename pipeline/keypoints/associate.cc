#include "pipeline/keypoints/associate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <string>

#include "pipeline/geometry/triangulate.h"

namespace voxcap {

int CocoMirror(int k) {
  if (k <= kCocoNose || k >= kCocoKeypoints) return k;
  return (k % 2 == 1) ? k + 1 : k - 1;  // left keypoints are odd, right ones even
}

Status AssociationOptions::Check() const {
  if (!(min_confidence >= 0 && min_confidence <= 1) || !(max_reprojection_px > 0) || min_views < 2)
    return InvalidArgumentError(
        "keypoints: 0 <= min_confidence <= 1, max_reprojection_px > 0, min_views >= 2");
  return OkStatus();
}

namespace {

struct Point {
  int view, detection;
  Eigen::Vector2d px;
  float confidence;
  Eigen::Vector3d ray;  // undistorted normalised coordinates (x, y, 1) in the view's camera frame
};

struct Proposal {
  std::vector<int> points;  // indices into the type's points, views ascending
  Eigen::Vector3d position;
  double rms_px;
};

}  // namespace

Status CheckDetections(const std::vector<Camera>& cameras, const std::vector<std::vector<Detection2D>>& views) {
  if (views.size() != cameras.size())
    return InvalidArgumentError("keypoints: " + std::to_string(views.size()) + " views of detections for " +
                                std::to_string(cameras.size()) + " cameras");
  if (views.size() > static_cast<size_t>(kMaxKeypointViews))
    return InvalidArgumentError("keypoints: " + std::to_string(views.size()) + " views (at most " +
                                std::to_string(kMaxKeypointViews) + ")");
  size_t total = 0;
  for (const auto& v : views) total += v.size();
  if (total > static_cast<size_t>(kMaxDetectionsPerFrame))
    return InvalidArgumentError("keypoints: " + std::to_string(total) + " detections in the frame set (at most " +
                                std::to_string(kMaxDetectionsPerFrame) + " in all views together)");
  for (size_t v = 0; v < views.size(); ++v) {
    if (views[v].size() > static_cast<size_t>(kMaxDetectionsPerView))
      return InvalidArgumentError("keypoints: view " + std::to_string(v) + " holds " +
                                  std::to_string(views[v].size()) + " detections (at most " +
                                  std::to_string(kMaxDetectionsPerView) + ")");
    for (size_t d = 0; d < views[v].size(); ++d)
      for (int k = 0; k < kCocoKeypoints; ++k) {
        const Keypoint2D& p = views[v][d][k];
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !(p.confidence >= 0 && p.confidence <= 1))
          return InvalidArgumentError("keypoints: view " + std::to_string(v) + " detection " +
                                      std::to_string(d) + " keypoint " + std::to_string(k) +
                                      ": coordinates must be finite and the confidence in [0, 1]");
      }
  }
  return OkStatus();
}

Status TriangulateJointCandidates(const std::vector<Camera>& cameras,
                                  const std::vector<std::vector<Detection2D>>& views,
                                  const AssociationOptions& o, std::vector<JointCandidate>* out) {
  out->clear();
  VOXCAP_RETURN_IF_ERROR(o.Check());
  VOXCAP_RETURN_IF_ERROR(CheckDetections(cameras, views));
  TriangulationOptions pair;
  pair.max_reprojection_px = o.max_reprojection_px;
  pair.min_views = 2;
  TriangulationOptions all = pair;
  all.min_views = o.min_views;
  // Essential matrices between every two views, so a pair of points is
  // first checked against its epipolar line (a few multiplications) before
  // it is triangulated: most pairs of points of one type in two views are
  // two different people's.
  const size_t nv = cameras.size();
  std::vector<Eigen::Matrix3d> essential(nv * nv);
  for (size_t i = 0; i < nv; ++i)
    for (size_t j = 0; j < nv; ++j) {
      const Eigen::Isometry3d rel = cameras[j].cam_from_world * cameras[i].cam_from_world.inverse();
      const Eigen::Vector3d t = rel.translation();
      Eigen::Matrix3d tx;
      tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
      essential[i * nv + j] = tx * rel.linear();  // x_j^T E x_i = 0
    }
  // Both points' distances from the other's epipolar line, in pixels.
  auto epipolar_px = [&](const Point& a, const Point& b) {
    const Eigen::Matrix3d& e = essential[static_cast<size_t>(a.view) * nv + static_cast<size_t>(b.view)];
    const Eigen::Vector3d lb = e * a.ray, la = e.transpose() * b.ray;
    const double db = std::abs(b.ray.dot(lb)) / std::max(1e-12, lb.head<2>().norm());
    const double da = std::abs(a.ray.dot(la)) / std::max(1e-12, la.head<2>().norm());
    return std::max(db * cameras[static_cast<size_t>(b.view)].fx, da * cameras[static_cast<size_t>(a.view)].fx);
  };
  // A pair both of whose reprojections are within max_reprojection_px lies
  // within twice that of its epipolar lines.
  const double epipolar_limit = 2 * o.max_reprojection_px;
  std::vector<Point> points;
  std::vector<Proposal> proposals;
  for (int type = 0; type < kCocoKeypoints; ++type) {
    points.clear();
    for (size_t v = 0; v < views.size(); ++v)
      for (size_t d = 0; d < views[v].size(); ++d) {
        const Keypoint2D& p = views[v][d][type];
        const Eigen::Vector2d px(p.x, p.y);
        if (p.confidence < o.min_confidence || !(p.confidence > 0) || !cameras[v].InImage(px)) continue;
        const Eigen::Vector2d n = cameras[v].Undistort(cameras[v].PixelToNormalized(px));
        points.push_back({static_cast<int>(v), static_cast<int>(d), px, p.confidence, Eigen::Vector3d(n.x(), n.y(), 1)});
      }
    proposals.clear();
    std::set<std::vector<int>> tried;
    // Pairs already inside a proposal would propose it again: one seed per
    // joint instead of one per pair of the views that saw it.
    const size_t np = points.size();
    std::vector<uint8_t> paired(np * np, 0);
    // A point seeds at most this many proposals: one per person it could
    // be, with room for epipolar coincidences; a hostile frame set of the
    // same person copied hundreds of times would otherwise triangulate
    // every pair (256 copies: 2 s, with the cap a few hundredths).
    constexpr int kMaxSeedsPerPoint = 8;
    std::vector<int> seeds(np, 0);
    for (size_t a = 0; a < np; ++a)
      for (size_t b = a + 1; b < np; ++b) {
        if (paired[a * np + b] || points[a].view == points[b].view || seeds[a] >= kMaxSeedsPerPoint ||
            seeds[b] >= kMaxSeedsPerPoint || epipolar_px(points[a], points[b]) > epipolar_limit)
          continue;
        ++seeds[a];
        ++seeds[b];
        const std::vector<ViewPixel> two = {{points[a].view, points[a].px, points[a].confidence},
                                            {points[b].view, points[b].px, points[b].confidence}};
        const std::optional<TriangulatedPoint> seed = Triangulate(cameras, two, pair);
        if (!seed || seed->inliers.size() < 2) continue;
        // Every view's nearest same-type point within reach of the seed.
        std::vector<int> chosen;
        for (size_t v = 0; v < views.size(); ++v) {
          Eigen::Vector2d proj;
          if (!cameras[v].Project(seed->point, &proj)) continue;
          int best = -1;
          double nearest = o.max_reprojection_px;
          for (size_t i = 0; i < points.size(); ++i) {
            if (points[i].view != static_cast<int>(v)) continue;
            const double e = (points[i].px - proj).norm();
            if (e <= nearest) nearest = e, best = static_cast<int>(i);
          }
          if (best >= 0) chosen.push_back(best);
        }
        // The pairs of one person's joint mostly collect the same points:
        // each set is triangulated once.
        if (chosen.size() < 2 || !tried.insert(chosen).second) continue;
        std::vector<ViewPixel> seen;
        for (int i : chosen) seen.push_back({points[i].view, points[i].px, points[i].confidence});
        const std::optional<TriangulatedPoint> t = Triangulate(cameras, seen, all);
        if (!t) continue;
        Proposal p;
        for (int i : t->inliers) p.points.push_back(chosen[static_cast<size_t>(i)]);
        p.position = t->point;
        p.rms_px = t->rms_px;
        for (int i : p.points)
          for (int j : p.points) paired[static_cast<size_t>(i) * np + static_cast<size_t>(j)] = 1;
        proposals.push_back(std::move(p));
      }
    std::stable_sort(proposals.begin(), proposals.end(), [](const Proposal& x, const Proposal& y) {
      if (x.points.size() != y.points.size()) return x.points.size() > y.points.size();
      return x.rms_px < y.rms_px;
    });
    std::vector<uint8_t> used(points.size(), 0);
    for (const Proposal& p : proposals) {
      if (std::any_of(p.points.begin(), p.points.end(), [&](int i) { return used[static_cast<size_t>(i)] != 0; }))
        continue;
      JointCandidate c;
      c.type = type;
      c.position = p.position;
      c.rms_px = p.rms_px;
      double conf = 0;
      for (int i : p.points) {
        used[static_cast<size_t>(i)] = 1;
        c.sources.push_back({points[static_cast<size_t>(i)].view, points[static_cast<size_t>(i)].detection});
        conf += points[static_cast<size_t>(i)].confidence;
      }
      std::sort(c.sources.begin(), c.sources.end(),
                [](const JointSource& x, const JointSource& y) { return x.view < y.view; });
      c.confidence = static_cast<float>(conf / static_cast<double>(p.points.size()));
      out->push_back(std::move(c));
    }
  }
  return OkStatus();
}

}  // namespace voxcap
