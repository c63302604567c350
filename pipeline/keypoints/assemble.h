// The keypoint path's second step (issue 16; papers/003 §3.3–3.4): the
// joint candidates of TriangulateJointCandidates assembled into people.
//
// A 2D detection is one person in one view, so every candidate is evidence
// that its source detections are one person. Detections are clustered by
// that evidence (agglomerative, strongest link first, the confidences of
// the candidates two detections share as the link), never two detections of
// one view in one person (papers/003's H: one joint of each kind per
// person). Each cluster's joints are then triangulated again from its own
// detections only, in the consensus of pipeline/geometry/triangulate.h, so a
// wrong candidate that mixed two people's keypoints is not kept, and a
// view whose detector swapped left and right is swapped back when that
// makes it agree. Then the paper's pre-assembly checks: the limb-symmetry
// term L (the shorter of two mirrored limbs at least `min_symmetry_ratio` of
// the longer; the joint the fewer views saw is dropped otherwise) and bone
// lengths a body can have; and where two people are close, the
// interpenetration term O (the deepest overlap of the two people's limb
// capsules) with the symmetry term decides between assigning a view's
// detections one way or swapped, for the sparse rigs (2 or 3 views) where
// the evidence alone can be near a tie.
//
//   std::vector<KeypointPerson> people;
//   VOXCAP_RETURN_IF_ERROR(AssemblePeople(rig.cameras, detections, candidates, {}, {}, &people));
#pragma once

#include <array>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"
#include "pipeline/geometry/camera.h"
#include "pipeline/keypoints/associate.h"

namespace voxcap {

struct AssemblyOptions {
  // Two detections are linked by the summed confidences of the candidates
  // they share; clusters merge while their link is at least this (about
  // three joints seen alike: one shared candidate can be two people's
  // joints that happen to lie on one epipolar line).
  double min_link = 1.5;
  // papers/003's tau_L: the shorter of two mirrored limbs (upper arm,
  // forearm, thigh, shin, shoulder-to-hip) over the longer.
  double min_symmetry_ratio = 0.55;
  // A limb between two adjacent keypoints outside this range (m) cannot be
  // a body's: its distal joint is dropped.
  double min_limb_m = 0.08, max_limb_m = 0.75;
  // Fewest of the 12 body keypoints (shoulders to ankles) for a person, and
  // fewest views whose detections it holds.
  int min_body_joints = 6;
  int min_views = 2;
  // Two people whose hips or shoulders are within this distance (m) are
  // close enough for the interpenetration check of their assignment.
  double contact_m = 1.2;
  // Capsule radii (m) of the interpenetration term: limbs and the trunk.
  double limb_radius_m = 0.05, trunk_radius_m = 0.12;
  Status Check() const;
};

struct KeypointPerson {
  std::array<Eigen::Vector3d, kCocoKeypoints> joints{};  // world, metres
  std::array<float, kCocoKeypoints> confidence{};  // mean of the agreeing keypoints; 0: not found
  std::array<int, kCocoKeypoints> views{};         // agreeing views per keypoint
  std::vector<JointSource> detections;  // the person's detection in each view it was seen in
  double rms_px = 0;                    // reprojection error over every agreeing keypoint
  int swapped_views = 0;  // views whose left and right were swapped back
  // papers/003's O: the deepest overlap (m) of this person's capsules with
  // another person's; 0 when they do not touch.
  double interpenetration_m = 0;
  int body_joints() const;  // of the 12 body keypoints, those found
};

// The candidates must come from TriangulateJointCandidates on the same
// cameras and views (and its options). INVALID_ARGUMENT for options out of
// range or a candidate whose source names no detection; `out` is then
// empty. People come in order of their detection in the lowest view.
Status AssemblePeople(const std::vector<Camera>& cameras,
                      const std::vector<std::vector<Detection2D>>& views,
                      const std::vector<JointCandidate>& candidates,
                      const AssociationOptions& association, const AssemblyOptions& options,
                      std::vector<KeypointPerson>* out);

// Where a person stands on the floor (x, y of the hips' midpoint, else the
// shoulders', else of any joint); false for a person without joints.
bool FloorPosition(const KeypointPerson& person, Eigen::Vector2d* floor);

// The deepest overlap (m) of two people's limb and trunk capsules (0 when
// they do not touch); missing joints leave their capsules out.
double Interpenetration(const KeypointPerson& a, const KeypointPerson& b, const AssemblyOptions& options);

}  // namespace voxcap
