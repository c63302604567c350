#include "pipeline/carve/carver.h"

#include "pipeline/segment/morphology.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <mutex>

#include <tbb/combinable.h>
#include <tbb/parallel_for.h>

namespace voxcap {

Status CarveOptions::Check() const {
  if (max_background_votes < 0) return InvalidArgumentError("max_background_votes must be >= 0");
  if (min_views < 1) return InvalidArgumentError("min_views must be >= 1");
  return OkStatus();
}

StatusOr<ProjectionTable> ProjectionTable::Build(const Rig& rig, const Volume& volume) {
  VOXCAP_RETURN_IF_ERROR(rig.Check());
  VOXCAP_RETURN_IF_ERROR(volume.Check());
  if (volume.NumVoxels() >= (int64_t{1} << 32) - 1) {
    return InvalidArgumentError("volume: too many voxels for 32-bit indices");
  }
  const auto t0 = std::chrono::steady_clock::now();
  ProjectionTable t;
  t.volume_ = volume;
  const Eigen::Vector3i d = volume.dims;
  t.blocks_ = (d.array() + kBlock - 1) / kBlock;
  const int64_t nb = int64_t{t.blocks_.x()} * t.blocks_.y() * t.blocks_.z();
  for (const Camera& cam : rig.cameras) {
    t.sizes_.emplace_back(cam.width, cam.height);
    const uint32_t wpr = static_cast<uint32_t>((cam.width + 63) / 64);
    const double fold = cam.FoldRadius2();
    std::vector<uint32_t> e(static_cast<size_t>(nb) * kBlockVoxels, kOutside);
    tbb::parallel_for(0, d.z(), [&](int z) {
      for (int y = 0; y < d.y(); ++y) {
        for (int x = 0; x < d.x(); ++x) {
          const size_t v = t.Slot(x, y, z);
          Eigen::Vector2d px;
          if (!cam.ProjectInView(volume.Center(Eigen::Vector3i(x, y, z)), fold, &px)) continue;
          const uint32_t ix = static_cast<uint32_t>(std::clamp<long>(std::lround(px.x()), 0, cam.width - 1));
          const uint32_t iy = static_cast<uint32_t>(std::clamp<long>(std::lround(px.y()), 0, cam.height - 1));
          e[v] = ((iy * wpr + (ix >> 6)) << 6) | (ix & 63);
        }
      }
    });
    // Block rectangles: the block's 8 outer corners, 2 px margin for the bowing
    // of edges under lens distortion. A block not wholly in view gets an empty
    // rectangle: that camera cannot reject the whole block.
    std::vector<TileRect> rects(nb);
    const int tiles_x = (cam.width + kTile - 1) / kTile, tiles_y = (cam.height + kTile - 1) / kTile;
    tbb::parallel_for(int64_t{0}, nb, [&](int64_t b) {
      const int bx = static_cast<int>(b % t.blocks_.x());
      const int by = static_cast<int>((b / t.blocks_.x()) % t.blocks_.y());
      const int bz = static_cast<int>(b / (int64_t{t.blocks_.x()} * t.blocks_.y()));
      const Eigen::Vector3d lo =
          volume.min_corner + volume.voxel_size * Eigen::Vector3d(bx, by, bz) * kBlock;
      const Eigen::Vector3d hi =
          (volume.min_corner + volume.voxel_size * (Eigen::Vector3d(bx + 1, by + 1, bz + 1) * kBlock))
              .cwiseMin(volume.MaxCorner());
      double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
      bool ok = true;
      for (int k = 0; k < 8 && ok; ++k) {
        const Eigen::Vector3d p((k & 1) ? hi.x() : lo.x(), (k & 2) ? hi.y() : lo.y(),
                                (k & 4) ? hi.z() : lo.z());
        Eigen::Vector2d px;
        ok = cam.ProjectInView(p, fold, &px);
        if (!ok) break;
        x0 = std::min(x0, px.x()), y0 = std::min(y0, px.y());
        x1 = std::max(x1, px.x()), y1 = std::max(y1, px.y());
      }
      TileRect r{1, 0, 0, 0};
      if (ok) {
        const int tx0 = std::max(0, static_cast<int>(std::floor((x0 - 2) / kTile)));
        const int ty0 = std::max(0, static_cast<int>(std::floor((y0 - 2) / kTile)));
        const int tx1 = std::min(tiles_x - 1, static_cast<int>(std::floor((x1 + 2) / kTile)));
        const int ty1 = std::min(tiles_y - 1, static_cast<int>(std::floor((y1 + 2) / kTile)));
        r = TileRect{static_cast<uint16_t>(tx0), static_cast<uint16_t>(ty0),
                     static_cast<uint16_t>(tx1), static_cast<uint16_t>(ty1)};
      }
      rects[b] = r;
    });
    t.entries_.push_back(std::move(e));
    t.rects_.push_back(std::move(rects));
  }
  t.build_ms_ =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return t;
}

size_t ProjectionTable::MemoryBytes() const {
  size_t n = 0;
  for (const auto& e : entries_) n += e.size() * sizeof(uint32_t);
  for (const auto& r : rects_) n += r.size() * sizeof(TileRect);
  return n;
}

namespace {

// Summed-area table of "this 8x8 tile has foreground", for O(1) rectangle tests.
struct TileSums {
  int tx = 0, ty = 0;
  std::vector<int32_t> sat;  // (ty + 1) x (tx + 1)
  bool AnyIn(const ProjectionTable::TileRect& r) const {
    const int w = tx + 1;
    const int32_t s = sat[(r.y1 + 1) * w + (r.x1 + 1)] - sat[r.y0 * w + (r.x1 + 1)] -
                      sat[(r.y1 + 1) * w + r.x0] + sat[r.y0 * w + r.x0];
    return s != 0;
  }
};

void BuildTileSums(const BitMask& m, TileSums* t) {
  constexpr int kT = ProjectionTable::kTile;
  t->tx = (m.width() + kT - 1) / kT;
  t->ty = (m.height() + kT - 1) / kT;
  const int w = t->tx + 1;
  t->sat.assign(static_cast<size_t>(t->ty + 1) * w, 0);
  const int nw = m.words_per_row();
  std::vector<uint64_t> acc(nw);
  for (int ty = 0; ty < t->ty; ++ty) {
    std::fill(acc.begin(), acc.end(), 0);
    for (int y = ty * kT; y < std::min(m.height(), (ty + 1) * kT); ++y) {
      const uint64_t* row = m.Row(y);
      for (int k = 0; k < nw; ++k) acc[k] |= row[k];
    }
    int32_t run = 0;
    for (int tx = 0; tx < t->tx; ++tx) {
      const uint64_t byte = (acc[tx / 8] >> (8 * (tx % 8))) & 0xff;  // 8 tiles per word
      run += byte != 0;
      t->sat[(ty + 1) * w + tx + 1] = t->sat[ty * w + tx + 1] + run;
    }
  }
}

// Bit-sliced counters: 64 voxels at once, plane i holds bit i of each count.
constexpr int kCountPlanes = 8;  // counts up to 255 cameras

inline void CountUp(uint64_t add, uint64_t* planes) {
  for (int i = 0; i < kCountPlanes && add; ++i) {
    const uint64_t carry = planes[i] & add;
    planes[i] ^= add;
    add = carry;
  }
}

// Which of the 64 counts are >= k.
inline uint64_t AtLeast(const uint64_t* planes, int k) {
  if (k <= 0) return ~uint64_t{0};
  if (k >= (1 << kCountPlanes)) return 0;
  uint64_t gt = 0, eq = ~uint64_t{0};
  for (int i = kCountPlanes - 1; i >= 0; --i) {
    if ((k >> i) & 1) {
      eq &= planes[i];
    } else {
      gt |= eq & planes[i];
      eq &= ~planes[i];
    }
  }
  return gt | eq;
}

// The block loop. Blocks that more than m fully seeing cameras find empty
// (per the tile sums) are skipped. In the others, each camera turns its 64
// table entries (contiguous: the table is block-major) into a "sees" and a
// "background" bit per voxel; counters of both decide. Voxels already carved
// are not looked up again, and a block stops as soon as none is left.
void CarveBlocks(const ProjectionTable& t, const CarveOptions& options,
                 const std::vector<TileSums>* tiles, const std::vector<const uint64_t*>& words,
                 uint64_t* occ) {
  const Volume& vol = t.volume();
  const Eigen::Vector3i d = vol.dims, nb = t.blocks();
  const int nc = t.num_cameras();
  const int m = options.max_background_votes, min_views = options.min_views;
  constexpr int kB = ProjectionTable::kBlock;
  tbb::parallel_for(0, nb.z(), [&](int bz) {
    for (int by = 0; by < nb.y(); ++by) {
      for (int bx = 0; bx < nb.x(); ++bx) {
        const int64_t b = bx + int64_t{nb.x()} * (by + int64_t{nb.y()} * bz);
        if (tiles) {
          int empty_views = 0;
          for (int c = 0; c < nc && empty_views <= m; ++c) {
            const auto& r = t.rects(c)[b];
            if (r.x0 <= r.x1 && !(*tiles)[c].AnyIn(r)) ++empty_views;
          }
          if (empty_views > m) continue;
        }
        uint64_t alive = ~uint64_t{0};
        uint64_t seen[kCountPlanes] = {}, background[kCountPlanes] = {};
        for (int c = 0; c < nc && alive; ++c) {
          const uint32_t* e = t.entries(c) + b * ProjectionTable::kBlockVoxels;
          const uint64_t* w = words[c];
          uint64_t in = 0, fg = 0;
          for (uint64_t rest = alive; rest; rest &= rest - 1) {
            const int l = std::countr_zero(rest);
            const uint32_t entry = e[l];
            if (entry == ProjectionTable::kOutside) continue;
            in |= uint64_t{1} << l;
            fg |= ((w[entry >> 6] >> (entry & 63)) & 1) << l;
          }
          CountUp(in, seen);
          CountUp(in & ~fg, background);
          alive &= ~AtLeast(background, m + 1);
        }
        alive &= AtLeast(seen, min_views);
        for (; alive; alive &= alive - 1) {
          const int l = std::countr_zero(alive);
          const int x = bx * kB + (l & 3), y = by * kB + ((l >> 2) & 3), z = bz * kB + (l >> 4);
          if (x >= d.x() || y >= d.y() || z >= d.z()) continue;  // padding of an edge block
          const int64_t v = vol.Index(x, y, z);
          std::atomic_ref<uint64_t>(occ[v >> 6]).fetch_or(uint64_t{1} << (v & 63),
                                                          std::memory_order_relaxed);
        }
      }
    }
  });
}

}  // namespace

void FinishHull(const Volume& volume, Hull* hull) {
  hull->voxels.clear();
  hull->surface.clear();
  const int64_t nv = volume.NumVoxels();
  for (size_t k = 0; k < hull->occupancy.size(); ++k) {
    uint64_t w = hull->occupancy[k];
    while (w) {
      const int b = std::countr_zero(w);
      w &= w - 1;
      const int64_t v = static_cast<int64_t>(k) * 64 + b;
      if (v < nv) hull->voxels.push_back(static_cast<uint32_t>(v));
    }
  }
  const int64_t sx = 1, sy = volume.dims.x(), sz = int64_t{volume.dims.x()} * volume.dims.y();
  for (uint32_t v : hull->voxels) {
    const Eigen::Vector3i c = volume.Coord(v);
    bool surface = false;
    for (int a = 0; a < 3 && !surface; ++a) {
      const int64_t step = a == 0 ? sx : (a == 1 ? sy : sz);
      surface |= c[a] == 0 || c[a] == volume.dims[a] - 1 || !hull->Get(v - step) ||
                 !hull->Get(v + step);
    }
    if (surface) hull->surface.push_back(v);
  }
}

Status Carver::Carve(const std::vector<BitMask>& input_masks, Hull* hull) const {
  VOXCAP_RETURN_IF_ERROR(options_.Check());
  std::vector<BitMask> dilated;
  if (options_.dilate_masks) {
    dilated.resize(input_masks.size());
    tbb::parallel_for(size_t{0}, input_masks.size(),
                      [&](size_t c) { Dilate3x3(input_masks[c], &dilated[c]); });
  }
  const std::vector<BitMask>& masks = options_.dilate_masks ? dilated : input_masks;
  const ProjectionTable& t = *table_;
  const int nc = t.num_cameras();
  if (static_cast<int>(masks.size()) != nc) {
    return InvalidArgumentError("carve: " + std::to_string(masks.size()) + " masks for " +
                                std::to_string(nc) + " cameras");
  }
  for (int c = 0; c < nc; ++c) {
    if (masks[c].width() != t.width(c) || masks[c].height() != t.height(c)) {
      return InvalidArgumentError("carve: mask " + std::to_string(c) + " is " +
                                  std::to_string(masks[c].width()) + "x" +
                                  std::to_string(masks[c].height()) + ", camera is " +
                                  std::to_string(t.width(c)) + "x" + std::to_string(t.height(c)));
    }
  }
  std::vector<TileSums> tiles(nc);
  if (options_.coarse_to_fine) {
    tbb::parallel_for(0, nc, [&](int c) { BuildTileSums(masks[c], &tiles[c]); });
  }
  const Volume& vol = t.volume();
  hull->occupancy.assign((vol.NumVoxels() + 63) / 64, 0);
  std::vector<const uint64_t*> words(nc);
  for (int c = 0; c < nc; ++c) words[c] = masks[c].Row(0);
  CarveBlocks(t, options_, options_.coarse_to_fine ? &tiles : nullptr, words,
              hull->occupancy.data());
  FinishHull(vol, hull);
  return OkStatus();
}

Status CarveNaive(const Rig& rig, const Volume& volume, const std::vector<BitMask>& input_masks,
                  const CarveOptions& options, Hull* hull) {
  VOXCAP_RETURN_IF_ERROR(options.Check());
  if (input_masks.size() != rig.cameras.size()) return InvalidArgumentError("carve: mask count");
  std::vector<BitMask> masks = input_masks;
  if (options.dilate_masks) {
    for (size_t c = 0; c < masks.size(); ++c) Dilate3x3(input_masks[c], &masks[c]);
  }
  hull->occupancy.assign((volume.NumVoxels() + 63) / 64, 0);
  std::vector<double> folds;
  for (const Camera& cam : rig.cameras) folds.push_back(cam.FoldRadius2());
  for (int z = 0; z < volume.dims.z(); ++z) {
    for (int y = 0; y < volume.dims.y(); ++y) {
      for (int x = 0; x < volume.dims.x(); ++x) {
        const Eigen::Vector3d p = volume.Center(Eigen::Vector3i(x, y, z));
        int seen = 0, background = 0;
        for (size_t c = 0; c < rig.cameras.size(); ++c) {
          const Camera& cam = rig.cameras[c];
          Eigen::Vector2d px;
          if (!cam.ProjectInView(p, folds[c], &px)) continue;
          ++seen;
          const int ix = std::clamp<int>(static_cast<int>(std::lround(px.x())), 0, cam.width - 1);
          const int iy = std::clamp<int>(static_cast<int>(std::lround(px.y())), 0, cam.height - 1);
          if (!masks[c].Get(ix, iy)) ++background;
        }
        if (background <= options.max_background_votes && seen >= options.min_views) {
          const int64_t v = volume.Index(x, y, z);
          hull->occupancy[v >> 6] |= uint64_t{1} << (v & 63);
        }
      }
    }
  }
  FinishHull(volume, hull);
  return OkStatus();
}

}  // namespace voxcap
