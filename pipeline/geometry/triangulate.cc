#include "pipeline/geometry/triangulate.h"

#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>

namespace voxcap {
namespace {

// Weighted DLT over the views in `use`: each view adds the two rows
// x * P3 - P1 and y * P3 - P2 of its normalised projection P = [R | t].
std::optional<Eigen::Vector3d> Dlt(const std::vector<Camera>& cams, const std::vector<ViewPixel>& seen,
                                   const std::vector<int>& use) {
  // The least-squares null vector of the stacked 2n x 4 system, as the
  // eigenvector of its 4 x 4 normal matrix with the smallest eigenvalue: a
  // fixed-size solve instead of a dynamic SVD, which took two thirds of the
  // keypoint path's time (bench/keypoints_bench). Normalised coordinates
  // keep the squared condition number harmless (tests: 1e-6 m).
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  for (size_t k = 0; k < use.size(); ++k) {
    const ViewPixel& v = seen[use[k]];
    const Camera& c = cams[v.camera];
    const Eigen::Vector2d n = c.Undistort(c.PixelToNormalized(v.pixel));
    const Eigen::Matrix<double, 3, 4> p = c.cam_from_world.matrix().topRows<3>();
    const Eigen::RowVector4d r0 = v.weight * (n.x() * p.row(2) - p.row(0));
    const Eigen::RowVector4d r1 = v.weight * (n.y() * p.row(2) - p.row(1));
    ata += r0.transpose() * r0 + r1.transpose() * r1;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(ata);
  const Eigen::Vector4d h = eig.eigenvectors().col(0);  // eigenvalues ascending
  if (!(std::abs(h.w()) > 1e-12)) return std::nullopt;  // a point at infinity
  return Eigen::Vector3d(h.head<3>() / h.w());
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
  // When every view agrees with the point of all of them, no subset can
  // have more agreeing views: that point is the answer without the
  // consensus (the common case for a keypoint seen right in every view;
  // the consensus is n^2 / 2 more solves).
  {
    std::vector<int> all(static_cast<size_t>(n));
    for (int k = 0; k < n; ++k) all[static_cast<size_t>(k)] = k;
    if (const std::optional<Eigen::Vector3d> p = Dlt(cameras, seen, all)) {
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
      const std::optional<Eigen::Vector3d> p = Dlt(cameras, seen, {i, j});
      if (!p) continue;
      std::vector<int> agree;
      for (int k = 0; k < n; ++k)
        if (Reprojection(cameras, seen[k], *p) <= options.max_reprojection_px) agree.push_back(k);
      if (static_cast<int>(agree.size()) < std::max(2, options.min_views)) continue;
      const std::optional<Eigen::Vector3d> refit = Dlt(cameras, seen, agree);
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
