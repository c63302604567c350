#include "pipeline/geometry/triangulate.h"

#include <cmath>
#include <limits>

#include <Eigen/Cholesky>

namespace voxcap {
namespace {

// A view's two DLT rows, x * P3 - P1 and y * P3 - P2 of its normalised
// projection P = [R | t] at its undistorted normalised coordinates, times
// its weight: computed once per Triangulate call (the undistortion is
// iterative), summed by Dlt for each subset of views.
struct DltRows {
  Eigen::RowVector4d r0, r1;
};

DltRows Rows(const Camera& c, const ViewPixel& v) {
  const Eigen::Vector2d n = c.Undistort(c.PixelToNormalized(v.pixel));
  const Eigen::Matrix<double, 3, 4> p = c.cam_from_world.matrix().topRows<3>();
  return {v.weight * (n.x() * p.row(2) - p.row(0)), v.weight * (n.y() * p.row(2) - p.row(1))};
}

// Weighted linear triangulation over the views in `use`: the point X that
// minimises the sum of squared rows . (X, 1), from the 3 x 3 normal
// equations (a fixed-size Cholesky solve; the homogeneous form's 4 x 4
// eigen-solve was two thirds of the keypoint path's time, and a dynamic
// SVD before it five times more). Nullopt when the rays are (nearly)
// parallel: the system has no single point.
std::optional<Eigen::Vector3d> Dlt(const std::vector<DltRows>& rows, const std::vector<int>& use) {
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  for (int k : use) {
    const DltRows& r = rows[static_cast<size_t>(k)];
    ata.noalias() += r.r0.transpose() * r.r0 + r.r1.transpose() * r.r1;
  }
  const Eigen::Matrix3d a = ata.topLeftCorner<3, 3>();
  const Eigen::LLT<Eigen::Matrix3d> llt(a);
  if (llt.info() != Eigen::Success) return std::nullopt;
  // Rays within ~0.1 degree of each other leave a smallest pivot this small
  // against the largest: the point is not pinned along them.
  const Eigen::Vector3d d = llt.matrixL().toDenseMatrix().diagonal();
  if (!(d.minCoeff() > 1e-5 * d.maxCoeff())) return std::nullopt;
  const Eigen::Vector3d x = llt.solve(-ata.topRightCorner<3, 1>());
  if (!x.allFinite()) return std::nullopt;
  return x;
}

// Pixel distance of `seen[i]` from the projection of p; infinity behind the camera.
double Reprojection(const std::vector<Camera>& cams, const ViewPixel& v, const Eigen::Vector3d& p) {
  Eigen::Vector2d px;
  if (!cams[v.camera].Project(p, &px)) return std::numeric_limits<double>::infinity();
  return (px - v.pixel).norm();
}

}  // namespace

std::optional<TriangulatedPoint> Triangulate(const std::vector<Camera>& cameras,
                                             const std::vector<ViewPixel>& seen,
                                             const TriangulationOptions& options) {
  const int n = static_cast<int>(seen.size());
  std::vector<bool> used(cameras.size(), false);
  for (const ViewPixel& v : seen) {
    if (v.camera < 0 || v.camera >= static_cast<int>(cameras.size()) || !(v.weight > 0) ||
        !v.pixel.allFinite() || used[v.camera])
      return std::nullopt;
    used[v.camera] = true;
  }
  if (n < std::max(2, options.min_views)) return std::nullopt;
  std::vector<DltRows> rows(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) rows[static_cast<size_t>(k)] = Rows(cameras[seen[k].camera], seen[k]);
  // When every view agrees with the point of all of them, no subset can
  // have more agreeing views: that point is the answer without the
  // consensus (the common case for a keypoint seen right in every view;
  // the consensus is n^2 / 2 more solves).
  {
    std::vector<int> all(static_cast<size_t>(n));
    for (int k = 0; k < n; ++k) all[static_cast<size_t>(k)] = k;
    if (const std::optional<Eigen::Vector3d> p = Dlt(rows, all)) {
      double sq = 0;
      bool ok = true;
      for (int k = 0; k < n && ok; ++k) {
        const double e = Reprojection(cameras, seen[k], *p);
        ok = e <= options.max_reprojection_px;
        sq += e * e;
      }
      if (ok) return TriangulatedPoint{*p, std::move(all), std::sqrt(sq / n)};
    }
  }
  // Every pair proposes a point; the proposal with the most agreeing views
  // (then the smallest error) is refitted on them.
  std::optional<TriangulatedPoint> best;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const std::optional<Eigen::Vector3d> p = Dlt(rows, {i, j});
      if (!p) continue;
      std::vector<int> agree;
      for (int k = 0; k < n; ++k)
        if (Reprojection(cameras, seen[k], *p) <= options.max_reprojection_px) agree.push_back(k);
      if (static_cast<int>(agree.size()) < std::max(2, options.min_views)) continue;
      const std::optional<Eigen::Vector3d> refit = Dlt(rows, agree);
      if (!refit) continue;
      TriangulatedPoint t;
      t.point = *refit;
      double sq = 0;
      bool ok = true;
      for (int k : agree) {
        const double e = Reprojection(cameras, seen[k], t.point);
        ok = ok && e <= options.max_reprojection_px;
        sq += e * e;
      }
      if (!ok) continue;  // the refit left a view behind or outside the tolerance
      t.inliers = std::move(agree);
      t.rms_px = std::sqrt(sq / t.inliers.size());
      if (!best || t.inliers.size() > best->inliers.size() ||
          (t.inliers.size() == best->inliers.size() && t.rms_px < best->rms_px))
        best = std::move(t);
    }
  return best;
}

}  // namespace voxcap
