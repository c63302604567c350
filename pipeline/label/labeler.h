// People in the volume: per-frame voxel labels with identities that survive
// contact (Shimosaka et al. §3.2–3.3), and the tracks behind them (Gammeter et al.).
//
// Per frame, on the carved hull:
//  1. Search type volume labeling: every occupied voxel takes the label of the
//     nearest labeled voxel of the previous frame, nearest by 6-connected path
//     length through voxels occupied in either frame, if that length is at most
//     T_v (Shimosaka et al.: 7 at 35 mm; here `search_distance_m`, 0.245 m). One
//     multi-source breadth-first pass from all labeled voxels of t - 1.
//  2. Outlier elimination: a small fragment of a label, cut off from its main
//     body, goes to the person it touches most, or becomes unlabeled.
//  3. Detection: unlabeled voxels form 6-connected components; those of at
//     least `min_person_volume_m3` become candidates — or, inside the gate of
//     a track lost a moment ago (Kalman prediction), that track again.
//  4. Tracks: a candidate becomes a track (a person, with an id never reused in
//     the session) after `birth_frames` consecutive frames; a track whose
//     volume stays below the minimum for more than `max_missing_frames` ends.
//     Floor position and velocity come from a constant-velocity Kalman filter.
//  5. Events: enter (a track is born), leave (it ends), contact start / end
//     (two tracks' voxels touch).
//
//   VolumeLabeler labeler(volume, {});
//   LabeledFrame out;
//   labeler.Label(hull, frame_index, timestamp_us, &out);
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "pipeline/carve/carver.h"
#include "pipeline/geometry/volume.h"
#include "core/status.h"

namespace voxcap {

struct LabelOptions {
  // Smallest component that may be a person: Shimosaka et al.'s ~1000 voxels at 35 mm.
  double min_person_volume_m3 = 1000 * 0.035 * 0.035 * 0.035;
  int birth_frames = 3;              // consecutive frames before a candidate is a person
  double search_distance_m = 0.245;  // T_v: 7 voxels at 35 mm, scaled to the voxel size
  // A fragment of a label smaller than this share of the label's main body
  // (and than the minimum person volume) is an outlier.
  double fragment_fraction = 0.25;
  // A track below the minimum volume (or gone) this many frames ends; until
  // then a new component inside its gate takes its id back.
  int max_missing_frames = 30;
  // Move the previous frame's voxels of each track by its predicted floor
  // motion before the search (people passing each other).
  bool motion_compensation = true;
  double gate_chi2 = 9.21;           // 99 % gate of the 2-D floor-position prediction
  double accel_sigma = 3.0;          // m/s^2, Kalman process noise (walking, turning)
  double position_sigma_m = 0.05;    // floor-position measurement noise
  Status Check() const;
};

struct TrackState {
  int id = 0;                        // 1, 2, ... never reused within the session
  int voxels = 0;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  // m, world
  Eigen::Vector2d floor = Eigen::Vector2d::Zero();     // filtered floor position (m)
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero();  // m/s, from the Kalman filter
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero(), box_max = Eigen::Vector3d::Zero();
  double height_m = 0;               // top of the highest voxel above the floor
  int64_t first_frame = 0;
};

struct LabelEvent {
  // kSegmentationLost (from CapturePipeline, not the labeler): a person seen
  // in the previous frame is not in this one while their predicted
  // silhouette came out empty in most views that see it.
  enum Kind { kEnter, kLeave, kContactStart, kContactEnd, kSegmentationLost };
  Kind kind;
  int64_t frame;       // the frame it happened in (leave: the last frame the person was seen)
  int track = 0;
  int other = 0;       // contact: the second track (track < other)
};

struct LabeledFrame {
  int64_t frame = 0;
  std::vector<int32_t> voxel_track;  // per hull voxel: track id, 0 = nobody (yet)
  std::vector<TrackState> tracks;    // tracks seen this frame, by id
  std::vector<LabelEvent> events;
  int candidates = 0;                // components waiting to become tracks
};

class VolumeLabeler {
 public:
  VolumeLabeler(const Volume& volume, const LabelOptions& options);
  ~VolumeLabeler();
  // Frames in order; `timestamp_us` is the capture time (drives the filter).
  Status Label(const Hull& hull, int64_t frame, int64_t timestamp_us, LabeledFrame* out);
  const LabelOptions& options() const { return options_; }
  int search_distance_voxels() const { return tv_; }
  int min_person_voxels() const { return min_voxels_; }

  // The state after the last frame (tracks, their filters, the previous
  // frame's labelled voxels, open contacts), for a session checkpoint.
  std::string SaveState() const;
  // Puts a SaveState() back into a labeler of the same volume; the next
  // Label() goes on from it (a gap in frames is fine: the filters predict
  // across it). DATA_LOSS when the bytes are not a state this build wrote
  // for this volume; the labeler is then unchanged.
  Status RestoreState(std::string_view state);
  // New people get ids from `next` on (a resumed session's history may
  // hold ids the restored state has not seen).
  void ReserveIds(int next);
  int next_id() const { return next_id_; }

 private:
  struct Track;
  struct Workspace;
  Volume volume_;
  LabelOptions options_;
  int tv_ = 7, min_voxels_ = 1000;
  int next_id_ = 1;
  int NewLabel();       // 0 when all 65535 are in use
  int next_label_ = 1;  // internal labels (16 bit): tracks and candidates alike
  std::vector<int> free_labels_;
  std::vector<std::unique_ptr<Track>> tracks_;
  std::unique_ptr<Workspace> ws_;
  bool have_prev_ = false;
  int64_t prev_time_us_ = 0;
};

}  // namespace voxcap
