#include "pipeline/keypoints/skeleton.h"

#include <algorithm>

namespace voxcap {

namespace {
constexpr double kChestShare = 0.416, kNeckShare = 0.637, kHeadTopShare = 0.184;  // docs/skeleton.md
constexpr double kFaceDepthM = 0.07;  // face keypoints in front of the head joint
constexpr double kHeadAboveShouldersM = 0.25;  // where the head is looked for without a face
}  // namespace

bool VoxcapFromKeypoints(const KeypointPerson& p, VoxcapJoints* joints, std::array<float, kNumJoints>* conf) {
  conf->fill(0);
  for (Eigen::Vector3f& j : *joints) j.setZero();
  auto found = [&](int k) { return p.confidence[k] > 0; };
  auto at = [&](int k) { return p.joints[k]; };
  const bool hips = found(kCocoLHip) && found(kCocoRHip);
  const bool shoulders = found(kCocoLShoulder) && found(kCocoRShoulder);
  if (!hips && !shoulders) return false;
  constexpr std::array<std::pair<int, int>, 12> kDirect = {{
      {kLShoulder, kCocoLShoulder}, {kRShoulder, kCocoRShoulder}, {kLElbow, kCocoLElbow},
      {kRElbow, kCocoRElbow},       {kLWrist, kCocoLWrist},       {kRWrist, kCocoRWrist},
      {kLHip, kCocoLHip},           {kRHip, kCocoRHip},           {kLKnee, kCocoLKnee},
      {kRKnee, kCocoRKnee},         {kLAnkle, kCocoLAnkle},       {kRAnkle, kCocoRAnkle}}};
  std::array<Eigen::Vector3d, kNumJoints> j;
  for (Eigen::Vector3d& x : j) x.setZero();
  for (const auto& [v, c] : kDirect)
    if (found(c)) j[v] = at(c), (*conf)[v] = p.confidence[c];

  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d mid_shoulders = Eigen::Vector3d::Zero();
  if (shoulders) mid_shoulders = 0.5 * (at(kCocoLShoulder) + at(kCocoRShoulder));
  float pelvis_conf = 0;
  if (hips) {
    j[kPelvis] = 0.5 * (at(kCocoLHip) + at(kCocoRHip));
    pelvis_conf = std::min(p.confidence[kCocoLHip], p.confidence[kCocoRHip]);
  } else {
    j[kPelvis] = mid_shoulders - 0.5 * up;  // not placed: below the shoulders, confidence 0
  }
  (*conf)[kPelvis] = pelvis_conf;

  // The head: the ears' midpoint, else the face keypoints' mean moved back.
  float head_conf = 0;
  if (found(kCocoLEar) && found(kCocoREar)) {
    j[kHead] = 0.5 * (at(kCocoLEar) + at(kCocoREar));
    head_conf = std::min(p.confidence[kCocoLEar], p.confidence[kCocoREar]);
  } else {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int n = 0;
    float c = 1;
    for (int k = kCocoNose; k <= kCocoREar; ++k)
      if (found(k)) sum += at(k), ++n, c = std::min(c, p.confidence[k]);
    if (n > 0) {
      j[kHead] = sum / n;
      if (shoulders) {
        Eigen::Vector3d forward = (at(kCocoLShoulder) - at(kCocoRShoulder)).cross(up);
        forward.z() = 0;
        if (forward.norm() > 1e-6) j[kHead] -= kFaceDepthM * forward.normalized();
      }
      head_conf = c;
    } else {
      j[kHead] = (shoulders ? mid_shoulders : Eigen::Vector3d(j[kPelvis] + 0.5 * up)) + kHeadAboveShouldersM * up;
    }
  }
  (*conf)[kHead] = head_conf;

  // The trunk on a straight spine from the pelvis to the head.
  const Eigen::Vector3d spine = j[kHead] - j[kPelvis];
  j[kChest] = j[kPelvis] + kChestShare * spine;
  j[kNeck] = j[kPelvis] + kNeckShare * spine;
  j[kHeadTop] = j[kHead] + kHeadTopShare * spine;
  const float trunk_conf = std::min(pelvis_conf, head_conf);
  (*conf)[kChest] = (*conf)[kNeck] = (*conf)[kHeadTop] = trunk_conf;

  // Joints not found sit at their parent (finite, confidence 0).
  for (int v = 0; v < kNumJoints; ++v)
    if ((*conf)[v] <= 0 && v != kPelvis && v != kHead && v != kChest && v != kNeck && v != kHeadTop)
      j[v] = j[JointParent(v)];
  for (int v = 0; v < kNumJoints; ++v) (*joints)[v] = j[v].cast<float>();
  return true;
}

}  // namespace voxcap
