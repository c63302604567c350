#include "pipeline/label/components.h"

#include <algorithm>
#include <deque>
#include <numeric>

namespace voxcap {

namespace {

struct Run {
  uint32_t first;   // index into the voxel list
  uint32_t length;
  int32_t x0, x1;   // inclusive x range
  int32_t cls;
};

inline uint32_t Find(std::vector<uint32_t>& parent, uint32_t a) {
  while (parent[a] != a) {
    parent[a] = parent[parent[a]];  // path halving
    a = parent[a];
  }
  return a;
}

inline void Union(std::vector<uint32_t>& parent, uint32_t a, uint32_t b) {
  a = Find(parent, a);
  b = Find(parent, b);
  if (a == b) return;
  if (a < b) std::swap(a, b);
  parent[a] = b;  // the smaller index is the root: components keep their first run
}

}  // namespace

void ConnectedComponents6(const Volume& volume, const std::vector<uint32_t>& voxels,
                          const int32_t* classes, Components* out) {
  const int nx = volume.dims.x(), ny = volume.dims.y();
  const int64_t rows = int64_t{ny} * volume.dims.z();
  // Runs, in voxel order (so in row order, and by x within a row).
  thread_local std::vector<Run> runs;
  thread_local std::vector<int32_t> row_first, row_count;
  thread_local std::vector<uint32_t> parent;
  runs.clear();
  const size_t n = voxels.size();
  for (size_t i = 0; i < n;) {
    const int32_t cls = classes ? classes[i] : 1;
    if (cls == 0) {
      ++i;
      continue;
    }
    const uint32_t v0 = voxels[i];
    const uint32_t row = v0 / nx;
    size_t j = i + 1;
    while (j < n && voxels[j] == voxels[j - 1] + 1 && voxels[j] / nx == row &&
           (classes ? classes[j] : 1) == cls) {
      ++j;
    }
    const int32_t x0 = static_cast<int32_t>(v0 - row * nx);
    runs.push_back({static_cast<uint32_t>(i), static_cast<uint32_t>(j - i), x0,
                    x0 + static_cast<int32_t>(j - i) - 1, cls});
    i = j;
  }
  row_first.assign(static_cast<size_t>(rows), -1);
  row_count.assign(static_cast<size_t>(rows), 0);
  for (size_t r = 0; r < runs.size(); ++r) {
    const uint32_t row = voxels[runs[r].first] / nx;
    if (row_first[row] < 0) row_first[row] = static_cast<int32_t>(r);
    ++row_count[row];
  }
  parent.resize(runs.size());
  std::iota(parent.begin(), parent.end(), 0u);
  // Merge each row's runs with the overlapping runs of the rows at y - 1 and z - 1.
  for (int64_t row = 0; row < rows; ++row) {
    if (row_first[row] < 0) continue;
    const int y = static_cast<int>(row % ny);
    const int64_t neighbours[2] = {y > 0 ? row - 1 : -1, row >= ny ? row - ny : -1};
    for (int64_t nrow : neighbours) {
      if (nrow < 0 || row_first[nrow] < 0) continue;
      int32_t a = row_first[row], b = row_first[nrow];
      const int32_t a_end = a + row_count[row], b_end = b + row_count[nrow];
      while (a < a_end && b < b_end) {
        const Run& ra = runs[a];
        const Run& rb = runs[b];
        if (ra.x0 <= rb.x1 && rb.x0 <= ra.x1 && ra.cls == rb.cls) Union(parent, a, b);
        if (ra.x1 < rb.x1) {
          ++a;
        } else {
          ++b;
        }
      }
    }
  }
  out->label.assign(n, 0);
  out->size.assign(1, 0);
  out->count = 0;
  thread_local std::vector<int32_t> root_label;
  root_label.assign(runs.size(), 0);
  for (size_t r = 0; r < runs.size(); ++r) {
    const uint32_t root = Find(parent, static_cast<uint32_t>(r));
    if (root_label[root] == 0) {
      root_label[root] = ++out->count;
      out->size.push_back(0);
    }
    const int32_t l = root_label[root];
    std::fill_n(out->label.begin() + runs[r].first, runs[r].length, l);
    out->size[l] += static_cast<int32_t>(runs[r].length);
  }
}

void ConnectedComponents6Bfs(const Volume& volume, const std::vector<uint32_t>& voxels,
                             const int32_t* classes, Components* out) {
  const int64_t nv = volume.NumVoxels();
  // Dense grid: position in the list + 1 (0 = empty).
  std::vector<uint32_t> where(static_cast<size_t>(nv), 0);
  for (size_t i = 0; i < voxels.size(); ++i) {
    if (!classes || classes[i] != 0) where[voxels[i]] = static_cast<uint32_t>(i + 1);
  }
  out->label.assign(voxels.size(), 0);
  out->size.assign(1, 0);
  out->count = 0;
  std::deque<uint32_t> queue;
  for (size_t i = 0; i < voxels.size(); ++i) {
    if (where[voxels[i]] == 0 || out->label[i] != 0) continue;
    const int32_t l = ++out->count;
    out->size.push_back(0);
    out->label[i] = l;
    queue.push_back(static_cast<uint32_t>(i));
    while (!queue.empty()) {
      const uint32_t k = queue.front();
      queue.pop_front();
      ++out->size[l];
      const Eigen::Vector3i c = volume.Coord(voxels[k]);
      for (int axis = 0; axis < 3; ++axis) {
        for (int step : {-1, 1}) {
          Eigen::Vector3i d = c;
          d[axis] += step;
          if (!volume.Contains(d)) continue;
          const uint32_t w = where[volume.Index(d)];
          if (w == 0) continue;
          const uint32_t m = w - 1;
          if (out->label[m] != 0) continue;
          if (classes && classes[m] != classes[k]) continue;
          out->label[m] = l;
          queue.push_back(m);
        }
      }
    }
  }
}

}  // namespace voxcap
