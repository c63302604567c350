#include "pipeline/pose/distance_field.h"

#include <limits>

namespace voxcap {

namespace {

constexpr float kFar = 1e10f;  // "no occupied voxel on this line's earlier axes"

// One axis of the exact squared Euclidean transform, for a block of lines at
// once: `n` rows of `width` contiguous values, row r at base + r * stride,
// become out[q][x] = min over p of in[p][x] + (q - p)^2. Written by hand
// rather than as the textbook lower envelope of parabolas (Felzenszwalb &
// Huttenlocher), which this replaced: that one walks each line alone with
// data-dependent branches and a division per step, and cost about 1.1 ms of
// a 46k-cell person field; this one runs along the rows' contiguous x
// (vectorised min/add through Eigen), scans p outwards from q and stops once (q - p)^2
// exceeds every value still to beat, and skips rows that hold nothing
// within reach (a row is all far or all reachable after the earlier axes).
// Exact: inputs are integers below 2^24.
void MinPlusParabolaRows(float* base, int n, size_t stride, int width, std::vector<float>* buf,
                         std::vector<uint8_t>* reach) {
  buf->resize(size_t(n) * width);
  reach->resize(n);
  bool any = false;
  for (int r = 0; r < n; ++r) {
    const float* row = base + r * stride;
    std::copy(row, row + width, buf->data() + size_t(r) * width);
    (*reach)[r] = row[0] < kFar;
    any |= (*reach)[r] != 0;
  }
  if (!any) return;  // nothing within reach on these lines: they stay "far"
  const float* in = buf->data();
  const uint8_t* ok = reach->data();
  for (int q = 0; q < n; ++q) {
    float* o = base + q * stride;
    const float* own = in + size_t(q) * width;
    std::copy(own, own + width, o);
    // Eigen's packet code, so the row operations are vectorised at -O2 too.
    Eigen::Map<Eigen::ArrayXf> out(o, width);
    auto bound = [&] { return out.maxCoeff(); };
    float worst = ok[q] ? bound() : kFar;
    for (int d = 1; (q - d >= 0 || q + d < n) && static_cast<float>(d) * d < worst; ++d) {
      const float c = static_cast<float>(d) * d;
      bool changed = false;
      for (const int p : {q - d, q + d}) {
        if (p < 0 || p >= n || !ok[p]) continue;
        out = out.min(Eigen::Map<const Eigen::ArrayXf>(in + size_t(p) * width, width) + c);
        changed = true;
      }
      if (changed) worst = bound();
    }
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
  df.d.assign(n, kFar);
  for (const Eigen::Vector3f& p : voxels) {
    const Eigen::Vector3i g = ((p - lo) / voxel).array().round().cast<int>();
    const size_t i = (size_t(g.z()) * df.ny + g.y()) * df.nx + g.x();
    df.occ[i] = 1;
    df.d[i] = 0;
  }
  static thread_local std::vector<float> buf;
  static thread_local std::vector<uint8_t> reach;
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
  // Second axis (y), a z slice at a time; third (z), a y row at a time.
  const size_t slice = size_t(df.nx) * df.ny;
  for (int zz = 0; zz < df.nz; ++zz)
    MinPlusParabolaRows(&df.d[zz * slice], df.ny, df.nx, df.nx, &buf, &reach);
  for (int y = 0; y < df.ny; ++y)
    MinPlusParabolaRows(&df.d[size_t(y) * df.nx], df.nz, slice, df.nx, &buf, &reach);
  Eigen::Map<Eigen::ArrayXf> all(df.d.data(), static_cast<Eigen::Index>(df.d.size()));
  all = all.sqrt() * voxel;  // vectorised (std::sqrt per value keeps errno handling)
}

}  // namespace voxcap
