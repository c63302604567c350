#include "core/joints.h"

namespace voxcap {
namespace {

constexpr std::array<std::string_view, kNumJoints> kNames = {
    "pelvis",  "chest",   "neck",  "head",  "head_top", "l_shoulder", "r_shoulder",
    "l_elbow", "r_elbow", "l_wrist", "r_wrist", "l_hip", "r_hip", "l_knee", "r_knee",
    "l_ankle", "r_ankle"};
constexpr std::array<int, kNumJoints> kParents = {
    -1, kPelvis, kChest, kNeck, kHead, kNeck, kNeck, kLShoulder, kRShoulder, kLElbow, kRElbow,
    kPelvis, kPelvis, kLHip, kRHip, kLKnee, kRKnee};
constexpr std::array<int, kNumJoints> kMirror = {
    kPelvis, kChest, kNeck, kHead, kHeadTop, kRShoulder, kLShoulder, kRElbow, kLElbow, kRWrist,
    kLWrist, kRHip, kLHip, kRKnee, kLKnee, kRAnkle, kLAnkle};

}  // namespace

std::string_view JointName(int joint) {
  return joint >= 0 && joint < kNumJoints ? kNames[joint] : std::string_view("?");
}
int JointParent(int joint) { return joint >= 0 && joint < kNumJoints ? kParents[joint] : -1; }
int JointMirror(int joint) { return joint >= 0 && joint < kNumJoints ? kMirror[joint] : joint; }

}  // namespace voxcap
