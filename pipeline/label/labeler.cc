#include "pipeline/label/labeler.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <set>

#include <Eigen/Dense>

#include "pipeline/label/components.h"
#include "core/bytes.h"
#include "pipeline/label/labeler_internal.h"

namespace voxcap {

Status LabelOptions::Check() const {
  if (!(min_person_volume_m3 > 0)) return InvalidArgumentError("min_person_volume_m3 must be > 0");
  if (birth_frames < 1) return InvalidArgumentError("birth_frames must be >= 1");
  if (!(search_distance_m >= 0)) return InvalidArgumentError("search_distance_m must be >= 0");
  if (!(fragment_fraction >= 0 && fragment_fraction <= 1)) {
    return InvalidArgumentError("fragment_fraction must be in [0, 1]");
  }
  if (max_missing_frames < 0) return InvalidArgumentError("max_missing_frames must be >= 0");
  if (!(gate_chi2 > 0) || !(accel_sigma > 0) || !(position_sigma_m > 0)) {
    return InvalidArgumentError("gate_chi2, accel_sigma and position_sigma_m must be > 0");
  }
  return OkStatus();
}

VolumeLabeler::VolumeLabeler(const Volume& volume, const LabelOptions& options)
    : volume_(volume), options_(options), ws_(std::make_unique<Workspace>()) {
  const double vs = volume.voxel_size;
  tv_ = std::max(0, static_cast<int>(std::lround(options.search_distance_m / vs)));
  min_voxels_ = std::max(1, static_cast<int>(std::lround(options.min_person_volume_m3 / (vs * vs * vs))));
  ws_->grid.assign(static_cast<size_t>(volume.NumVoxels()), 0);
  ws_->prev_occupancy.assign(static_cast<size_t>((volume.NumVoxels() + 63) / 64), 0);
}

VolumeLabeler::~VolumeLabeler() = default;

int VolumeLabeler::NewLabel() {
  if (!free_labels_.empty()) {
    const int l = free_labels_.back();
    free_labels_.pop_back();
    return l;
  }
  if (next_label_ > 0xffff) return 0;  // 65535 live tracks and candidates: no more
  return next_label_++;
}

Status VolumeLabeler::Label(const Hull& hull, int64_t frame, int64_t timestamp_us,
                            LabeledFrame* out) {
  VOXCAP_RETURN_IF_ERROR(options_.Check());
  Workspace& w = *ws_;
  const int64_t nv = volume_.NumVoxels();
  if (hull.occupancy.size() != w.prev_occupancy.size()) {
    return InvalidArgumentError("label: hull has " + std::to_string(hull.occupancy.size() * 64) +
                                " voxel bits, the volume " + std::to_string(nv));
  }
  if (have_prev_ && timestamp_us < prev_time_us_) {
    return InvalidArgumentError("label: timestamps go backwards (" + std::to_string(timestamp_us) +
                                " after " + std::to_string(prev_time_us_) + ")");
  }
  const double dt = have_prev_ ? std::max(1e-3, (timestamp_us - prev_time_us_) * 1e-6) : 1.0 / 30;
  const int nx = volume_.dims.x(), ny = volume_.dims.y(), nz = volume_.dims.z();
  const int64_t sy = nx, sz = int64_t{nx} * ny;
  const std::vector<uint32_t>& vox = hull.voxels;
  const size_t n = vox.size();

  // Coordinates of this frame's voxels, one division per row (the list ascends).
  std::vector<Eigen::Matrix<uint16_t, 3, 1>>& coord = w.coord;
  coord.resize(n);
  {
    int64_t row_start = -1;
    uint16_t y = 0, z = 0;
    for (size_t i = 0; i < n; ++i) {
      const int64_t v = vox[i];
      if (row_start < 0 || v >= row_start + nx) {
        const int64_t row = v / nx;
        row_start = row * nx;
        y = static_cast<uint16_t>(row % ny);
        z = static_cast<uint16_t>(row / ny);
      }
      coord[i] = {static_cast<uint16_t>(v - row_start), y, z};
    }
  }
  // Labels -> tracks (labels are small integers handed out in order).
  std::vector<Track*>& by_label = w.by_label;
  by_label.assign(static_cast<size_t>(next_label_), nullptr);
  for (auto& t : tracks_) by_label[t->label] = t.get();

  // Predictions for this frame (every live track, seen or not). With motion
  // compensation the previous frame's voxels of a track seen last frame are
  // moved by its predicted floor motion (whole voxels) before the search, so
  // two people passing each other are compared where they are now.
  std::vector<Eigen::Vector2i> shift(static_cast<size_t>(next_label_), Eigen::Vector2i::Zero());
  for (auto& t : tracks_) {
    if (t->id == 0) continue;
    t->kf.Predict(dt, options_.accel_sigma);
    if (options_.motion_compensation && t->missing == 0) {
      const Eigen::Vector2d d = t->kf.s.tail<2>() * dt / volume_.voxel_size;
      shift[t->label] = Eigen::Vector2i(static_cast<int>(std::lround(d.x())),
                                        static_cast<int>(std::lround(d.y())));
    }
  }

  // 1. Search type volume labeling: breadth-first from every labeled voxel of
  // t - 1 through voxels occupied at t - 1 or t, at most tv_ steps.
  w.domain.resize(hull.occupancy.size());
  for (size_t k = 0; k < hull.occupancy.size(); ++k) {
    w.domain[k] = hull.occupancy[k] | w.prev_occupancy[k];
  }
  std::vector<LabelerNode>& frontier = w.frontier;
  std::vector<LabelerNode>& next = w.next;
  frontier.clear();
  w.touched.clear();
  for (size_t i = 0; i < w.prev_voxels.size(); ++i) {
    const int32_t l = w.prev_labels[i];
    if (l == 0 || !by_label[l]) continue;
    Eigen::Matrix<uint16_t, 3, 1> c = w.prev_coord[i];
    const Eigen::Vector2i d = shift[l];
    int64_t v = w.prev_voxels[i];
    if (d != Eigen::Vector2i::Zero()) {
      const int x = c.x() + d.x(), y = c.y() + d.y();
      if (x < 0 || y < 0 || x >= nx || y >= ny) continue;
      c.x() = static_cast<uint16_t>(x);
      c.y() = static_cast<uint16_t>(y);
      v = volume_.Index(x, y, c.z());
      w.domain[v >> 6] |= uint64_t{1} << (v & 63);
    }
    if (w.grid[v] != 0) continue;
    w.grid[v] = static_cast<uint16_t>(l);
    w.touched.push_back(static_cast<uint32_t>(v));
  }
  const uint64_t* domain = w.domain.data();
  uint16_t* grid = w.grid.data();
  auto visit = [&](int64_t u, int x, int y, int z, int32_t l) {
    if (grid[u] != 0 || !((domain[u >> 6] >> (u & 63)) & 1)) return;
    grid[u] = static_cast<uint16_t>(l);
    next.push_back({static_cast<uint32_t>(u), static_cast<uint16_t>(x), static_cast<uint16_t>(y),
                    static_cast<uint16_t>(z)});
    w.touched.push_back(static_cast<uint32_t>(u));
  };
  // The search proper starts one step out: voxels of the domain that are not
  // seeds but touch one take its label (distance 1). Seeds deep inside a body
  // are never expanded; most voxels of a frame are seeds, so this visits the
  // new voxels and their faces only (the plain multi-source search gives the
  // same distances; ties between two labels may break the other way).
  // The labels are written only after the scan, so a voxel's first-step label
  // comes from seeds alone and does not depend on the scan order.
  auto first_step = [&](int64_t v, int x, int y, int z) {
    if (grid[v] != 0) return;
    int32_t l = 0;
    if (x > 0 && grid[v - 1] > 0) l = grid[v - 1];
    else if (x + 1 < nx && grid[v + 1] > 0) l = grid[v + 1];
    else if (y > 0 && grid[v - sy] > 0) l = grid[v - sy];
    else if (y + 1 < ny && grid[v + sy] > 0) l = grid[v + sy];
    else if (z > 0 && grid[v - sz] > 0) l = grid[v - sz];
    else if (z + 1 < nz && grid[v + sz] > 0) l = grid[v + sz];
    if (l == 0) return;
    frontier.push_back({static_cast<uint32_t>(v), static_cast<uint16_t>(x), static_cast<uint16_t>(y),
                        static_cast<uint16_t>(z)});
    w.scratch.push_back(l);
  };
  if (tv_ > 0) {
    for (size_t i = 0; i < n; ++i) first_step(vox[i], coord[i].x(), coord[i].y(), coord[i].z());
    for (size_t i = 0; i < w.prev_voxels.size(); ++i) {
      const int64_t v = w.prev_voxels[i];
      if (hull.Get(v)) continue;  // occupied now too: already scanned above
      const Eigen::Matrix<uint16_t, 3, 1>& c = w.prev_coord[i];
      first_step(v, c.x(), c.y(), c.z());
    }
  }
  for (size_t k = 0; k < frontier.size(); ++k) {
    grid[frontier[k].v] = static_cast<uint16_t>(w.scratch[k]);
    w.touched.push_back(frontier[k].v);
  }
  w.scratch.clear();
  for (int depth = 1; depth < tv_ && !frontier.empty(); ++depth) {
    next.clear();
    for (const LabelerNode& nd : frontier) {
      const int64_t v = nd.v;
      const int x = nd.x, y = nd.y, z = nd.z;
      const int32_t l = grid[v];
      if (x > 0) visit(v - 1, x - 1, y, z, l);
      if (x + 1 < nx) visit(v + 1, x + 1, y, z, l);
      if (y > 0) visit(v - sy, x, y - 1, z, l);
      if (y + 1 < ny) visit(v + sy, x, y + 1, z, l);
      if (z > 0) visit(v - sz, x, y, z - 1, l);
      if (z + 1 < nz) visit(v + sz, x, y, z + 1, l);
    }
    frontier.swap(next);
  }
  std::vector<int32_t>& lab = w.lab;
  lab.resize(n);
  for (size_t i = 0; i < n; ++i) lab[i] = grid[vox[i]];
  for (uint32_t v : w.touched) grid[v] = 0;

  // 2. One component pass over this frame: the parts of every label (for
  // outlier elimination) and the components of unlabeled voxels (detection).
  // The dense grid holds this frame's labels while neighbours are looked up.
  for (size_t i = 0; i < n; ++i) grid[vox[i]] = static_cast<uint16_t>(lab[i]);
  std::vector<int32_t>& cls = w.cls;
  cls.resize(n);
  for (size_t i = 0; i < n; ++i) cls[i] = lab[i] ? lab[i] : kUnlabeledClass;
  Components& parts = w.parts;
  ConnectedComponents6(volume_, vox, cls.data(), &parts);
  {
    std::vector<int> main_part(static_cast<size_t>(next_label_), 0);  // label -> largest part
    std::vector<int32_t> part_label(parts.count + 1, 0);
    for (size_t i = 0; i < n; ++i) {
      if (lab[i] == 0) continue;
      const int c = parts.label[i];
      part_label[c] = lab[i];
      int& m = main_part[lab[i]];
      if (m == 0 || parts.size[c] > parts.size[m]) m = c;
    }
    // Bounding boxes of the parts, to tell a limb the carving cut off (near its
    // body: kept) from a stray piece far from it (dropped).
    std::vector<Eigen::Matrix<uint16_t, 3, 1>> lo(parts.count + 1), hi(parts.count + 1);
    for (int c = 1; c <= parts.count; ++c) {
      lo[c].setConstant(0xffff);
      hi[c].setZero();
    }
    for (size_t i = 0; i < n; ++i) {
      const int c = parts.label[i];
      lo[c] = lo[c].cwiseMin(coord[i]);
      hi[c] = hi[c].cwiseMax(coord[i]);
    }
    std::vector<uint8_t> fragment(parts.count + 1, 0);
    bool any = false;
    for (int c = 1; c <= parts.count; ++c) {
      const int l = part_label[c];
      if (l == 0 || main_part[l] == c) continue;
      const double limit =
          std::min<double>(min_voxels_, options_.fragment_fraction * parts.size[main_part[l]]);
      if (parts.size[c] < limit) fragment[c] = 1, any = true;
    }
    if (any) {
      std::vector<std::vector<uint32_t>> members(parts.count + 1);
      for (size_t i = 0; i < n; ++i) {
        if (fragment[parts.label[i]]) members[parts.label[i]].push_back(static_cast<uint32_t>(i));
      }
      for (int c = 1; c <= parts.count; ++c) {
        if (members[c].empty()) continue;
        const int own = part_label[c];
        std::vector<std::pair<int, int>> touching;  // label, faces
        for (uint32_t i : members[c]) {
          const int64_t v = vox[i];
          const int x = coord[i].x(), y = coord[i].y(), z = coord[i].z();
          const int64_t nb[6] = {x > 0 ? v - 1 : -1,  x + 1 < nx ? v + 1 : -1,
                                 y > 0 ? v - sy : -1, y + 1 < ny ? v + sy : -1,
                                 z > 0 ? v - sz : -1, z + 1 < nz ? v + sz : -1};
          for (int64_t u : nb) {
            if (u < 0 || grid[u] == 0 || grid[u] == own) continue;
            auto it = std::find_if(touching.begin(), touching.end(),
                                   [&](const auto& p) { return p.first == grid[u]; });
            if (it == touching.end()) {
              touching.push_back({grid[u], 1});
            } else {
              ++it->second;
            }
          }
        }
        int best = 0, best_count = 0;
        for (const auto& [l, count] : touching) {
          if (count > best_count || (count == best_count && l < best)) best = l, best_count = count;
        }
        if (best == 0) {
          // Touching nobody: within T_v of its main body's box it is a limb the
          // carving cut off (kept), farther away an outlier.
          const int m = main_part[own];
          const bool near = ((lo[c].cast<int>().array() - tv_) <= hi[m].cast<int>().array()).all() &&
                            ((hi[c].cast<int>().array() + tv_) >= lo[m].cast<int>().array()).all();
          if (near) continue;
        }
        for (uint32_t i : members[c]) {
          lab[i] = best;
          grid[vox[i]] = static_cast<uint16_t>(best);
        }
      }
    }
  }

  // 3. Detection: unlabeled components. A big one inside the gate of a track
  // that lost its voxels takes that track back; otherwise it is a candidate.
  {
    std::vector<Eigen::Vector2d> centre(parts.count + 1, Eigen::Vector2d::Zero());
    bool any = false;
    for (int c = 1; c <= parts.count; ++c) any |= parts.size[c] >= min_voxels_;
    std::vector<int> assign(parts.count + 1, 0);
    if (any) {
      for (size_t i = 0; i < n; ++i) {
        if (cls[i] != kUnlabeledClass || lab[i] != 0) continue;
        centre[parts.label[i]] += Eigen::Vector2d(coord[i].x() + 0.5, coord[i].y() + 0.5);
      }
      std::vector<int> taken;
      for (int c = 1; c <= parts.count; ++c) {
        if (parts.size[c] < min_voxels_ || centre[c] == Eigen::Vector2d::Zero()) continue;
        const Eigen::Vector2d floor =
            volume_.min_corner.head<2>() + volume_.voxel_size * centre[c] / parts.size[c];
        Track* best = nullptr;
        double best_d2 = options_.gate_chi2;
        for (auto& t : tracks_) {
          if (t->id == 0 || t->missing == 0 ||
              std::find(taken.begin(), taken.end(), t->label) != taken.end()) {
            continue;
          }
          const double d2 = t->kf.Distance2(floor, options_.position_sigma_m);
          if (d2 <= best_d2) best = t.get(), best_d2 = d2;
        }
        if (best) {
          taken.push_back(best->label);
          assign[c] = best->label;
        } else if (const int l = NewLabel(); l != 0) {
          auto t = std::make_unique<Track>();
          t->label = l;
          t->first_seen = frame;
          assign[c] = l;
          if (static_cast<size_t>(l) >= by_label.size()) by_label.resize(l + 1, nullptr);
          by_label[l] = t.get();
          tracks_.push_back(std::move(t));
        }
      }
      for (size_t i = 0; i < n; ++i) {
        if (lab[i] == 0 && cls[i] == kUnlabeledClass && assign[parts.label[i]]) {
          lab[i] = assign[parts.label[i]];
        }
      }
    }
  }

  // 4. Statistics and track life.
  for (auto& t : tracks_) {
    t->voxels = 0;
    t->sum.setZero();
    t->lo = volume_.dims;
    t->hi = Eigen::Vector3i(-1, -1, -1);
  }
  for (size_t i = 0; i < n; ++i) {
    if (lab[i] == 0) continue;
    Track* t = by_label[lab[i]];
    const Eigen::Vector3i c = coord[i].cast<int>();
    ++t->voxels;
    t->sum += c.cast<double>();
    t->lo = t->lo.cwiseMin(c);
    t->hi = t->hi.cwiseMax(c);
  }
  for (auto& t : tracks_) {
    // Voxel-index sums to world centres.
    if (t->voxels) {
      t->sum = t->voxels * volume_.min_corner +
               volume_.voxel_size * (t->sum.array() + 0.5 * t->voxels).matrix();
    }
  }
  out->frame = frame;
  out->events.clear();
  out->tracks.clear();
  std::vector<int> ended;  // labels
  for (auto& t : tracks_) {
    const bool big = t->voxels >= min_voxels_;
    const Eigen::Vector2d floor = t->voxels ? Eigen::Vector2d(t->sum.head<2>() / t->voxels)
                                            : Eigen::Vector2d::Zero();
    if (big) {
      t->missing = 0;
      ++t->consecutive;
      t->last_seen = frame;
      if (t->id != 0) {
        t->kf.Update(floor, options_.position_sigma_m);
      } else if (t->consecutive >= options_.birth_frames) {
        t->id = next_id_++;
        t->kf.Init(floor, options_.position_sigma_m);
        out->events.push_back({LabelEvent::kEnter, frame, t->id, 0});
      }
    } else {
      t->consecutive = 0;
      ++t->missing;
      if (t->id == 0 || t->missing > options_.max_missing_frames) ended.push_back(t->label);
    }
  }
  for (int l : ended) {
    Track* t = by_label[l];
    if (t->id != 0) out->events.push_back({LabelEvent::kLeave, t->last_seen, t->id, 0});
    by_label[l] = nullptr;
  }
  if (!ended.empty()) {
    for (size_t i = 0; i < n; ++i) {
      if (lab[i] && !by_label[lab[i]]) lab[i] = 0;
    }
    std::erase_if(tracks_, [&](const std::unique_ptr<Track>& t) { return by_label[t->label] == nullptr; });
    free_labels_.insert(free_labels_.end(), ended.begin(), ended.end());
  }

  // 5. Output, contact events, and the state the next frame starts from.
  for (uint32_t v : vox) grid[v] = 0;
  out->voxel_track.assign(n, 0);
  out->candidates = 0;
  for (auto& t : tracks_) out->candidates += t->id == 0;
  for (size_t i = 0; i < n; ++i) {
    if (lab[i] == 0) continue;
    const int id = by_label[lab[i]]->id;
    out->voxel_track[i] = id;
    if (id != 0) grid[vox[i]] = static_cast<uint16_t>(lab[i]);  // people only
  }
  std::vector<std::pair<int, int>> contacts;  // internal labels first, ids below
  for (size_t i = 0; i < n; ++i) {
    const int a = grid[vox[i]];
    if (a == 0) continue;
    const int64_t v = vox[i];
    const int x = coord[i].x(), y = coord[i].y(), z = coord[i].z();
    const int b[3] = {x + 1 < nx ? grid[v + 1] : 0, y + 1 < ny ? grid[v + sy] : 0,
                      z + 1 < nz ? grid[v + sz] : 0};
    for (int k = 0; k < 3; ++k) {
      if (b[k] == 0 || b[k] == a) continue;
      const std::pair<int, int> c{std::min(a, b[k]), std::max(a, b[k])};
      if (std::find(contacts.begin(), contacts.end(), c) == contacts.end()) contacts.push_back(c);
    }
  }
  for (auto& c : contacts) {
    const int ia = by_label[c.first]->id, ib = by_label[c.second]->id;
    c = {std::min(ia, ib), std::max(ia, ib)};
  }
  for (uint32_t v : vox) grid[v] = 0;
  std::sort(contacts.begin(), contacts.end());
  for (const auto& c : contacts) {
    if (!w.contacts.count(c)) out->events.push_back({LabelEvent::kContactStart, frame, c.first, c.second});
  }
  for (const auto& c : w.contacts) {
    if (!std::binary_search(contacts.begin(), contacts.end(), c)) {
      out->events.push_back({LabelEvent::kContactEnd, frame, c.first, c.second});
    }
  }
  w.contacts = std::set<std::pair<int, int>>(contacts.begin(), contacts.end());
  for (auto& t : tracks_) {
    if (t->id == 0 || t->voxels == 0) continue;
    TrackState s;
    s.id = t->id;
    s.voxels = t->voxels;
    s.centroid = t->sum / t->voxels;
    s.floor = t->kf.s.head<2>();
    s.velocity = t->kf.s.tail<2>();
    s.box_min = volume_.min_corner + volume_.voxel_size * t->lo.cast<double>();
    s.box_max = volume_.min_corner + volume_.voxel_size * (t->hi.cast<double>().array() + 1).matrix();
    s.height_m = s.box_max.z();
    s.first_frame = t->first_seen;
    out->tracks.push_back(s);
  }
  std::sort(out->tracks.begin(), out->tracks.end(),
            [](const TrackState& a, const TrackState& b) { return a.id < b.id; });
  w.prev_voxels = vox;
  w.prev_coord.swap(w.coord);
  w.prev_labels.swap(lab);
  w.prev_occupancy = hull.occupancy;
  have_prev_ = true;
  prev_time_us_ = timestamp_us;
  return OkStatus();
}

}  // namespace voxcap
