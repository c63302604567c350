// A keypoint person on the voxcap joint set (docs/skeleton.md), so storage,
// the viewer and the exports take the keypoint path's skeletons as they are.
//
// Shoulders, elbows, wrists, hips, knees and ankles are COCO's own. The rest
// follow the skeleton's common convention on a straight spine, not a fit:
// pelvis = the hips' midpoint; head = the ears' midpoint (the ear canals lie
// at the height of the head joint of the CMU skeletons, ~12 cm below the
// crown); chest and neck at 0.416 and 0.637 of pelvis -> head, head_top
// 0.184 of that length beyond the head. Measured against the true trunk of
// the 54 held-out cmu-more clips (true pelvis and head in): neck 14 mm,
// chest 30 mm, head_top 13 mm (medians); a fit to the shipped clips did
// worse on them (26 / 47 mm).
//
// Without both ears the head comes from the face keypoints there are (their
// mean, 7 cm behind it, against the facing of the shoulders), else it is not
// placed. A joint that cannot be placed has confidence 0 and sits at its
// parent (or, for the pelvis, below the shoulders), so every position is
// finite; derived joints take the smallest confidence of what they came
// from.
//
//   JointPositions joints;
//   std::array<float, kNumJoints> confidence;
//   VoxcapFromKeypoints(person, &joints, &confidence);
#pragma once

#include <array>

#include <Eigen/Core>

#include "core/joints.h"
#include "pipeline/keypoints/assemble.h"

namespace voxcap {

using VoxcapJoints = std::array<Eigen::Vector3f, kNumJoints>;  // the same type as pose's JointPositions

// False (and every confidence 0) when the person has neither hips nor
// shoulders to stand on.
bool VoxcapFromKeypoints(const KeypointPerson& person, VoxcapJoints* joints,
                         std::array<float, kNumJoints>* confidence);

}  // namespace voxcap
