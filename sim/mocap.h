// Mocap clips in the studio's terms: any BVH skeleton of ../data/mocap mapped
// onto the voxcap joint set (plus toes and hand tips for the body model), in
// metres, Z up, floor at z = 0, with the clip's units and up axis detected.
//
//   StatusOr<MocapClip> clip = LoadMocapClip("data/mocap/cmu/131_01.bvh", {});
//   BodyPoints p = clip->Sample(1.25);  // 1.25 s into the clip
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/joints.h"
#include "core/status.h"
#include "sim/bvh.h"

namespace voxcap {

// Voxcap joints followed by the extra points the body model needs.
enum BodyPoint : int {
  kLToe = kNumJoints,
  kRToe,
  kLHandTip,
  kRHandTip,
  kNumBodyPoints
};
using BodyPoints = std::array<Eigen::Vector3d, kNumBodyPoints>;

struct MocapOptions {
  double unit_m = 0;  // metres per file unit; 0 = detect from the skeleton's height
  int up_axis = -1;   // 0/1/2 = X/Y/Z up in the file (sign detected); -1 = detect
  // One convention for every skeleton family (docs/skeleton.md): chest and
  // neck re-placed at fixed shares of the pelvis-to-head spine, the head
  // top at a fixed share of it beyond the head. Off: each family's joints
  // as its file places them.
  bool common_convention = true;
};

struct MocapClip {
  std::string name;
  double fps = 0;
  double unit_m = 0;  // what was used (detected or given)
  int up_axis = 0;    // file axis that became +Z
  int up_sign = 1;
  std::array<int, kNumBodyPoints> source_joint{};  // BVH joint per point; -1 = derived
  std::vector<BodyPoints> frames;                  // metres, Z up, floor at z = 0
  double height_m = 0;                             // standing height (95th pct of head top)

  double Duration() const { return frames.empty() ? 0 : (frames.size() - 1) / fps; }
  // Linear interpolation between frames; time is clamped to the clip.
  BodyPoints Sample(double t) const;
};

StatusOr<MocapClip> ClipFromBvh(const BvhMotion& bvh, const std::string& name,
                                const MocapOptions& options);
StatusOr<MocapClip> LoadMocapClip(const std::string& path, const MocapOptions& options);

// The skeleton family of a BVH file (the columns of docs/skeleton.md's
// family table), from its joint names: "cmu-mb", "cmu-3dsmax", "cmu-amc",
// "daz", "iclone", "bandai", "perfume", or "unknown".
std::string SkeletonFamily(const BvhMotion& bvh);

// Facing direction on the floor (unit, z = 0): perpendicular to the hip line.
Eigen::Vector3d FacingDirection(const BodyPoints& p);

}  // namespace voxcap
