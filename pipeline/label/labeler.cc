#include "pipeline/label/labeler.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <unordered_map>

#include <Eigen/Dense>

#include "pipeline/label/components.h"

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

// Constant-velocity Kalman filter on the floor position (papers/002).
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

struct VolumeLabeler::Workspace {
  std::vector<int32_t> grid;            // dense: label of a voxel, 0 = none
  std::vector<uint64_t> domain;         // occupied at t - 1 or t
  std::vector<uint64_t> prev_occupancy;
  std::vector<uint32_t> prev_voxels;
  std::vector<int32_t> prev_labels;
  std::vector<uint32_t> frontier, next, touched;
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

  // 1. Search type volume labeling: breadth-first from every labeled voxel of
  // t - 1 through voxels occupied at t - 1 or t, at most tv_ steps.
  w.domain.resize(hull.occupancy.size());
  for (size_t k = 0; k < hull.occupancy.size(); ++k) {
    w.domain[k] = hull.occupancy[k] | w.prev_occupancy[k];
  }
  auto in_domain = [&](int64_t v) { return (w.domain[v >> 6] >> (v & 63)) & 1; };
  // Predictions for this frame (every live track, seen or not). With motion
  // compensation the previous frame's voxels of a track seen last frame are
  // moved by its predicted floor motion (whole voxels) before the search, so
  // two people passing each other are compared where they are now.
  std::unordered_map<int, Eigen::Vector2i> shift;
  for (auto& t : tracks_) {
    if (t->id == 0) continue;
    t->kf.Predict(dt, options_.accel_sigma);
    if (options_.motion_compensation && t->missing == 0) {
      const Eigen::Vector2d d = t->kf.s.tail<2>() * dt / volume_.voxel_size;
      shift[t->label] = Eigen::Vector2i(static_cast<int>(std::lround(d.x())),
                                        static_cast<int>(std::lround(d.y())));
    }
  }
  w.frontier.clear();
  w.touched.clear();
  for (size_t i = 0; i < w.prev_voxels.size(); ++i) {
    const int32_t l = w.prev_labels[i];
    if (l == 0) continue;
    int64_t v = w.prev_voxels[i];
    if (auto it = shift.find(l); it != shift.end() && it->second != Eigen::Vector2i::Zero()) {
      const int x = static_cast<int>(v % nx) + it->second.x();
      const int y = static_cast<int>((v / nx) % ny) + it->second.y();
      if (x < 0 || y < 0 || x >= nx || y >= ny) continue;
      v = volume_.Index(x, y, static_cast<int>(v / sz));
      w.domain[v >> 6] |= uint64_t{1} << (v & 63);
    }
    if (w.grid[v] != 0) continue;
    w.grid[v] = l;
    w.frontier.push_back(static_cast<uint32_t>(v));
    w.touched.push_back(static_cast<uint32_t>(v));
  }
  for (int depth = 0; depth < tv_ && !w.frontier.empty(); ++depth) {
    w.next.clear();
    for (const uint32_t v32 : w.frontier) {
      const int64_t v = v32;  // signed: the "no neighbour" marker below is -1
      const int32_t l = w.grid[v];
      const int x = static_cast<int>(v % nx), y = static_cast<int>((v / nx) % ny);
      const int z = static_cast<int>(v / sz);
      const int64_t nb[6] = {x > 0 ? v - 1 : -1,      x + 1 < nx ? v + 1 : -1,
                             y > 0 ? v - sy : -1,     y + 1 < ny ? v + sy : -1,
                             z > 0 ? v - sz : -1,     z + 1 < nz ? v + sz : -1};
      for (int64_t u : nb) {
        if (u < 0 || w.grid[u] != 0 || !in_domain(u)) continue;
        w.grid[u] = l;
        w.next.push_back(static_cast<uint32_t>(u));
        w.touched.push_back(static_cast<uint32_t>(u));
      }
    }
    w.frontier.swap(w.next);
  }
  std::vector<int32_t> lab(n);
  for (size_t i = 0; i < n; ++i) lab[i] = w.grid[vox[i]];
  for (uint32_t v : w.touched) w.grid[v] = 0;

