#include "pipeline/pose/silhouette.h"

#include <algorithm>
#include <cmath>

namespace voxcap {

void SilhouetteRays(std::span<const Eigen::Vector3d> voxels, double voxel_m,
                    std::span<const Camera> cameras, int per_view, std::vector<SilhouetteRay>* out) {
  out->clear();
  if (voxels.empty() || per_view <= 0 || !(voxel_m > 0)) return;
  std::vector<Eigen::Vector2d> px;
  std::vector<double> foot;
  std::vector<uint8_t> grid;
  std::vector<int> outline;
  for (size_t v = 0; v < cameras.size(); ++v) {
    const Camera& cam = cameras[v];
    const double fold = cam.FoldRadius2();
    px.clear();
    foot.clear();
    for (const Eigen::Vector3d& x : voxels) {
      const Eigen::Vector3d p = cam.cam_from_world * x;
      Eigen::Vector2d q;
      if (!cam.ProjectInView(x, fold, &q)) continue;
      px.push_back(q);
      foot.push_back(cam.fx * voxel_m / p.z());
    }
    if (px.empty()) continue;
    std::vector<double> sorted = foot;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    double cell = std::max(1.0, sorted[sorted.size() / 2]);
    Eigen::Vector2d lo = px[0], hi = px[0];
    for (const Eigen::Vector2d& q : px) lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
    double max_foot = *std::max_element(foot.begin(), foot.end());
    // A grid of at most 512 cells a side (a person is ~60 voxels tall).
    cell = std::max(cell, ((hi - lo).maxCoeff() + 2 * max_foot) / 500.0);
    lo.array() -= max_foot + 2 * cell;
    const int w = static_cast<int>(std::ceil((hi.x() + max_foot + 2 * cell - lo.x()) / cell)) + 1;
    const int h = static_cast<int>(std::ceil((hi.y() + max_foot + 2 * cell - lo.y()) / cell)) + 1;
    grid.assign(static_cast<size_t>(w) * h, 0);
    for (size_t i = 0; i < px.size(); ++i) {
      // A cube's projection reaches beyond its face's half width; 0.6 of
      // the footprint closes the gaps between neighbours' splats.
      const double half = 0.6 * foot[i];
      const int x0 = static_cast<int>((px[i].x() - half - lo.x()) / cell),
                x1 = static_cast<int>((px[i].x() + half - lo.x()) / cell),
                y0 = static_cast<int>((px[i].y() - half - lo.y()) / cell),
                y1 = static_cast<int>((px[i].y() + half - lo.y()) / cell);
      for (int y = std::max(1, y0); y <= std::min(h - 2, y1); ++y)
        for (int x = std::max(1, x0); x <= std::min(w - 2, x1); ++x) grid[size_t(y) * w + x] = 1;
    }
    outline.clear();
    for (int y = 1; y < h - 1; ++y)
      for (int x = 1; x < w - 1; ++x) {
        const size_t i = size_t(y) * w + x;
        if (grid[i] && !(grid[i - 1] && grid[i + 1] && grid[i - w] && grid[i + w]))
          outline.push_back(static_cast<int>(i));
      }
    const Eigen::Vector3d centre = cam.CenterWorld();
    const size_t n = std::min(outline.size(), static_cast<size_t>(per_view));
    for (size_t k = 0; k < n; ++k) {
      const int i = outline[k * outline.size() / n];
      const Eigen::Vector2d pixel(lo.x() + (i % w + 0.5) * cell, lo.y() + (i / w + 0.5) * cell);
      out->push_back({centre, cam.RayWorld(pixel), static_cast<int>(v)});
    }
  }
}

double RaySegmentDistance(const SilhouetteRay& ray, const double* A, const double* B, double* s,
                          double* e) {
  const Eigen::Vector3d& d = ray.direction;
  double w0[3], w1[3], a0 = 0, a1 = 0;
  for (int k = 0; k < 3; ++k) {
    w0[k] = A[k] - ray.origin[k];
    w1[k] = B[k] - A[k];
    a0 += w0[k] * d[k];
    a1 += w1[k] * d[k];
  }
  double w01 = 0, w11 = 1e-12;
  for (int k = 0; k < 3; ++k) {
    w0[k] -= a0 * d[k];
    w1[k] -= a1 * d[k];
    w01 += w0[k] * w1[k];
    w11 += w1[k] * w1[k];
  }
  *s = std::clamp(-w01 / w11, 0.0, 1.0);
  double d2 = 1e-12;
  for (int k = 0; k < 3; ++k) {
    e[k] = w0[k] + *s * w1[k];
    d2 += e[k] * e[k];
  }
  return std::sqrt(d2);
}

}  // namespace voxcap
