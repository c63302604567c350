// VolumeLabeler checkpoints: the tracks and the previous frame's labels as
// bytes, and back (a resumed session goes on with the same identities).
#include <algorithm>
#include <climits>
#include <cstring>

#include "core/bytes.h"
#include "pipeline/label/labeler.h"
#include "pipeline/label/labeler_internal.h"

namespace voxcap {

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
