#include "pipeline/geometry/volume.h"

#include "core/text.h"

#include <cmath>
#include <cstdint>

namespace voxcap {

Eigen::Vector3i Volume::Coord(int64_t index) const {
  const int64_t nx = dims.x(), ny = dims.y();
  const int x = static_cast<int>(index % nx);
  const int64_t rest = index / nx;
  return {x, static_cast<int>(rest % ny), static_cast<int>(rest / ny)};
}

bool Volume::WorldToCoord(const Eigen::Vector3d& p, Eigen::Vector3i* c) const {
  const Eigen::Vector3d f = (p - min_corner) / voxel_size;
  for (int i = 0; i < 3; ++i) {
    if (!(f[i] >= 0) || f[i] >= dims[i]) return false;
  }
  *c = f.array().floor().cast<int>().matrix();
  return true;
}

int64_t Volume::NumVoxels() const {
  int64_t n = 0;
  return CheckedMul({dims.x(), dims.y(), dims.z()}, &n) ? n : INT64_MAX;
}

Status Volume::Check() const {
  if (!min_corner.allFinite()) return InvalidArgumentError("volume.min_corner: not finite");
  if (!(voxel_size > 0) || !std::isfinite(voxel_size)) {
    return InvalidArgumentError("volume.voxel_size: must be a positive number of metres");
  }
  if ((dims.array() <= 0).any()) return InvalidArgumentError("volume.dims: must be positive");
  // Checked: three int32 dims can wrap an int64 product (2^21 * 2^21 * 2^22 = 0).
  int64_t n = 0;
  if (!CheckedMul({dims.x(), dims.y(), dims.z()}, &n) || n > (int64_t{1} << 31)) {
    return InvalidArgumentError("volume.dims: more than 2^31 voxels");
  }
  return OkStatus();
}

}  // namespace voxcap
