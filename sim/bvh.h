// BVH motion files: parser and forward kinematics in the file's own units and
// axes. Conversion to metres, Z-up and the voxcap joint set is in mocap.h.
//
//   StatusOr<BvhMotion> bvh = ReadBvh("walk.bvh");
//   std::vector<Eigen::Vector3d> pos;
//   bvh->ForwardKinematics(0, &pos);  // one position per joint (end sites included)
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"

namespace voxcap {

enum class BvhChannel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

struct BvhJoint {
  std::string name;  // end sites are named "<parent>_end"
  int parent = -1;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  std::vector<BvhChannel> channels;
  int first_channel = 0;  // index of channels[0] in a frame's values
  bool end_site = false;
};

struct BvhMotion {
  std::vector<BvhJoint> joints;  // parents come before children
  int num_channels = 0;
  int num_frames = 0;
  double frame_time = 0;      // seconds
  std::vector<double> values;  // num_frames x num_channels, row-major

  int FindJoint(const std::string& name) const;  // -1 when absent
  // Global position of every joint at `frame`. A joint with position channels
  // takes its translation from them (replacing OFFSET), as the Bandai files need.
  void ForwardKinematics(int frame, std::vector<Eigen::Vector3d>* positions) const;
};

// `name` is used in error messages ("walk.bvh:12: expected '{'").
StatusOr<BvhMotion> ParseBvh(const std::string& text, const std::string& name);
StatusOr<BvhMotion> ReadBvh(const std::string& path);

}  // namespace voxcap
