#include "pipeline/keypoints/smooth.h"

#include <cmath>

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

}  // namespace voxcap
