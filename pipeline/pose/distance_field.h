// The articulated refinement's distance field (internal to voxcap_pose):
// metres from each point of a person's box to the nearest occupied voxel,
// sampled trilinearly by the Ceres costs (also on Jets).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <ceres/jet.h>

namespace voxcap {

inline double Scalar(double x) { return x; }
template <typename J, int N>
inline double Scalar(const ceres::Jet<J, N>& x) {
  return x.a;
}

// A dense distance field over the person's box: metres from each grid point
// to the nearest occupied voxel centre (0 on occupied voxels).
struct DistanceField {
  Eigen::Vector3f origin;
  float voxel = 0;
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> d;
  std::vector<uint8_t> occ;

  float At(int x, int y, int z) const {
    x = std::clamp(x, 0, nx - 1);
    y = std::clamp(y, 0, ny - 1);
    z = std::clamp(z, 0, nz - 1);
    return d[(size_t(z) * ny + y) * nx + x];
  }
  template <typename T>
  T Sample(const T* p) const {
    T g[3];
    int i[3];
    T f[3];
    double outside = 0;
    const int n[3] = {nx, ny, nz};
    for (int a = 0; a < 3; ++a) {
      g[a] = (p[a] - double(origin[a])) / double(voxel);
      const double s = Scalar(g[a]);
      int k = static_cast<int>(std::floor(s));
      if (k < 0) {
        outside += (0 - s) * voxel;
        k = 0;
        g[a] = T(0);
      } else if (k > n[a] - 2) {
        outside += std::max(0.0, s - (n[a] - 1)) * voxel;
        k = n[a] - 2;
        if (s > n[a] - 1) g[a] = T(n[a] - 1);
      }
      i[a] = k;
      f[a] = g[a] - double(k);
    }
    T v = T(0);
    for (int c = 0; c < 8; ++c) {
      const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
      const T w = (dx ? f[0] : T(1) - f[0]) * (dy ? f[1] : T(1) - f[1]) *
                  (dz ? f[2] : T(1) - f[2]);
      v += w * double(At(i[0] + dx, i[1] + dy, i[2] + dz));
    }
    return v + outside;
  }
};

// Fills `df` (its buffers are reused: a fresh 0.3 MB allocation per call
// would be an mmap and page faults every frame).
void BuildField(std::span<const Eigen::Vector3f> voxels, float voxel, float margin,
                DistanceField* out);

}  // namespace voxcap
