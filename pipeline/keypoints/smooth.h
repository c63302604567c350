// The keypoint path's joints over time: per tracked person and keypoint, a
// constant-velocity Kalman filter in 3D, so a joint triangulated from few
// views is not as noisy as its two rays, and a joint missed for a few frames
// (hidden in the views that would pin it) is carried by its motion instead
// of being dropped.
//
// Each frame, every joint of the person is predicted to the frame's time
// (process noise: `accel_sigma`, m/s^2, white acceleration), then updated
// with the triangulated position (measurement noise `measurement_sigma_m`
// for a joint two views agree on, less by sqrt(views - 1) with more). A
// two-view measurement beyond the gate (chi-square, 3 degrees of freedom)
// is left out and the joint coasts, unless it is left out twice in a row:
// then the filter restarts from it (a fast move, not a wrong joint); one
// three views or more agree on restarts it at once (a running foot moves
// 0.25 m between frames). A joint not
// measured coasts for at most `max_coast_frames`, its confidence times
// `coast_confidence` per frame; after that it is not placed (confidence 0),
// as without the filter. The filter is causal: no frame waits for a later
// one.
//
//   JointFilter filter({});
//   filter.Filter(track_id, timestamp_us, &person);  // after the tracker gave the id
//   filter.Forget(track_id);                          // when the track ends
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>

#include "core/status.h"
#include "pipeline/keypoints/assemble.h"

namespace voxcap {

struct JointFilterOptions {
  bool enabled = true;
  double accel_sigma = 20;           // m/s^2
  double measurement_sigma_m = 0.03;  // a joint two views agree on
  double gate_chi2 = 16.27;           // 99.9 % of a 3-D Gaussian
  int max_coast_frames = 3;
  float coast_confidence = 0.5f;
  Status Check() const;
};

class JointFilter {
 public:
  explicit JointFilter(const JointFilterOptions& options) : options_(options) {}
  // Frames of one track in order. Rewrites the person's joints (filtered,
  // or coasted where not measured: views 0, confidence lowered).
  void Filter(int track, int64_t timestamp_us, KeypointPerson* person);
  void Forget(int track) { tracks_.erase(track); }
  // Every track's filters, for a session checkpoint; RestoreState puts
  // them back (DATA_LOSS for bytes this build did not write; the filter is
  // then unchanged).
  std::string SaveState() const;
  Status RestoreState(std::string_view state);

 private:
  struct Joint {
    bool live = false;
    Eigen::Vector3d x = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
    Eigen::Matrix2d p = Eigen::Matrix2d::Identity();  // (position, velocity) covariance, the same per axis
    int coasted = 0, rejected = 0;
    float confidence = 0;
  };
  struct Track {
    int64_t timestamp_us = 0;
    std::array<Joint, kCocoKeypoints> joints;
  };
  JointFilterOptions options_;
  std::map<int, Track> tracks_;
};

}  // namespace voxcap
