#include "pipeline/keypoints/track.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <set>
#include <tuple>

#include "core/bytes.h"
#include "pipeline/label/kalman.h"

namespace voxcap {

struct KeypointTracker::Entry {
  int id = 0;           // 0: a candidate
  int consecutive = 0;  // frames in a row with a person
  int missing = 0;      // frames in a row without
  int64_t first_frame = 0, last_frame = 0;
  KalmanCv kf;
  bool seen = false;  // this frame
  int person = -1;    // this frame's person
};

Status KeypointTrackOptions::Check() const {
  if (!(reacquire_m >= 0)) return InvalidArgumentError("keypoints: reacquire_m must be >= 0");
  return OkStatus();
}

KeypointTracker::KeypointTracker(const LabelOptions& label, const AssemblyOptions& assembly,
                                 const KeypointTrackOptions& track)
    : label_(label), assembly_(assembly), track_(track) {}
KeypointTracker::~KeypointTracker() = default;

Status KeypointTracker::Track(const std::vector<KeypointPerson>& people, int64_t frame, int64_t timestamp_us,
                              LabeledFrame* labels, std::vector<int>* ids) {
  VOXCAP_RETURN_IF_ERROR(label_.Check());
  VOXCAP_RETURN_IF_ERROR(assembly_.Check());
  VOXCAP_RETURN_IF_ERROR(track_.Check());
  labels->frame = frame;
  labels->voxel_track.clear();
  labels->tracks.clear();
  labels->events.clear();
  labels->candidates = 0;
  ids->assign(people.size(), 0);
  const double dt = have_prev_ ? std::max(0.0, static_cast<double>(timestamp_us - prev_time_us_) * 1e-6) : 0.0;
  have_prev_ = true;
  prev_time_us_ = timestamp_us;
  for (auto& t : tracks_) {
    if (dt > 0) t->kf.Predict(dt, label_.accel_sigma);
    t->seen = false;
    t->person = -1;
  }
  std::vector<Eigen::Vector2d> floor(people.size());
  std::vector<uint8_t> placed(people.size(), 0);
  for (size_t i = 0; i < people.size(); ++i) placed[i] = FloorPosition(people[i], &floor[i]);

  // Confirmed tracks choose first, then candidates; nearest pairs first.
  std::vector<std::tuple<int, double, size_t, size_t>> pairs;  // (candidate?, d2, track, person)
  for (size_t t = 0; t < tracks_.size(); ++t)
    for (size_t i = 0; i < people.size(); ++i) {
      if (!placed[i]) continue;
      const double d2 = tracks_[t]->kf.Distance2(floor[i], label_.position_sigma_m);
      if (d2 <= label_.gate_chi2) pairs.emplace_back(tracks_[t]->id == 0, d2, t, i);
    }
  std::sort(pairs.begin(), pairs.end());
  std::vector<uint8_t> taken(people.size(), 0);
  for (const auto& [cand, d2, t, i] : pairs) {
    Entry& tr = *tracks_[t];
    if (tr.seen || taken[i]) continue;
    tr.seen = true;
    tr.person = static_cast<int>(i);
    taken[i] = 1;
  }
  // Confirmed tracks that found nobody take the people near their prediction.
  std::vector<std::tuple<double, size_t, size_t>> near;  // (distance, track, person)
  for (size_t t = 0; t < tracks_.size(); ++t) {
    if (tracks_[t]->seen || tracks_[t]->id == 0) continue;
    for (size_t i = 0; i < people.size(); ++i) {
      if (taken[i] || !placed[i]) continue;
      const double d = (floor[i] - tracks_[t]->kf.s.head<2>()).norm();
      if (d <= track_.reacquire_m) near.emplace_back(d, t, i);
    }
  }
  std::sort(near.begin(), near.end());
  for (const auto& [d, t, i] : near) {
    Entry& tr = *tracks_[t];
    if (tr.seen || taken[i]) continue;
    tr.seen = true;
    tr.person = static_cast<int>(i);
    taken[i] = 1;
  }
  for (size_t i = 0; i < people.size(); ++i) {
    if (taken[i] || !placed[i]) continue;
    auto t = std::make_unique<Entry>();
    t->kf.Init(floor[i], label_.position_sigma_m);
    t->first_frame = frame;
    t->seen = true;
    t->person = static_cast<int>(i);
    t->consecutive = 0;  // counted below with the others
    tracks_.push_back(std::move(t));
  }
  // Births, misses, deaths.
  std::vector<std::unique_ptr<Entry>> kept;
  for (auto& t : tracks_) {
    if (t->seen) {
      if (t->consecutive > 0 || t->missing > 0) t->kf.Update(floor[static_cast<size_t>(t->person)], label_.position_sigma_m);
      ++t->consecutive;
      t->missing = 0;
      t->last_frame = frame;
      if (t->id == 0 && t->consecutive >= label_.birth_frames) {
        t->id = next_id_++;
        labels->events.push_back({LabelEvent::kEnter, frame, t->id, 0});
      }
      if (t->id != 0) (*ids)[static_cast<size_t>(t->person)] = t->id;
      else ++labels->candidates;
      kept.push_back(std::move(t));
      continue;
    }
    t->consecutive = 0;
    ++t->missing;
    if (t->id == 0) continue;  // a candidate must be seen in a row
    if (t->missing > label_.max_missing_frames) {
      labels->events.push_back({LabelEvent::kLeave, t->last_frame, t->id, 0});
      continue;
    }
    kept.push_back(std::move(t));
  }
  tracks_ = std::move(kept);

  for (const auto& t : tracks_) {
    if (!t->seen || t->id == 0) continue;
    const KeypointPerson& p = people[static_cast<size_t>(t->person)];
    TrackState s;
    s.id = t->id;
    s.floor = t->kf.s.head<2>();
    s.velocity = t->kf.s.tail<2>();
    s.first_frame = t->first_frame;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int n = 0;
    s.box_min = Eigen::Vector3d::Constant(1e300);
    s.box_max = Eigen::Vector3d::Constant(-1e300);
    for (int k = 0; k < kCocoKeypoints; ++k) {
      if (p.confidence[k] <= 0) continue;
      sum += p.joints[k];
      ++n;
      s.box_min = s.box_min.cwiseMin(p.joints[k]);
      s.box_max = s.box_max.cwiseMax(p.joints[k]);
    }
    s.centroid = sum / std::max(1, n);
    s.height_m = std::max(0.0, s.box_max.z());
    labels->tracks.push_back(s);
  }
  std::sort(labels->tracks.begin(), labels->tracks.end(),
            [](const TrackState& a, const TrackState& b) { return a.id < b.id; });

  // Contacts between the tracks seen this frame.
  std::vector<std::pair<int, int>> now;
  for (size_t a = 0; a < tracks_.size(); ++a)
    for (size_t b = 0; b < tracks_.size(); ++b) {
      const Entry& x = *tracks_[a];
      const Entry& y = *tracks_[b];
      if (!x.seen || !y.seen || x.id == 0 || y.id == 0 || x.id >= y.id) continue;
      if (Interpenetration(people[static_cast<size_t>(x.person)], people[static_cast<size_t>(y.person)], assembly_) > 0)
        now.emplace_back(x.id, y.id);
    }
  std::sort(now.begin(), now.end());
  for (const auto& c : now)
    if (!std::binary_search(contacts_.begin(), contacts_.end(), c))
      labels->events.push_back({LabelEvent::kContactStart, frame, c.first, c.second});
  for (const auto& c : contacts_)
    if (!std::binary_search(now.begin(), now.end(), c))
      labels->events.push_back({LabelEvent::kContactEnd, frame, c.first, c.second});
  contacts_ = std::move(now);
  return OkStatus();
}

// ---------------------------------------------------------------- checkpoints

namespace {
constexpr uint32_t kTrackerMagic = 0x31544b56;  // "VKT1": bump when the layout changes
Status BadTracker(const std::string& part) {
  return DataLossError("keypoint tracker state: " + part + " (not a checkpoint this build wrote)");
}
}  // namespace

std::string KeypointTracker::SaveState() const {
  ByteWriter b;
  b.U32(kTrackerMagic);
  b.Varint(static_cast<uint64_t>(next_id_));
  b.U8(have_prev_);
  b.I64(prev_time_us_);
  b.Varint(tracks_.size());
  for (const auto& t : tracks_) {
    b.Varint(static_cast<uint64_t>(t->id));
    b.Varint(static_cast<uint64_t>(t->consecutive));
    b.Varint(static_cast<uint64_t>(t->missing));
    b.I64(t->first_frame);
    b.I64(t->last_frame);
    for (int k = 0; k < 4; ++k) b.F64(t->kf.s[k]);
    for (int k = 0; k < 16; ++k) b.F64(t->kf.p.data()[k]);
  }
  b.Varint(contacts_.size());
  for (const auto& [a, c] : contacts_) b.Varint(static_cast<uint64_t>(a)), b.Varint(static_cast<uint64_t>(c));
  return b.Take();
}

Status KeypointTracker::RestoreState(std::string_view state) {
  ByteReader r(state);
  uint32_t magic = 0;
  uint64_t next_id = 0, n = 0;
  uint8_t have_prev = 0;
  int64_t prev_time = 0;
  if (!r.U32(&magic) || magic != kTrackerMagic) return BadTracker("unknown format");
  if (!r.Varint(&next_id) || next_id < 1 || next_id > INT32_MAX) return BadTracker("next id");
  if (!r.U8(&have_prev) || have_prev > 1 || !r.I64(&prev_time)) return BadTracker("truncated");
  if (!r.Varint(&n) || n > 0xffff) return BadTracker("track count");
  std::vector<std::unique_ptr<Entry>> tracks;
  std::set<uint64_t> ids;
  for (uint64_t i = 0; i < n; ++i) {
    auto t = std::make_unique<Entry>();
    uint64_t id = 0, consecutive = 0, missing = 0;
    if (!r.Varint(&id) || id >= next_id || (id != 0 && !ids.insert(id).second)) return BadTracker("track id");
    if (!r.Varint(&consecutive) || consecutive > INT32_MAX || !r.Varint(&missing) || missing > INT32_MAX)
      return BadTracker("track counters");
    t->id = static_cast<int>(id);
    t->consecutive = static_cast<int>(consecutive);
    t->missing = static_cast<int>(missing);
    if (!r.I64(&t->first_frame) || !r.I64(&t->last_frame)) return BadTracker("truncated");
    for (int k = 0; k < 4; ++k)
      if (!r.F64(&t->kf.s[k]) || !std::isfinite(t->kf.s[k])) return BadTracker("track filter");
    for (int k = 0; k < 16; ++k)
      if (!r.F64(&t->kf.p.data()[k]) || !std::isfinite(t->kf.p.data()[k])) return BadTracker("track filter");
    tracks.push_back(std::move(t));
  }
  uint64_t nc = 0;
  if (!r.Varint(&nc) || nc > 0xffff) return BadTracker("contact count");
  std::vector<std::pair<int, int>> contacts;
  for (uint64_t i = 0; i < nc; ++i) {
    uint64_t a = 0, c = 0;
    if (!r.Varint(&a) || !r.Varint(&c) || a < 1 || a >= c || c >= next_id) return BadTracker("contact");
    contacts.emplace_back(static_cast<int>(a), static_cast<int>(c));
  }
  if (!std::is_sorted(contacts.begin(), contacts.end()) || !r.done()) return BadTracker("contacts");
  tracks_ = std::move(tracks);
  contacts_ = std::move(contacts);
  next_id_ = std::max(next_id_, static_cast<int>(next_id));
  have_prev_ = have_prev != 0;
  prev_time_us_ = prev_time;
  return OkStatus();
}

}  // namespace voxcap
