#include "pipeline/keypoints/smooth.h"

#include <climits>
#include <cmath>

#include "core/bytes.h"

namespace voxcap {

Status JointFilterOptions::Check() const {
  if (!(accel_sigma > 0) || !(measurement_sigma_m > 0) || !(gate_chi2 > 0) || max_coast_frames < 0 ||
      !(coast_confidence >= 0 && coast_confidence <= 1))
    return InvalidArgumentError(
        "keypoints: the joint filter needs accel_sigma, measurement_sigma_m and gate_chi2 > 0, "
        "max_coast_frames >= 0 and coast_confidence in [0, 1]");
  return OkStatus();
}

void JointFilter::Filter(int track, int64_t timestamp_us, KeypointPerson* person) {
  if (!options_.enabled) return;
  auto [it, fresh] = tracks_.try_emplace(track);
  Track& t = it->second;
  const double dt = fresh ? 0.0 : std::max(0.0, static_cast<double>(timestamp_us - t.timestamp_us) * 1e-6);
  t.timestamp_us = timestamp_us;
  const double q = options_.accel_sigma * options_.accel_sigma;
  Eigen::Matrix2d f;
  f << 1, dt, 0, 1;
  Eigen::Matrix2d qm;
  qm << q * dt * dt * dt * dt / 4, q * dt * dt * dt / 2, q * dt * dt * dt / 2, q * dt * dt;
  for (int k = 0; k < kCocoKeypoints; ++k) {
    Joint& j = t.joints[k];
    const bool measured = person->confidence[k] > 0 && person->views[k] >= 2;
    const double r = options_.measurement_sigma_m * options_.measurement_sigma_m /
                     std::max(1, person->views[k] - 1);
    auto restart = [&] {
      j.live = true;
      j.x = person->joints[k];
      j.v.setZero();
      j.p << r, 0, 0, 1.0;  // (1 m/s)^2: the joint's speed is not known yet
      j.coasted = j.rejected = 0;
      j.confidence = person->confidence[k];
    };
    if (!j.live) {
      if (measured) restart();
      continue;
    }
    // Predict.
    j.x += dt * j.v;
    j.p = f * j.p * f.transpose() + qm;
    if (measured) {
      const Eigen::Vector3d y = person->joints[k] - j.x;
      const double s = j.p(0, 0) + r;
      const bool outside = y.squaredNorm() / s > options_.gate_chi2;
      if (outside && j.rejected == 0 && person->views[k] < 3) {
        ++j.rejected;  // two views' joint left out once: coast; twice in a row: restart below
      } else if (outside) {  // three views or more agree: the joint moved fast, not wrong
        restart();
        continue;
      } else {
        const Eigen::Vector2d gain = j.p.col(0) / s;
        j.x += gain(0) * y;
        j.v += gain(1) * y;
        j.p -= gain * j.p.row(0);
        j.coasted = j.rejected = 0;
        j.confidence = person->confidence[k];
        person->joints[k] = j.x;
        continue;
      }
    }
    if (!measured) j.rejected = 0;
    // Coast on the motion, if not for too long.
    if (++j.coasted > options_.max_coast_frames) {
      j.live = false;
      if (!measured) {
        person->confidence[k] = 0;
        person->views[k] = 0;
      }
      continue;
    }
    j.confidence *= options_.coast_confidence;
    person->joints[k] = j.x;
    person->confidence[k] = j.confidence;
    person->views[k] = 0;
  }
}

// ---------------------------------------------------------------- checkpoints
namespace {
constexpr uint32_t kFilterMagic = 0x31464b56;   // "VKF1"
constexpr uint64_t kMaxTracks = 0xffff;

Status Bad(const char* what, const std::string& part) {
  return DataLossError("keypoint " + std::string(what) + " state: " + part +
                       " (not a checkpoint this build wrote)");
}
bool Finite(double v) { return std::isfinite(v); }
}  // namespace


std::string JointFilter::SaveState() const {
  ByteWriter b;
  b.U32(kFilterMagic);
  b.Varint(tracks_.size());
  for (const auto& [id, t] : tracks_) {
    b.Varint(static_cast<uint64_t>(id));
    b.I64(t.timestamp_us);
    for (const Joint& j : t.joints) {
      b.U8(j.live);
      for (int k = 0; k < 3; ++k) b.F64(j.x[k]), b.F64(j.v[k]);
      for (int k = 0; k < 4; ++k) b.F64(j.p.data()[k]);
      b.Varint(static_cast<uint64_t>(j.coasted));
      b.Varint(static_cast<uint64_t>(j.rejected));
      b.F32(j.confidence);
    }
  }
  return b.Take();
}

Status JointFilter::RestoreState(std::string_view state) {
  ByteReader r(state);
  uint32_t magic = 0;
  uint64_t n = 0;
  if (!r.U32(&magic) || magic != kFilterMagic) return Bad("filter", "unknown format");
  if (!r.Varint(&n) || n > kMaxTracks) return Bad("filter", "track count");
  std::map<int, Track> tracks;
  for (uint64_t i = 0; i < n; ++i) {
    uint64_t id = 0;
    if (!r.Varint(&id) || id < 1 || id > INT32_MAX || tracks.count(static_cast<int>(id))) return Bad("filter", "track id");
    Track& t = tracks[static_cast<int>(id)];
    if (!r.I64(&t.timestamp_us)) return Bad("filter", "truncated");
    for (Joint& j : t.joints) {
      uint8_t live = 0;
      uint64_t coasted = 0, rejected = 0;
      if (!r.U8(&live) || live > 1) return Bad("filter", "joint");
      j.live = live;
      for (int k = 0; k < 3; ++k)
        if (!r.F64(&j.x[k]) || !r.F64(&j.v[k]) || !Finite(j.x[k]) || !Finite(j.v[k])) return Bad("filter", "joint");
      for (int k = 0; k < 4; ++k)
        if (!r.F64(&j.p.data()[k]) || !Finite(j.p.data()[k])) return Bad("filter", "joint");
      if (!r.Varint(&coasted) || coasted > 1000 || !r.Varint(&rejected) || rejected > 1000 || !r.F32(&j.confidence) ||
          !(j.confidence >= 0 && j.confidence <= 1))
        return Bad("filter", "joint");
      j.coasted = static_cast<int>(coasted);
      j.rejected = static_cast<int>(rejected);
    }
  }
  if (!r.done()) return Bad("filter", "trailing bytes");
  tracks_ = std::move(tracks);
  return OkStatus();
}

}  // namespace voxcap
