#include "pipeline/label/labeler.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <set>

#include <Eigen/Dense>

#include "pipeline/label/components.h"
#include "core/bytes.h"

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

// Constant-velocity Kalman filter on the floor position (Gammeter et al.).
struct KalmanCv {
  Eigen::Vector4d s = Eigen::Vector4d::Zero();  // x, y, vx, vy
  Eigen::Matrix4d p = Eigen::Matrix4d::Identity();

  void Init(const Eigen::Vector2d& z, double pos_sigma) {
    s << z.x(), z.y(), 0, 0;
    p = Eigen::Matrix4d::Zero();
    p(0, 0) = p(1, 1) = pos_sigma * pos_sigma;
    p(2, 2) = p(3, 3) = 1.0;  // (1 m/s)^2: a person's speed is not known at first
  }
  void Predict(double dt, double accel_sigma) {
    Eigen::Matrix4d f = Eigen::Matrix4d::Identity();
    f(0, 2) = f(1, 3) = dt;
    const double q = accel_sigma * accel_sigma;
    Eigen::Matrix4d qm = Eigen::Matrix4d::Zero();
    qm(0, 0) = qm(1, 1) = q * dt * dt * dt * dt / 4;
    qm(0, 2) = qm(2, 0) = qm(1, 3) = qm(3, 1) = q * dt * dt * dt / 2;
    qm(2, 2) = qm(3, 3) = q * dt * dt;
    s = f * s;
    p = f * p * f.transpose() + qm;
  }
  // Squared Mahalanobis distance of a measurement from the prediction.
  double Distance2(const Eigen::Vector2d& z, double pos_sigma) const {
    const Eigen::Vector2d y = z - s.head<2>();
    const Eigen::Matrix2d sm = p.topLeftCorner<2, 2>() + pos_sigma * pos_sigma * Eigen::Matrix2d::Identity();
    return y.dot(sm.ldlt().solve(y));
  }
  void Update(const Eigen::Vector2d& z, double pos_sigma) {
    const Eigen::Vector2d y = z - s.head<2>();
    const Eigen::Matrix2d sm = p.topLeftCorner<2, 2>() + pos_sigma * pos_sigma * Eigen::Matrix2d::Identity();
    const Eigen::Matrix<double, 4, 2> k = p.leftCols<2>() * sm.inverse();
    s += k * y;
    p = (Eigen::Matrix4d::Identity() - k * (Eigen::Matrix<double, 2, 4>() << 1, 0, 0, 0, 0, 1, 0, 0).finished()) * p;
  }
};

struct VolumeLabeler::Track {
  int label = 0;        // internal label (voxel grid value)
  int id = 0;           // public id once confirmed
  int consecutive = 0;  // frames in a row at or above the minimum volume
  int missing = 0;      // frames in a row below it
  int64_t first_seen = 0, last_seen = 0;
  KalmanCv kf;
  // This frame's statistics.
  int voxels = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Vector3i lo, hi;
};

namespace {

struct Node {  // a breadth-first frontier entry: voxel index and its coordinates
  uint32_t v;
  uint16_t x, y, z;
};

constexpr int32_t kUnlabeledClass = 0x7fffffff;

}  // namespace

