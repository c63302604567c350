// Voxel carving (visual hull): a voxel is kept when the cameras that see it
// agree it projects onto foreground. Projections come from tables built once
// per rig + volume (Feldmann et al.), lens distortion included; whole blocks of
// voxels are rejected early from a coarse "any foreground" tile map of each
// mask, and the rest is carved in parallel over the volume.
//
//   StatusOr<ProjectionTable> table = ProjectionTable::Build(rig, volume);
//   Carver carver(&*table, {});
//   Hull hull;
//   Status s = carver.Carve(masks, &hull);
#pragma once

#include <cstdint>
#include <vector>

#include "pipeline/geometry/rig.h"
#include "pipeline/segment/bitmask.h"
#include "core/status.h"

namespace voxcap {

// Cross-view abstention (off by default; docs/carving.md has its figures):
// a camera whose mask disagrees with all the others over a region next to
// the hull abstains there, instead of carving that region away. The
// candidates are the voxels next to the hull (or next to a candidate) that
// exactly one camera, the dissenter, calls background and at least
// `min_foreground_views` call foreground; a candidate is "needed" when at
// least `min_unexplained_views` cameras see foreground there that no voxel
// of the hull explains. Candidates connected (26-neighbours) through
// candidates of the same dissenter form a region, kept as a whole when at
// least `min_needed_share` of it is needed and it has `min_region_voxels`:
// the hand one camera lost against a floor of its colour is foreground
// beyond the forearm in the others; a phantom shell beside a body projects
// onto that body in the others, explained, and goes.
struct AbstainOptions {
  bool enabled = false;
  int min_foreground_views = 5;
  int min_unexplained_views = 2;
  float min_needed_share = 0.25f;
  int min_region_voxels = 2;
  // Below this height (m, world z) nothing is admitted: a soft floor shadow
  // is foreground in the views that see its dark core.
  double floor_band_m = 0.15;
  // A hull of more voxels (a flooded frame: ~100 people) abstains nowhere;
  // growing around it would cost more than the carving.
  int64_t max_hull_voxels = int64_t{1} << 18;
  Status Check() const;
};

struct CarveOptions {
  // k-of-n: a voxel survives when at most this many of the cameras that see it
  // say background (1 tolerates one missed silhouette). Default 0: all agree.
  int max_background_votes = 0;
  // A camera whose image does not contain the voxel abstains. A voxel needs at
  // least this many cameras that see it (so a voxel no camera sees is empty).
  int min_views = 2;
  bool coarse_to_fine = true;
  // Grow each mask by one pixel before carving. A voxel's centre projects to
  // the nearest pixel centre, up to half a pixel from where the silhouette
  // edge really is; without this, boundary voxels of the true body are lost
  // in some view (hull recall 0.98 instead of >= 0.995 from exact masks).
  bool dilate_masks = true;
  AbstainOptions abstain;
  Status Check() const;
};

// Per camera, per voxel: where the voxel centre lands in that camera's mask
// (packed as mask word index << 6 | bit), or kOutside. Plus, per block of
// kBlock^3 voxels, the tile rectangle its corners project to.
class ProjectionTable {
 public:
  static constexpr uint32_t kOutside = 0xffffffffu;
  static constexpr int kBlock = 4;  // voxels per block edge
  static constexpr int kTile = 8;   // pixels per tile edge in the coarse map
  static constexpr int kBlockVoxels = kBlock * kBlock * kBlock;  // one bit each in a word
  static_assert(kBlockVoxels == 64);

  static StatusOr<ProjectionTable> Build(const Rig& rig, const Volume& volume);

  const Volume& volume() const { return volume_; }
  int num_cameras() const { return static_cast<int>(entries_.size()); }
  int width(int cam) const { return sizes_[cam].first; }
  int height(int cam) const { return sizes_[cam].second; }
  // Block-major: block b's 64 entries start at entries(cam) + 64 b, voxel
  // (x, y, z) of the block at (z % 4) * 16 + (y % 4) * 4 + x % 4; padding
  // voxels of edge blocks are kOutside.
  const uint32_t* entries(int cam) const { return entries_[cam].data(); }
  size_t Slot(int x, int y, int z) const {
    const int64_t b = x / kBlock + int64_t{blocks_.x()} * (y / kBlock + int64_t{blocks_.y()} * (z / kBlock));
    const int local = (z % kBlock) * 16 + (y % kBlock) * 4 + x % kBlock;
    return static_cast<size_t>(b) * kBlockVoxels + static_cast<size_t>(local);
  }
  Eigen::Vector3i blocks() const { return blocks_; }
  struct TileRect {
    uint16_t x0, y0, x1, y1;  // inclusive tile range; x0 > x1 = block not fully in view
  };
  const TileRect* rects(int cam) const { return rects_[cam].data(); }
  // A voxel's width in camera `cam`'s pixels (median over the volume).
  double voxel_pixels(int cam) const { return voxel_px_[cam]; }
  size_t MemoryBytes() const;
  double build_ms() const { return build_ms_; }

 private:
  Volume volume_;
  Eigen::Vector3i blocks_;
  std::vector<std::pair<int, int>> sizes_;
  std::vector<std::vector<uint32_t>> entries_;
  std::vector<std::vector<TileRect>> rects_;
  std::vector<double> voxel_px_;
  double build_ms_ = 0;
};

struct Hull {
  std::vector<uint64_t> occupancy;  // bit v = voxel v (Volume::Index order)
  std::vector<uint32_t> voxels;     // occupied voxel indices, ascending
  std::vector<uint32_t> surface;    // occupied voxels with an empty 6-neighbour, ascending
  bool Get(int64_t v) const { return (occupancy[v >> 6] >> (v & 63)) & 1; }
};

class Carver {
 public:
  Carver(const ProjectionTable* table, const CarveOptions& options)
      : table_(table), options_(options) {}
  // `masks[c]` must match camera c's image size. `abstained` (optional):
  // how many of the hull's voxels cross-view abstention admitted.
  Status Carve(const std::vector<BitMask>& masks, Hull* hull, int64_t* abstained = nullptr) const;

 private:
  const ProjectionTable* table_;
  CarveOptions options_;
};

// The straightforward loop, kept as the benchmark baseline and the test oracle:
// every voxel projected through every camera (with distortion) every frame.
Status CarveNaive(const Rig& rig, const Volume& volume, const std::vector<BitMask>& masks,
                  const CarveOptions& options, Hull* hull);

// Fills voxels and surface from occupancy.
void FinishHull(const Volume& volume, Hull* hull);

}  // namespace voxcap
