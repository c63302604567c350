// Connected components of a set of occupied voxels, 6-connected (faces).
//
// The fast labeler works on x-runs: consecutive occupied voxels of one row
// are one node, runs of neighbouring rows (y - 1, z - 1) that overlap in x
// are merged with a union-find, so the work is per run, not per voxel face.
// A breadth-first labeler is kept as the test oracle. Both number components
// in the order of their smallest voxel index, so their outputs are identical.
//
//   Components cc;
//   ConnectedComponents6(volume, hull.voxels, nullptr, &cc);
//   // cc.label[i] is the component of hull.voxels[i], cc.size[k] its voxel count
#pragma once

#include <cstdint>
#include <vector>

#include "pipeline/geometry/volume.h"

namespace voxcap {

struct Components {
  std::vector<int32_t> label;  // per input voxel, 1..count; 0 = excluded (class 0)
  std::vector<int32_t> size;   // size[k], k = 1..count (size[0] unused, 0)
  int count = 0;
};

// `voxels`: distinct Volume::Index values in ascending order (a Hull's list).
// `classes` (optional, one per voxel): only voxels of equal class connect;
// class 0 voxels are left out (label 0).
void ConnectedComponents6(const Volume& volume, const std::vector<uint32_t>& voxels,
                          const int32_t* classes, Components* out);

// The straightforward breadth-first flood fill over a dense grid (oracle).
void ConnectedComponents6Bfs(const Volume& volume, const std::vector<uint32_t>& voxels,
                             const int32_t* classes, Components* out);

}  // namespace voxcap
