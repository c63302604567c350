#include "pipeline/pose/distance_field.h"

#include <limits>

namespace voxcap {

namespace {

// Exact squared Euclidean distance transform, one axis at a time
// (Felzenszwalb & Huttenlocher's lower envelope of parabolas).
void Edt1d(const float* f, int n, int stride, float* out, std::vector<int>* v_buf,
           std::vector<float>* z_buf, std::vector<float>* tmp) {
  std::vector<int>& v = *v_buf;
  std::vector<float>& z = *z_buf;
  v.resize(n);
  z.resize(n + 1);
  tmp->resize(n);
  bool any = false;
  for (int q = 0; q < n; ++q) {
    (*tmp)[q] = f[q * stride];
    any |= (*tmp)[q] < 1e9f;
  }
  if (!any) return;  // nothing within reach on this line: it stays "far"
  const float* g = tmp->data();
  constexpr float kInf = 1e20f;
  int k = 0;
  v[0] = 0;
  z[0] = -kInf;
  z[1] = kInf;
  for (int q = 1; q < n; ++q) {
    float s;
    while (true) {
      s = ((g[q] + q * q) - (g[v[k]] + v[k] * v[k])) / (2.0f * (q - v[k]));
      if (s <= z[k] && k > 0) --k;
      else break;
    }
    if (s <= z[k]) {  // k == 0 and the new parabola dominates
      v[0] = q;
      z[0] = -kInf;
      z[1] = kInf;
      continue;
    }
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = kInf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[k + 1] < q) ++k;
    const float dq = static_cast<float>(q - v[k]);
    out[q * stride] = dq * dq + g[v[k]];
  }
}

}  // namespace

// Fills `df` (its buffers are reused: a fresh 0.3 MB allocation per call
// would be an mmap and page faults every frame).
void BuildField(std::span<const Eigen::Vector3f> voxels, float voxel, float margin,
                DistanceField* out) {
  DistanceField& df = *out;
  df.voxel = voxel;
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e9f), hi = -lo;
  for (const Eigen::Vector3f& p : voxels) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  lo -= Eigen::Vector3f::Constant(margin);
  hi += Eigen::Vector3f::Constant(margin);
  df.origin = lo;
  df.nx = static_cast<int>(std::lround((hi.x() - lo.x()) / voxel)) + 1;
  df.ny = static_cast<int>(std::lround((hi.y() - lo.y()) / voxel)) + 1;
  df.nz = static_cast<int>(std::lround((hi.z() - lo.z()) / voxel)) + 1;
  const size_t n = size_t(df.nx) * df.ny * df.nz;
  df.occ.assign(n, 0);
  constexpr float kFar = 1e10f;
  df.d.assign(n, kFar);
  for (const Eigen::Vector3f& p : voxels) {
    const Eigen::Vector3i g = ((p - lo) / voxel).array().round().cast<int>();
    const size_t i = (size_t(g.z()) * df.ny + g.y()) * df.nx + g.x();
    df.occ[i] = 1;
    df.d[i] = 0;
  }
  std::vector<int> v;
  std::vector<float> z, tmp;
  // First axis: the input is binary, so two scans give each point's distance
  // to the nearest occupied voxel on its row (no parabolas needed).
  for (int zz = 0; zz < df.nz; ++zz)
    for (int y = 0; y < df.ny; ++y) {
      float* row = &df.d[(size_t(zz) * df.ny + y) * df.nx];
      int last = -1 << 20;
      for (int x = 0; x < df.nx; ++x) {
        if (row[x] == 0) last = x;
        const float d = static_cast<float>(x - last);
        row[x] = last < -(1 << 19) ? kFar : d * d;
      }
      last = 1 << 20;
      for (int x = df.nx - 1; x >= 0; --x) {
        if (row[x] == 0) last = x;
        if (last < (1 << 19)) {
          const float d = static_cast<float>(last - x);
          row[x] = std::min(row[x], d * d);
        }
      }
    }
  for (int zz = 0; zz < df.nz; ++zz)
    for (int x = 0; x < df.nx; ++x) {
      float* col = &df.d[size_t(zz) * df.ny * df.nx + x];
      Edt1d(col, df.ny, df.nx, col, &v, &z, &tmp);
    }
  for (int y = 0; y < df.ny; ++y)
    for (int x = 0; x < df.nx; ++x) {
      float* col = &df.d[size_t(y) * df.nx + x];
      Edt1d(col, df.nz, df.nx * df.ny, col, &v, &z, &tmp);
    }
  for (float& d : df.d) d = std::sqrt(d) * voxel;
}

}  // namespace voxcap
