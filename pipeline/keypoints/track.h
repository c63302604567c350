// The keypoint path's people over time: identities from frame to frame with
// the labeler's own floor filter and gate (pipeline/label/kalman.h), so a
// keypoint session's tracks, ids and events mean what a voxel session's do.
//
// Per frame, every track's constant-velocity filter predicts its floor
// position; each assembled person (its pelvis, else its shoulders, on the
// floor) goes to the track whose prediction it is nearest to in
// Mahalanobis distance, inside the gate, closest pairs first; a person no
// track takes goes to a confirmed track near it that found nobody
// (KeypointTrackOptions::reacquire_m), else starts a candidate, which becomes a track (an id, never
// reused in the session) after `birth_frames` frames in a row; a track
// unseen for more than `max_missing_frames` ends. Events: enter, leave, and
// contact start / end when two tracks' limb capsules touch (papers/003's
// interpenetration term above zero).
//
//   KeypointTracker tracker(label_options, assembly_options);
//   std::vector<int> ids;  // per person: its track id, 0 while a candidate
//   tracker.Track(people, frame, timestamp_us, &labels, &ids);
#pragma once

#include <cstdint>
#include <algorithm>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "pipeline/keypoints/assemble.h"
#include "pipeline/label/labeler.h"

namespace voxcap {

struct KeypointTrackOptions {
  // A person no track's gate holds, within this distance (m, on the floor)
  // of the prediction of a confirmed track that found nobody this frame,
  // is that track's (nearest first) rather than a new candidate: two people
  // are not half a metre apart without both being seen, and a few frames of
  // a badly triangulated hip put a person beyond a gate sized for a hull's
  // centroid.
  double reacquire_m = 0.5;
  Status Check() const;
};

class KeypointTracker {
 public:
  // Uses LabelOptions' birth_frames, max_missing_frames, gate_chi2,
  // accel_sigma and position_sigma_m.
  KeypointTracker(const LabelOptions& label, const AssemblyOptions& assembly,
                  const KeypointTrackOptions& track = {});
  ~KeypointTracker();
  // Frames in order. `labels` gets the tracks seen this frame (voxels 0,
  // centroid and box from the joints, height from the highest joint) and
  // the events; `voxel_track` stays empty. `ids[i]` is person i's track id,
  // 0 while it is a candidate.
  Status Track(const std::vector<KeypointPerson>& people, int64_t frame, int64_t timestamp_us,
               LabeledFrame* labels, std::vector<int>* ids);
  // New people get ids from `next` on.
  void ReserveIds(int next) { next_id_ = std::max(next_id_, next); }
  // The tracks, their filters and open contacts, for a session checkpoint;
  // RestoreState puts them back (DATA_LOSS for bytes this build did not
  // write; the tracker is then unchanged).
  std::string SaveState() const;
  Status RestoreState(std::string_view state);
  int next_id() const { return next_id_; }

 private:
  struct Entry;  // a track or candidate
  LabelOptions label_;
  AssemblyOptions assembly_;
  KeypointTrackOptions track_;
  std::vector<std::unique_ptr<Entry>> tracks_;  // candidates too (id 0)
  int next_id_ = 1;
  bool have_prev_ = false;
  int64_t prev_time_us_ = 0;
  std::vector<std::pair<int, int>> contacts_;  // open contacts (a < b)
};

}  // namespace voxcap