  std::unordered_map<int, Track*> by_label;
  for (auto& t : tracks_) by_label[t->label] = t.get();
  for (size_t i = 0; i < n; ++i) {
    if (lab[i] != 0 && !by_label.count(lab[i])) lab[i] = 0;  // a label that has ended
  }

  // 2. Outlier elimination: fragments of a label cut off from its main body.
  // The dense grid holds this frame's labels while neighbours are looked up.
  for (size_t i = 0; i < n; ++i) w.grid[vox[i]] = lab[i];
  {
    Components parts;
    ConnectedComponents6(volume_, vox, lab.data(), &parts);
    std::unordered_map<int, int> main_part;  // label -> its largest component
    for (size_t i = 0; i < n; ++i) {
      if (lab[i] == 0) continue;
      int& m = main_part[lab[i]];
      if (m == 0 || parts.size[parts.label[i]] > parts.size[m]) m = parts.label[i];
    }
    // Bounding boxes of the parts, to tell a limb the carving cut off (near its
    // body: kept) from a stray piece far from it (dropped).
    std::vector<Eigen::Vector3i> lo(parts.count + 1, volume_.dims), hi(parts.count + 1, Eigen::Vector3i(-1, -1, -1));
    for (size_t i = 0; i < n; ++i) {
      if (lab[i] == 0) continue;
      const Eigen::Vector3i c = volume_.Coord(vox[i]);
      lo[parts.label[i]] = lo[parts.label[i]].cwiseMin(c);
      hi[parts.label[i]] = hi[parts.label[i]].cwiseMax(c);
    }
    std::vector<std::vector<uint32_t>> members(parts.count + 1);
    for (size_t i = 0; i < n; ++i) {
      if (lab[i] == 0) continue;
      const int c = parts.label[i];
      const int m = main_part[lab[i]];
      if (c == m) continue;
      const double limit = std::min<double>(min_voxels_, options_.fragment_fraction * parts.size[m]);
      if (parts.size[c] < limit) members[c].push_back(static_cast<uint32_t>(i));
    }
    for (int c = 1; c <= parts.count; ++c) {
      if (members[c].empty()) continue;
      const int own = lab[members[c][0]];
      std::unordered_map<int, int> touching;
      for (uint32_t i : members[c]) {
        const int64_t v = vox[i];
        const int x = static_cast<int>(v % nx), y = static_cast<int>((v / nx) % ny);
        const int z = static_cast<int>(v / sz);
        const int64_t nb[6] = {x > 0 ? v - 1 : -1,  x + 1 < nx ? v + 1 : -1,
                               y > 0 ? v - sy : -1, y + 1 < ny ? v + sy : -1,
                               z > 0 ? v - sz : -1, z + 1 < nz ? v + sz : -1};
        for (int64_t u : nb) {
          if (u >= 0 && w.grid[u] != 0 && w.grid[u] != own) ++touching[w.grid[u]];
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
        const bool near = ((lo[c].array() - tv_) <= hi[m].array()).all() &&
                          ((hi[c].array() + tv_) >= lo[m].array()).all();
        if (near) continue;
      }
      for (uint32_t i : members[c]) {
        lab[i] = best;
        w.grid[vox[i]] = best;
      }
    }
  }

  // 3. Detection: unlabeled components. A big one inside the gate of a track
  // that lost its voxels takes that track back; otherwise it is a candidate.
  {
    std::vector<int32_t> unl(n);
    for (size_t i = 0; i < n; ++i) unl[i] = lab[i] == 0 ? 1 : 0;
    Components cc;
    ConnectedComponents6(volume_, vox, unl.data(), &cc);
    std::vector<Eigen::Vector2d> centre(cc.count + 1, Eigen::Vector2d::Zero());
    for (size_t i = 0; i < n; ++i) {
      if (cc.label[i]) centre[cc.label[i]] += volume_.Center(static_cast<int64_t>(vox[i])).head<2>();
    }
    std::vector<int> assign(cc.count + 1, 0);
    std::set<int> taken;
    for (int c = 1; c <= cc.count; ++c) {
      if (cc.size[c] < min_voxels_) continue;
      centre[c] /= cc.size[c];
      Track* best = nullptr;
      double best_d2 = options_.gate_chi2;
      for (auto& t : tracks_) {
        if (t->id == 0 || t->missing == 0 || taken.count(t->label)) continue;
        const double d2 = t->kf.Distance2(centre[c], options_.position_sigma_m);
        if (d2 <= best_d2) best = t.get(), best_d2 = d2;
      }
      if (best) {
        taken.insert(best->label);
        assign[c] = best->label;
      } else {
        auto t = std::make_unique<Track>();
        t->label = next_label_++;
        t->first_seen = frame;
        assign[c] = t->label;
        by_label[t->label] = t.get();
        tracks_.push_back(std::move(t));
      }
    }
    for (size_t i = 0; i < n; ++i) {
      if (cc.label[i] && assign[cc.label[i]]) lab[i] = assign[cc.label[i]];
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
    const Eigen::Vector3i c = volume_.Coord(vox[i]);
    ++t->voxels;
    t->sum += volume_.Center(c);
    t->lo = t->lo.cwiseMin(c);
    t->hi = t->hi.cwiseMax(c);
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
  }
  if (!ended.empty()) {
    std::set<int> gone(ended.begin(), ended.end());
    for (size_t i = 0; i < n; ++i) {
      if (lab[i] && gone.count(lab[i])) lab[i] = 0;
    }
    std::erase_if(tracks_, [&](const std::unique_ptr<Track>& t) { return gone.count(t->label) > 0; });
    by_label.clear();
    for (auto& t : tracks_) by_label[t->label] = t.get();
  }

  // 5. Output, contact events, and the state the next frame starts from.
  for (uint32_t v : vox) w.grid[v] = 0;
  out->voxel_track.assign(n, 0);
  out->candidates = 0;
  for (auto& t : tracks_) out->candidates += t->id == 0;
  for (size_t i = 0; i < n; ++i) {
    if (lab[i] == 0) continue;
    const int id = by_label[lab[i]]->id;
    out->voxel_track[i] = id;
    w.grid[vox[i]] = id;
  }
  std::set<std::pair<int, int>> contacts;
  for (size_t i = 0; i < n; ++i) {
    const int a = out->voxel_track[i];
    if (a == 0) continue;
    const int64_t v = vox[i];
    const int x = static_cast<int>(v % nx), y = static_cast<int>((v / nx) % ny);
    const int z = static_cast<int>(v / sz);
    const int64_t nb[3] = {x + 1 < nx ? v + 1 : -1, y + 1 < ny ? v + sy : -1, z + 1 < nz ? v + sz : -1};
    for (int64_t u : nb) {
      const int b = u >= 0 ? w.grid[u] : 0;
      if (b != 0 && b != a) contacts.insert({std::min(a, b), std::max(a, b)});
    }
  }
  for (uint32_t v : vox) w.grid[v] = 0;
  for (const auto& c : contacts) {
    if (!w.contacts.count(c)) out->events.push_back({LabelEvent::kContactStart, frame, c.first, c.second});
  }
  for (const auto& c : w.contacts) {
    if (!contacts.count(c)) out->events.push_back({LabelEvent::kContactEnd, frame, c.first, c.second});
  }
  w.contacts = std::move(contacts);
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
  w.prev_labels = std::move(lab);
  w.prev_occupancy = hull.occupancy;
  have_prev_ = true;
  prev_time_us_ = timestamp_us;
  return OkStatus();
}

}  // namespace voxcap
