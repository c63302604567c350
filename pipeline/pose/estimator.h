// Stage 3 of the pipeline (docs/architecture.md): every tracked person's skeleton, per
// frame, people in parallel. Per person: cylindrical feature of the person's
// voxels -> codebook retrieval (rotation-invariant ANN + shift re-ranking) ->
// Viterbi decoding with a fixed lag -> articulated refinement on the voxels.
//
// With lag L > 0 the pose of frame t is produced with frame t + L (the
// decoder's decision needs L more frames); PersonPose::frame says which frame
// a pose belongs to.
//
//   PoseEstimator est(&codebook, volume, {});
//   std::vector<PersonPose> poses;
//   est.Estimate(hull, labeled, timestamp_us, &poses);
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <span>
#include <string_view>
#include <vector>

#include "pipeline/carve/carver.h"
#include "pipeline/geometry/volume.h"
#include "pipeline/label/labeler.h"
#include "pipeline/pose/codebook.h"
#include "pipeline/pose/decoder.h"
#include "pipeline/pose/keypoint_rays.h"
#include "pipeline/pose/refine.h"

namespace voxcap {

struct PoseOptions {
  QueryOptions query;
  DecodeOptions decode;
  RefineOptions refine;
  HybridOptions hybrid;  // detections to people, in hybrid mode
  bool refine_enabled = true;
  float floor_z_m = 0;            // the floor's height in world coordinates
  int height_window = 150;        // frames of per-frame heights the standing height is taken from
  float height_percentile = 0.75f;
  int min_voxels = 50;            // fewer voxels: no pose this frame
  int recombine_candidates = 48;  // decoder states offered to limb recombination
  // Per-person trunk thickness: the excess (in voxels) an average build
  // shows in the hull, and the rate the scale follows the measured excess.
  float trunk_excess_voxels = 0.48f;
  float trunk_rate = 0.2f;
  // The top of the head, not of the hull: a frame's height is where the
  // hull's top is at most head_crown_m above the highest slice holding a
  // blob of at least head_area_m2 (a head is 15-20 cm across; a raised
  // forearm and hand about 8 cm), so raised hands do not make the person
  // taller. head_area_m2 = 0 takes the hull's top.
  float head_area_m2 = 0.01f;
  float head_crown_m = 0.06f;
  // Reported joints move at most this fast from their previous report
  // (0: no limit); a joint held back is reported with its confidence
  // scaled by the share of the move it made. Off by default: on the
  // skeleton benchmark 12 m/s (the fastest true joint of its clips is
  // 10.8 m/s) leaves the error as it was and caps the largest jump by
  // construction, so it hides jumps rather than mending them (docs/pose.md).
  float max_joint_speed_m_s = 0;
  // Reported joints go their confidence's share of the way from their
  // previous report (moved with the person) to the fit; the track keeps
  // the fit.
  bool hold_unconfident = true;
  // The person's own body (issue 15 item 3): on each of the person's first
  // body_frames frames whose joints are all confidently placed, the fit is
  // followed by a body fit with the bone lengths free
  // (RefineOptions::fit_body); once body_min_frames such frames are in, the
  // person's bones are the per-bone median of the fitted lengths, and (with
  // body_height) the standing height is the one those bones imply (legs,
  // spine and head against the codebook's proportions) instead of the hull
  // top's percentile, so someone seated from the start is not modelled
  // short. Each fit starts from the current body, so the estimate keeps
  // moving towards what the voxels show. Off by default (body_frames = 0:
  // the codebook's proportions times the hull's standing height): on the
  // generalization benchmark the fitted bones come out a median 7 % long
  // (the carved hull is wider and longer than the body) and the error rises
  // (ring8 mean 63.4 -> 68.8 mm), while on the real uu-infomcv recording,
  // whose person is seated throughout, it helps (median 189 -> 169 mm from
  // the triangulated keypoints); docs/pose.md "The person's body from the fits".
  int body_frames = 0;
  int body_min_frames = 5;
  bool body_height = true;
  Status Check() const;
};

struct PoseTimings {
  double feature_ms = 0, retrieval_ms = 0, decoding_ms = 0, refinement_ms = 0;
};

struct PersonPose {
  int track = 0;
  int64_t frame = 0;
  int64_t timestamp_us = 0;
  JointPositions joints{};                     // world, metres
  std::array<float, kNumJoints> confidence{};  // 0..1
  JointPositions decoded{};                    // the codebook pose before refinement
  int entry = -1;                              // codebook entry decoded
  float bc = 0;                                // its Bhattacharyya coefficient
  float heading_rad = 0;                       // facing, counter-clockwise from +x
  float height_m = 0;                          // standing height used
  int keypoint_views = 0;                      // hybrid mode: views whose detection was the person's
  PoseTimings timings;
};

class PoseEstimator {
 public:
  PoseEstimator(const Codebook* codebook, const Volume& volume, const PoseOptions& options);
  ~PoseEstimator();

