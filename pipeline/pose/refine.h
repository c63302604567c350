// Articulated refinement (Feldmann et al. §ICP): the skeleton's root position and
// bone directions (ball joints; bone lengths are the person's, held fixed)
// fitted to the person's voxels with Ceres Levenberg-Marquardt, starting from
// the decoded codebook pose and from the previous frame's pose moved with the
// person (RefineOptions::track_hypothesis); the better fit is kept.
//
// The body is a set of capsules hung on the joints (trunk, head, limbs, hands,
// feet; radii scale with height). Residuals, each robust (c * asinh(r / c)):
//  - coverage: every surface voxel of the person must lie inside some capsule
//    (distance beyond the nearest capsule's surface; ICP: voxels are assigned
//    to capsules, re-assigned between rounds);
//  - support: points along every bone must lie inside the hull (trilinear
//    distance field of the person's voxels);
//  - silhouette (with the rig's cameras, RefineOptions::silhouette_weight):
//    every ray through the outline of the person's projection in a view
//    must pass through some capsule (pipeline/pose/silhouette.h; ICP like
//    the coverage);
//  - keypoints (hybrid mode, RefineOptions::keypoint_weight): every 2D
//    keypoint of the person a detector found in a view is a ray from the
//    camera; its joint must lie on it (the joint's distance from the ray,
//    Huber-robust, weighted by the keypoint's confidence);
//  - prior: joints stay near the fit's start (weak);
//  - smoothness: joints stay near the previous frame's refined pose;
//  - joint limits: knees do not hyperextend.
//
//   PoseRefiner refiner({});
//   RefineResult r;
//   refiner.Refine(voxels, voxel_size, model, decoded, previous, &r);
#pragma once

#include <array>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "core/joints.h"
#include "pipeline/geometry/camera.h"
#include "core/status.h"

