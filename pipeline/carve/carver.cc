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
  if (abstain.enabled && max_background_votes != 0) {
    return InvalidArgumentError("abstain needs max_background_votes 0 (k-of-n already lets one camera disagree)");
  }
  return abstain.Check();
}

Status AbstainOptions::Check() const {
  if (min_foreground_views < 1 || min_foreground_views > 255) {
    return InvalidArgumentError("abstain.min_foreground_views must be in [1, 255]");
  }
  if (min_unexplained_views < 0 || min_unexplained_views > min_foreground_views) {
    return InvalidArgumentError("abstain.min_unexplained_views must be in [0, min_foreground_views]");
  }
  if (!(min_needed_share >= 0 && min_needed_share <= 1)) {
    return InvalidArgumentError("abstain.min_needed_share must be in [0, 1]");
  }
  if (min_region_voxels < 1) return InvalidArgumentError("abstain.min_region_voxels must be >= 1");
  if (!std::isfinite(floor_band_m)) return InvalidArgumentError("abstain.floor_band_m must be finite");
  if (max_hull_voxels < 1) return InvalidArgumentError("abstain.max_hull_voxels must be >= 1");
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
    // A voxel's width in pixels: the largest image step of its three edges,
    // median over a coarse grid of the volume's voxels in view.
    std::vector<double> widths;
    const Eigen::Vector3i step = (d / 8).cwiseMax(Eigen::Vector3i::Ones());
    for (int z = 0; z < d.z(); z += step.z()) {
      for (int y = 0; y < d.y(); y += step.y()) {
        for (int x = 0; x < d.x(); x += step.x()) {
          const Eigen::Vector3d c = volume.Center(Eigen::Vector3i(x, y, z));
          Eigen::Vector2d p0;
          if (!cam.ProjectInView(c, fold, &p0)) continue;
          double w = 0;
          bool ok = true;
          for (int a = 0; a < 3 && ok; ++a) {
            Eigen::Vector2d p1;
            ok = cam.ProjectInView(c + volume.voxel_size * Eigen::Vector3d::Unit(a), fold, &p1);
            if (ok) w = std::max(w, (p1 - p0).norm());
          }
          if (ok) widths.push_back(w);
        }
      }
    }
    double median = 1;
    if (!widths.empty()) {
      std::nth_element(widths.begin(), widths.begin() + widths.size() / 2, widths.end());
      median = widths[widths.size() / 2];
    }
    t.voxel_px_.push_back(median);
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

namespace {

// Cross-view abstention (AbstainOptions), on the carved hull and the masks
// the carver read. Hand-written: a region growing over the few thousand
// voxels around the hull, which no library does for us.
// `one_off`: the voxels at most one camera calls background (a carving
// with k-of-n, m = 1); the candidates are among them.
int64_t Abstain(const ProjectionTable& t, const CarveOptions& options,
                const std::vector<BitMask>& masks, const std::vector<uint64_t>& one_off, Hull* hull) {
  const AbstainOptions& ab = options.abstain;
  const Volume& vol = t.volume();
  const int nc = t.num_cameras();
  // The growing stops past 2^16 candidates: it would cost more than the
  // carving. (A flooded hull never gets here: max_hull_voxels.)
  constexpr size_t kMaxCandidates = size_t{1} << 16;
  // What the hull explains in each view: its voxels' centres, grown by half
  // a voxel's width and the pixel the carver grows each mask by; the rest
  // of the mask is foreground no voxel of the hull accounts for.
  std::vector<BitMask> unexplained(nc);
  tbb::parallel_for(0, nc, [&](int c) {
    BitMask e(masks[c].width(), masks[c].height()), grown;
    uint64_t* bits = e.Row(0);
    for (uint32_t v : hull->voxels) {
      const Eigen::Vector3i p = vol.Coord(v);
      const uint32_t entry = t.entries(c)[t.Slot(p.x(), p.y(), p.z())];
      if (entry != ProjectionTable::kOutside) bits[entry >> 6] |= uint64_t{1} << (entry & 63);
    }
    const int r = static_cast<int>(std::ceil(0.5 * t.voxel_pixels(c))) + 1;
    for (int k = 0; k < r; ++k) {
      Dilate3x3(e, &grown);
      std::swap(e, grown);
    }
    BitMask& u = unexplained[c];
    u = masks[c];
    for (int y = 0; y < u.height(); ++y) {
      uint64_t* row = u.Row(y);
      const uint64_t* er = e.Row(y);
      for (int k = 0; k < u.words_per_row(); ++k) row[k] &= ~er[k];
    }
  });
  const int floor_band = static_cast<int>(std::ceil((ab.floor_band_m - vol.min_corner.z()) / vol.voxel_size));
  const int64_t nv = vol.NumVoxels();
  std::vector<uint64_t> tested((nv + 63) / 64, 0);
  auto get = [](const std::vector<uint64_t>& b, int64_t v) { return (b[v >> 6] >> (v & 63)) & 1; };
  auto set = [](std::vector<uint64_t>& b, int64_t v) { b[v >> 6] |= uint64_t{1} << (v & 63); };
  // A candidate: exactly one camera calls it background, enough call it
  // foreground. Returns the dissenting camera (-1: not a candidate) and
  // whether enough of the others see foreground there the hull leaves
  // unexplained.
  auto candidate = [&](const Eigen::Vector3i& p, bool* needed) {
    const size_t slot = t.Slot(p.x(), p.y(), p.z());
    int seen = 0, fg = 0, unexpl = 0, against = -1;
    for (int c = 0; c < nc; ++c) {
      const uint32_t e = t.entries(c)[slot];
      if (e == ProjectionTable::kOutside) continue;
      ++seen;
      if ((masks[c].Row(0)[e >> 6] >> (e & 63)) & 1) {
        ++fg;
        unexpl += (unexplained[c].Row(0)[e >> 6] >> (e & 63)) & 1;
      } else {
        if (against >= 0) return -1;  // two cameras disagree: carved
        against = c;
      }
    }
    *needed = unexpl >= ab.min_unexplained_views;
    return seen >= options.min_views && fg >= ab.min_foreground_views ? against : -1;
  };
  // Grow from the hull's surface through candidates (a lost hand's first
  // layer of voxels is explained by the forearm beside it; the layers past
  // it are not, so the growing must pass through the first).
  struct Candidate {
    uint32_t voxel;
    int against;
    bool needed;
  };
  std::vector<Candidate> found;
  std::vector<uint32_t> frontier(hull->surface.begin(), hull->surface.end());
  auto neighbours = [&](const Eigen::Vector3i& p, auto&& visit) {
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const Eigen::Vector3i q = p + Eigen::Vector3i(dx, dy, dz);
          if ((q.array() < 0).any() || (q.array() >= vol.dims.array()).any()) continue;
          visit(q);
        }
      }
    }
  };
  while (!frontier.empty() && found.size() < kMaxCandidates) {
    const uint32_t v = frontier.back();
    frontier.pop_back();
    neighbours(vol.Coord(v), [&](const Eigen::Vector3i& q) {
      if (q.z() < floor_band) return;
      const int64_t i = vol.Index(q);
      if (get(tested, i) || hull->Get(i) || !get(one_off, i)) return;
      set(tested, i);
      bool needed = false;
      const int c = candidate(q, &needed);
      if (c < 0) return;
      found.push_back({static_cast<uint32_t>(i), c, needed});
      frontier.push_back(static_cast<uint32_t>(i));
    });
  }
  if (found.empty()) return 0;
  // Regions: candidates connected through candidates of the same dissenter.
  // A region is the dissenter's lost part when enough of it is needed by
  // the other views; a phantom shell beside a body projects onto that body
  // in the others (explained), so it goes.
  std::sort(found.begin(), found.end(), [](const Candidate& a, const Candidate& b) { return a.voxel < b.voxel; });
  auto find = [&](int64_t v) -> int64_t {
    auto it = std::lower_bound(found.begin(), found.end(), v,
                               [](const Candidate& c, int64_t x) { return c.voxel < x; });
    return it != found.end() && it->voxel == v ? it - found.begin() : -1;
  };
  std::vector<char> visited(found.size(), 0);
  std::vector<size_t> region, stack;
  int64_t kept = 0;
  for (size_t s = 0; s < found.size(); ++s) {
    if (visited[s]) continue;
    region.clear();
    stack.assign(1, s);
    visited[s] = 1;
    int needed = 0;
    while (!stack.empty()) {
      const size_t k = stack.back();
      stack.pop_back();
      region.push_back(k);
      needed += found[k].needed;
      neighbours(vol.Coord(found[k].voxel), [&](const Eigen::Vector3i& q) {
        const int64_t j = find(vol.Index(q));
        if (j >= 0 && !visited[j] && found[j].against == found[s].against) {
          visited[j] = 1;
          stack.push_back(static_cast<size_t>(j));
        }
      });
    }
    if (static_cast<int>(region.size()) < ab.min_region_voxels ||
        needed < ab.min_needed_share * static_cast<double>(region.size())) {
      continue;
    }
    for (size_t k : region) {
      const uint32_t v = found[k].voxel;
      hull->occupancy[v >> 6] |= uint64_t{1} << (v & 63);
    }
    kept += static_cast<int64_t>(region.size());
  }
  if (kept > 0) FinishHull(vol, hull);
  return kept;
}

}  // namespace

Status Carver::Carve(const std::vector<BitMask>& input_masks, Hull* hull, int64_t* abstained) const {
  if (abstained) *abstained = 0;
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
  const int64_t n_hull = static_cast<int64_t>(hull->voxels.size());
  if (options_.abstain.enabled && n_hull > 0 && n_hull <= options_.abstain.max_hull_voxels && nc >= 2) {
    // The voxels one camera alone carved: a second pass with k-of-n (m = 1),
    // so the region growing tests a bit, not every camera's table, for each
    // voxel around the hull.
    CarveOptions one = options_;
    one.max_background_votes = 1;
    std::vector<uint64_t> one_off(hull->occupancy.size(), 0);
    CarveBlocks(t, one, options_.coarse_to_fine ? &tiles : nullptr, words, one_off.data());
    const int64_t n = Abstain(t, options_, masks, one_off, hull);
    if (abstained) *abstained = n;
  }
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
