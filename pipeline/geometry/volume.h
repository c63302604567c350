// The capture volume: an axis-aligned voxel grid given by its min corner, voxel
// size and dims. Linear index = x + nx * (y + ny * z), so x runs fastest.
//
//   Volume vol{{-2, -2, 0}, 0.03, {134, 134, 70}};
//   Eigen::Vector3d c = vol.Center(vol.Index(10, 20, 30));
#pragma once

#include <cstdint>

#include <Eigen/Core>

#include "core/status.h"

namespace voxcap {

struct Volume {
  Eigen::Vector3d min_corner = Eigen::Vector3d::Zero();  // metres
  double voxel_size = 0.03;                              // metres
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();

  // Saturates at INT64_MAX (an unchecked volume's dims may overflow the product).
  int64_t NumVoxels() const;
  Eigen::Vector3d MaxCorner() const { return min_corner + voxel_size * dims.cast<double>(); }

  int64_t Index(int x, int y, int z) const {
    return x + int64_t{dims.x()} * (y + int64_t{dims.y()} * z);
  }
  int64_t Index(const Eigen::Vector3i& c) const { return Index(c.x(), c.y(), c.z()); }
  Eigen::Vector3i Coord(int64_t index) const;
  bool Contains(const Eigen::Vector3i& c) const {
    return (c.array() >= 0).all() && (c.array() < dims.array()).all();
  }
  Eigen::Vector3d Center(const Eigen::Vector3i& c) const {
    return min_corner + voxel_size * (c.cast<double>().array() + 0.5).matrix();
  }
  Eigen::Vector3d Center(int64_t index) const { return Center(Coord(index)); }
  // The voxel containing a world point; false when the point is outside the grid.
  bool WorldToCoord(const Eigen::Vector3d& p, Eigen::Vector3i* c) const;

  Status Check() const;
};

}  // namespace voxcap