  // Frames in order, with the labeler's output for the same hull. Appends one
  // pose per person whose pose became final (lag 0: every person of this frame).
  // `detections` (hybrid mode; needs SetCameras): the frame set's 2D
  // detections per camera, which go to the people they fall on
  // (AssignDetections) and join their fits as keypoint rays; INVALID_ARGUMENT
  // for detections CheckDetections refuses (nothing of the frame is used then).
  Status Estimate(const Hull& hull, const LabeledFrame& labels, int64_t timestamp_us,
                  std::vector<PersonPose>* out,
                  const std::vector<std::vector<Detection2D>>* detections = nullptr);

  const PoseOptions& options() const { return options_; }
  // The rig's cameras, for the fit's silhouette term
  // (RefineOptions::silhouette_weight); none: no silhouette term.
  void SetCameras(std::vector<Camera> cameras) { cameras_ = std::move(cameras); }

  // What each person's skeleton carries from frame to frame (standing-height
  // history, measured bone lengths, trunk thickness, the last pose, and with
  // lag 0 the decoder's newest layer), for a session checkpoint. With a lag
  // the decoder starts afresh after RestoreState, so the poses of the frames
  // it had not decided yet are not produced.
  std::string SaveState() const;
  // DATA_LOSS when the bytes are not a state this build wrote; unchanged then.
  Status RestoreState(std::string_view state);

 private:
  struct Person;
  const Codebook* cb_;
  Volume volume_;
  PoseOptions options_;
  std::vector<Camera> cameras_;
  std::map<int, std::unique_ptr<Person>> people_;
};

// Codebook entry `c` placed in the world: turned by its shift, scaled to
// `height_m`, standing on the vertical axis `axis`.
JointPositions PlaceEntry(const Codebook& cb, const PoseCandidate& c, float height_m,
                          const Eigen::Vector2f& axis, float floor_z_m);

// hold_unconfident: each of r's joints goes its confidence's share of the
// way from its previous report `reported`, moved by `moved` (the person's
// move since), to the fit in r.
void HoldUnconfidentJoints(const JointPositions& reported, const Eigen::Vector3f& moved,
                           PersonPose* r);

// What the estimator reports of a fit `r` a time `dt` after the report
// `previous`: options.max_joint_speed_m_s applied to r's joints and
// confidences (nothing changes when it is 0).
void HoldBackJoints(const JointPositions& previous, float dt, const PoseOptions& options,
                    PersonPose* r);

// The top of the person's head in one frame (world z, metres): the hull's
// top `hull_top_z`, lowered to head_crown_m above the highest horizontal
// slice of `voxels` (centres, voxel size `voxel`) that holds a 4-connected
// blob of at least head_area_m2; `hull_top_z` when no slice does or
// head_area_m2 is 0.
float HeadTopZ(std::span<const Eigen::Vector3f> voxels, float voxel, float hull_top_z,
               const PoseOptions& options);

}  // namespace voxcap
