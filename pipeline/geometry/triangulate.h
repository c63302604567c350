// A 3D point from its pixels in several calibrated views: linear
// triangulation (DLT on undistorted normalised coordinates) inside a
// consensus over view pairs, so one view that saw something else (a 2D
// detector's keypoint on the wrong limb) is left out rather than pulling the
// point. Used by the real-data tests with a 2D detector's keypoints, and by
// the keypoint path of issue 16.
//
//   std::vector<ViewPixel> seen = {{0, px0}, {2, px2}, {3, px3}};
//   std::optional<TriangulatedPoint> p = Triangulate(rig.cameras, seen, {});
//   if (p) use(p->point, p->inliers.size());
#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "pipeline/geometry/camera.h"

namespace voxcap {

struct ViewPixel {
  int camera = 0;  // index into the camera list
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double weight = 1;  // > 0; e.g. a detector's score
};

struct TriangulationOptions {
  // A view agrees with a point when its pixel lies within this distance of
  // the point's projection.
  double max_reprojection_px = 8;
  int min_views = 2;  // fewest agreeing views for a point
};

struct TriangulatedPoint {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // world, metres
  std::vector<int> inliers;  // the ViewPixel indices (into the input) that agree
  double rms_px = 0;  // reprojection error over the inliers
};

// Nullopt when fewer than min_views views agree on a point in front of all of
// them, or the input is malformed (a camera index out of range, a camera
// seen twice, a weight that is not positive, a pixel that is not finite). Cost: one solve when every
// view agrees with the point of all of them; otherwise O(n^3) in the views
// (every pair proposes), fine for the tens of cameras of a rig.
std::optional<TriangulatedPoint> Triangulate(const std::vector<Camera>& cameras,
                                             const std::vector<ViewPixel>& seen,
                                             const TriangulationOptions& options);

}  // namespace voxcap