namespace voxcap {

using JointPositions = std::array<Eigen::Vector3f, kNumJoints>;

// A 2D keypoint of the person in one view, as the ray from the camera
// centre through its (undistorted) pixel: hybrid mode's residuals
// (pipeline/pose/keypoint_rays.h).
struct JointRay {
  int joint = 0;  // voxcap joint
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();     // camera centre, world
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ(); // unit
  float confidence = 0;                                 // the detector's, 0..1
  int view = 0;
};

// The person's skeleton: bone lengths (joint to parent) and standing height.
struct BodyModel {
  float height_m = 1.75f;
  std::array<float, kNumJoints> bone_m{};  // bone_m[j] = |joint j - parent(j)|; [0] unused
  float trunk_scale = 1.0f;  // trunk capsule radii against an average build
  // Bone lengths of `joints`, with the height.
  static BodyModel FromJoints(const JointPositions& joints, float height_m);
};

struct RefineOptions {
  int max_voxels = 500;       // surface voxels used (evenly subsampled)
  int icp_rounds = 2;         // assignment rounds
  int iterations = 6;         // LM iterations per round
  double function_tolerance = 1e-4;  // stop a round when the cost changes less (relative);
                                     // 1e-3 is 11 % faster but let an ankle jump 0.38 m on uu-infomcv
  float robust_scale_m = 0.04f;
  float coverage_weight = 1.0f;
  float support_weight = 1.5f;
  float prior_weight = 0.15f;
  float smooth_weight = 0.35f;  // per frame at 30 fps; scaled by the frame interval
  float limit_weight = 4.0f;
  bool recombine_limbs = true;
  float recombine_support_voxels = 3.0f;  // voxels of coverage one voxel of unsupported bone costs
  // Voxels of coverage one voxel of limb movement beyond limb_speed costs.
  float recombine_temporal_voxels = 1.0f;
  float limb_speed_m_s = 4.0f;
  float first_frame_allowance_m = 0.25f;  // without a previous frame: from the decoded limb
  // With a predicted pose (the previous frame's, moved with the person):
  // the pose is fitted twice, from the decoded pose and from the predicted
  // one (each after limb recombination, each fit's prior holding to its
  // start), and the fit that explains the voxels better is kept, so the
  // skeleton can leave the codebook where the voxels say so (papers/001,
  // 002). Up to twice the fitting time. On by default: on the
  // generalization benchmark it cuts the 8-camera mean error by about a
  // sixth (docs/pose.md); alone it let a joint of the real uu-infomcv
  // recording jump 0.36 m between two frames, which
  // PoseOptions::hold_unconfident (on by default) holds to 0.24 m.
  bool track_hypothesis = true;
  // The second fit is skipped when the first ended with every joint within
  // this many voxels of the prediction (0: always both).
  float same_basin_voxels = 2.0f;
  // Confidence falls with the distance d between the two fits' joint:
  // times exp(-(d / scale)^2); the scale is PCK's "wrong", 100 mm (0: off).
  float disagreement_scale_m = 0.1f;
  // The body fit (papers/001, 002: the person's own skeleton): after the
  // frame's fit, a second fit of the same pose with the bone lengths free
  // (left and right sharing one length per bone; spine, head, shoulder and
  // hip widths, upper arms, forearms, thighs, shins), each between
  // body_min_factor and body_max_factor times the model's, held weakly to
  // the model's (body_prior_weight, a residual in metres of bone length).
  // Only on frames where every joint's confidence is at least
  // body_min_confidence (a limb the hull does not show says nothing about
  // its length). PoseEstimator turns it on for a person's first frames.
  bool fit_body = false;
  float body_min_confidence = 0.5f;
  float body_prior_weight = 0.1f;
  float body_pose_prior_weight = 0.0f;  // prior_weight in the body fit
  // A straight limb shows its length, not where its knee or elbow is: the
  // two bones' factors are held together this firmly (as a length in metres).
  float body_split_weight = 4.0f;
  int body_iterations = 12;
  float body_min_factor = 0.7f, body_max_factor = 1.45f;
  // The silhouettes (papers/001, 002), when Refine is given the cameras:
  // silhouette_rays rays per view (at most silhouette_max_rays in all, so a
  // rig of many cameras does not multiply the fit's cost) through the
  // outline of the person's voxels' projection, each a coverage residual
  // (the ray's distance from its nearest capsule beyond the capsule's
  // surface) of this weight; 0: off. Off by default: on the generalization
  // benchmark weight 1 lowers the mean error on three of its four rigs
  // (ring8 63.9 -> 63.2, ring4 82.2 -> 79.5 mm; ceiling8 62.6 -> 64.2) and
  // the wrists' median on all four (ring8 72 -> 57 mm), but on the real
  // uu-infomcv recording, whose hull holds the chair, it lets a wrist jump
  // 0.46 m between frames (0.18 m without) and leaves the distance to the
  // triangulated keypoints as it was (189 -> 190 mm); and it costs about
  // 1.9 ms per person (pose_bench PersonTotal 6.4 -> 8.3 ms). docs/pose.md
  // "The silhouettes in the fit". Weight 1 and 48 rays were chosen on the
  // unit test and the ring6_hd rig, before the other rigs were run.
  float silhouette_weight = 0.0f;
  int silhouette_rays = 48;
  int silhouette_max_rays = 384;
  // A ray counts as covered this many voxels beyond a capsule's surface:
  // the outline of a voxel projection is known to about half a voxel.
  float silhouette_slack_voxels = 0.5f;
  // Hybrid mode (Refine given keypoint rays): each ray's joint-to-ray
  // distance (m) is a residual, Huber-robust beyond keypoint_scale_m,
  // weighted by keypoint_weight^2 times the keypoint's confidence (0: the
  // rays are ignored). And the choice between the two fits' results
  // (track_hypothesis) counts each ray's distance, in voxels, capped at
  // keypoint_cap_m, times keypoint_weight and the confidence, against the
  // voxels a fit explains. A ray's joint lies within a few centimetres of
  // it when the detector is right (3 px at 4 m is about 2 cm); the scale
  // is where a keypoint stops being believed linearly.
  float keypoint_weight = 2.0f;
  float keypoint_scale_m = 0.05f;
  float keypoint_cap_m = 0.3f;
  // The start from the keypoints takes the joints whose rays pass within
  // this far (RMS) of their least-squares point (RayPoints).
  float keypoint_start_rms_m = 0.05f;
  Status Check() const;
};

struct RefineResult {
  JointPositions joints{};
  // 0..1: the share of the joint's bone inside the hull, times the two
  // fits' agreement on the joint (RefineOptions::disagreement_scale_m); in
  // hybrid mode at least the mean confidence of the keypoints placing it,
  // when two or more rays pass within 2 keypoint_scale_m of it.
  std::array<float, kNumJoints> confidence{};
  double initial_cost = 0, final_cost = 0;
  int iterations = 0;
  int limbs_replaced = 0;  // by recombination
  bool started_from_prediction = false;  // track_hypothesis kept the fit from the prediction
  // Median distance of the surface voxels nearest the trunk beyond its
  // capsules (m): how much thicker the person's trunk looks than the model's.
  float trunk_excess_m = 0;
  // RefineOptions::fit_body, on a frame confident enough: the fitted bone
  // lengths ([0] unused).
  bool body_fitted = false;
  std::array<float, kNumJoints> body_bone_m{};
};

class PoseRefiner {
 public:
  explicit PoseRefiner(const RefineOptions& options) : o_(options) {}
  // `voxels`: the person's voxel centres (m). `alternatives`: other
  // candidate poses (the decoder's runners-up, the previous frame): before
  // fitting, each limb of `init` is replaced by the alternative's limb that
  // best explains the voxels the trunk leaves unexplained (limb
  // recombination; a global step the local fit cannot take). `previous` may
  // be null; `dt_s` is the time since it. `cameras`: the rig's, for the
  // silhouette residuals (none: no silhouette term). `keypoints`: the
  // person's keypoint rays (hybrid mode; none: voxels alone).
  Status Refine(std::span<const Eigen::Vector3f> voxels, float voxel_size_m,
                const BodyModel& model, const JointPositions& init,
                std::span<const JointPositions> alternatives, const JointPositions* previous,
                float dt_s, RefineResult* out, const JointPositions* predicted = nullptr,
                std::span<const Camera> cameras = {},
                std::span<const JointRay> keypoints = {}) const;

 private:
  RefineOptions o_;
};

}  // namespace voxcap