struct VolumeLabeler::Workspace {
  // Dense label of a voxel (0 = none), 16 bits (labels are recycled): half
  // the memory of 32 per session (2.5 MB at 30 mm); no speed change measured.
  std::vector<uint16_t> grid;
  std::vector<uint64_t> domain;         // occupied at t - 1 or t
  std::vector<uint64_t> prev_occupancy;
  std::vector<uint32_t> prev_voxels;
  std::vector<int32_t> prev_labels;
  std::vector<Eigen::Matrix<uint16_t, 3, 1>> coord, prev_coord;  // voxel coordinates
  std::vector<int32_t> lab, cls;
  std::vector<Track*> by_label;
  Components parts;
  std::vector<Node> frontier, next;
  std::vector<uint32_t> touched;
  std::vector<int32_t> scratch;
  std::set<std::pair<int, int>> contacts;  // public ids, first < second
};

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
  std::vector<Node>& frontier = w.frontier;
  std::vector<Node>& next = w.next;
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
    for (const Node& nd : frontier) {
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

// ---------------------------------------------------------------- checkpoints

namespace {

constexpr uint32_t kLabelStateMagic = 0x31424c56;  // "VLB1": bump when the layout changes
constexpr int kMaxTracks = 0xffff;

}  // namespace

void VolumeLabeler::ReserveIds(int next) { next_id_ = std::max(next_id_, next); }

std::string VolumeLabeler::SaveState() const {
  const Workspace& w = *ws_;
  ByteWriter b;
  b.U32(kLabelStateMagic);
  for (int k = 0; k < 3; ++k) b.U32(static_cast<uint32_t>(volume_.dims[k]));
  b.F64(volume_.voxel_size);
  b.Varint(static_cast<uint64_t>(next_id_));
  b.Varint(static_cast<uint64_t>(next_label_));
  b.Varints(free_labels_);
  b.U8(have_prev_);
  b.I64(prev_time_us_);
  b.Varint(tracks_.size());
  for (const auto& t : tracks_) {
    b.Varint(static_cast<uint64_t>(t->label));
    b.Varint(static_cast<uint64_t>(t->id));
    b.Varint(static_cast<uint64_t>(t->consecutive));
    b.Varint(static_cast<uint64_t>(t->missing));
    b.I64(t->first_seen);
    b.I64(t->last_seen);
    for (int k = 0; k < 4; ++k) b.F64(t->kf.s[k]);
    for (int k = 0; k < 16; ++k) b.F64(t->kf.p.data()[k]);
  }
  // The previous frame: ascending voxel indices as deltas, labels as runs
  // (a person's voxels are mostly consecutive in the list), so a frame of
  // tens of thousands of voxels takes a few tens of kB.
  b.Varint(w.prev_voxels.size());
  uint32_t last = 0;
  for (uint32_t v : w.prev_voxels) {
    b.Varint(v - last);
    last = v;
  }
  for (size_t i = 0; i < w.prev_labels.size();) {
    size_t j = i;
    while (j < w.prev_labels.size() && w.prev_labels[j] == w.prev_labels[i]) ++j;
    b.Varint(static_cast<uint64_t>(w.prev_labels[i]));
    b.Varint(j - i);
    i = j;
  }
  b.Varint(w.contacts.size());
  for (const auto& [a, c] : w.contacts) {
    b.Varint(static_cast<uint64_t>(a));
    b.Varint(static_cast<uint64_t>(c));
  }
  return b.Take();
}

Status VolumeLabeler::RestoreState(std::string_view state) {
  auto bad = [](const std::string& what) {
    return DataLossError("label state: " + what + " (not a checkpoint of this volume written by this build)");
  };
  ByteReader r(state);
  uint32_t magic = 0, dims[3];
  double voxel_size = 0;
  if (!r.U32(&magic) || magic != kLabelStateMagic) return bad("unknown format");
  for (uint32_t& d : dims) {
    if (!r.U32(&d)) return bad("truncated");
  }
  if (!r.F64(&voxel_size)) return bad("truncated");
  if (static_cast<int>(dims[0]) != volume_.dims.x() || static_cast<int>(dims[1]) != volume_.dims.y() ||
      static_cast<int>(dims[2]) != volume_.dims.z() || voxel_size != volume_.voxel_size) {
    return bad("another volume");
  }
  uint64_t next_id, next_label, have_prev_u = 0, count;
  std::vector<int> free_labels;
  uint8_t have_prev = 0;
  int64_t prev_time = 0;
  if (!r.Varint(&next_id) || next_id < 1 || next_id > INT32_MAX) return bad("next id");
  if (!r.Varint(&next_label) || next_label < 1 || next_label > 0x10000) return bad("next label");
  if (!r.Varints(&free_labels, kMaxTracks, next_label - 1)) return bad("free labels");
  if (!r.U8(&have_prev) || have_prev > 1 || !r.I64(&prev_time)) return bad("truncated");
  have_prev_u = have_prev;
  if (!r.Varint(&count) || count > kMaxTracks) return bad("track count");
  std::vector<std::unique_ptr<Track>> tracks;
  std::vector<bool> used(next_label, false);
  for (uint64_t i = 0; i < count; ++i) {
    auto t = std::make_unique<Track>();
    uint64_t label, id, consecutive, missing;
    if (!r.Varint(&label) || label < 1 || label >= next_label || used[label]) return bad("track label");
    used[label] = true;
    if (!r.Varint(&id) || id >= next_id) return bad("track id");
    if (!r.Varint(&consecutive) || consecutive > INT32_MAX || !r.Varint(&missing) || missing > INT32_MAX) {
      return bad("track counters");
    }
    t->label = static_cast<int>(label);
    t->id = static_cast<int>(id);
    t->consecutive = static_cast<int>(consecutive);
    t->missing = static_cast<int>(missing);
    if (!r.I64(&t->first_seen) || !r.I64(&t->last_seen)) return bad("truncated");
    for (int k = 0; k < 4; ++k) {
      if (!r.F64(&t->kf.s[k]) || !std::isfinite(t->kf.s[k])) return bad("track filter");
    }
    for (int k = 0; k < 16; ++k) {
      if (!r.F64(&t->kf.p.data()[k]) || !std::isfinite(t->kf.p.data()[k])) return bad("track filter");
    }
    t->lo = volume_.dims;
    t->hi = Eigen::Vector3i(-1, -1, -1);
    tracks.push_back(std::move(t));
  }
  for (int l : free_labels) {
    if (l < 1 || used[l]) return bad("free labels");
    used[l] = true;  // each free once
  }
  for (int l : free_labels) used[l] = false;
  const uint64_t nv = static_cast<uint64_t>(volume_.NumVoxels());
  uint64_t n;
  // Each voxel's delta takes at least a byte.
  if (!r.Varint(&n) || n > nv || n > r.left()) return bad("voxel count");
  std::vector<uint32_t> voxels(n);
  uint64_t v = 0;
  for (uint64_t i = 0; i < n; ++i) {
    uint64_t d;
    if (!r.Varint(&d) || (i > 0 && d == 0) || d >= nv || v + d >= nv) return bad("voxels");
    v += d;
    voxels[i] = static_cast<uint32_t>(v);
  }
  std::vector<int32_t> labels;
  labels.reserve(n);
  while (labels.size() < n) {
    uint64_t l, run;
    if (!r.Varint(&l) || (l != 0 && (l >= next_label || !used[l]))) return bad("voxel labels");
    if (!r.Varint(&run) || run == 0 || run > n - labels.size()) return bad("voxel labels");
    labels.insert(labels.end(), run, static_cast<int32_t>(l));
  }
  uint64_t ncontacts;
  std::set<std::pair<int, int>> contacts;
  if (!r.Varint(&ncontacts) || ncontacts > r.left()) return bad("contacts");
  for (uint64_t i = 0; i < ncontacts; ++i) {
    uint64_t a, c;
    if (!r.Varint(&a) || !r.Varint(&c) || a == 0 || a >= c || c >= next_id) return bad("contacts");
    contacts.insert({static_cast<int>(a), static_cast<int>(c)});
  }
  if (!r.done()) return bad("trailing bytes");

  // Checked: now it replaces the state.
  Workspace& w = *ws_;
  next_id_ = static_cast<int>(next_id);
  next_label_ = static_cast<int>(next_label);
  free_labels_ = std::move(free_labels);
  have_prev_ = have_prev_u != 0;
  prev_time_us_ = prev_time;
  tracks_ = std::move(tracks);
  w.prev_voxels = std::move(voxels);
  w.prev_labels = std::move(labels);
  w.prev_coord.resize(n);
  std::fill(w.prev_occupancy.begin(), w.prev_occupancy.end(), 0);
  for (size_t i = 0; i < n; ++i) {
    const int64_t u = w.prev_voxels[i];
    const int64_t x = u % volume_.dims.x(), row = u / volume_.dims.x();
    w.prev_coord[i] = {static_cast<uint16_t>(x), static_cast<uint16_t>(row % volume_.dims.y()),
                       static_cast<uint16_t>(row / volume_.dims.y())};
    w.prev_occupancy[u >> 6] |= uint64_t{1} << (u & 63);
  }
  w.contacts = std::move(contacts);
  return OkStatus();
}

}  // namespace voxcap
