// The voxcap joint set: the 17 body joints a voxel hull can resolve, used by the
// whole project (studio ground truth, pose estimation, storage, API), with
// mappings to the 14-joint Shelf/Campus set and to COCO-17 (docs/skeleton.md).
//
//   for (int j = 0; j < kNumJoints; ++j) std::cout << JointName(j);
#pragma once

#include <array>
#include <string_view>

namespace voxcap {

enum Joint : int {
  kPelvis = 0,
  kChest,
  kNeck,
  kHead,
  kHeadTop,
  kLShoulder,
  kRShoulder,
  kLElbow,
  kRElbow,
  kLWrist,
  kRWrist,
  kLHip,
  kRHip,
  kLKnee,
  kRKnee,
  kLAnkle,
  kRAnkle,
  kNumJoints
};

std::string_view JointName(int joint);
// Parent in the kinematic tree; -1 for the pelvis (root) and for ids outside the set.
int JointParent(int joint);
// The mirror joint (left <-> right); itself for midline joints and ids outside the set.
int JointMirror(int joint);

// Shelf/Campus order: R ankle, R knee, R hip, L hip, L knee, L ankle, R wrist,
// R elbow, R shoulder, L shoulder, L elbow, L wrist, bottom head (= neck), top head.
inline constexpr std::array<int, 14> kShelfFromVoxcap = {
    kRAnkle, kRKnee, kRHip,   kLHip,   kLKnee,  kLAnkle, kRWrist,
    kRElbow, kRShoulder, kLShoulder, kLElbow, kLWrist, kNeck, kHeadTop};

// COCO-17 order. The five face keypoints (nose, eyes, ears) are not resolvable
// from voxels; they map to the head centre and are flagged approximate.
inline constexpr std::array<int, 17> kCocoFromVoxcap = {
    kHead,      kHead,      kHead,   kHead,   kHead,  kLShoulder, kRShoulder, kLElbow, kRElbow,
    kLWrist,    kRWrist,    kLHip,   kRHip,   kLKnee, kRKnee,     kLAnkle,    kRAnkle};
inline constexpr int kCocoApproximateCount = 5;  // COCO indices 0..4

}  // namespace voxcap
