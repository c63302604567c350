// The labeler's internal state, shared by labeler.cc (labeling) and
// labeler_state.cc (checkpoints); internal to voxcap_label.
#pragma once

#include <cstdint>
#include <set>
#include <utility>
#include <vector>

#include <Eigen/Dense>

#include "pipeline/label/components.h"
#include "pipeline/label/kalman.h"
#include "pipeline/label/labeler.h"

namespace voxcap {

struct VolumeLabeler::Track {
  int label = 0;        // internal label (voxel grid value)
  int id = 0;           // public id once confirmed
  int consecutive = 0;  // frames in a row at or above the minimum volume
  int missing = 0;      // frames in a row below it
  int64_t first_seen = 0, last_seen = 0;
  KalmanCv kf;
  // This frame's statistics.
  int voxels = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Vector3i lo, hi;
};

struct LabelerNode {  // a breadth-first frontier entry: voxel index and its coordinates
  uint32_t v;
  uint16_t x, y, z;
};

constexpr int32_t kUnlabeledClass = 0x7fffffff;


struct VolumeLabeler::Workspace {
  // Dense label of a voxel (0 = none), 16 bits (labels are recycled): half
  // the memory of 32 per session (2.5 MB at 30 mm); no speed change measured.
  std::vector<uint16_t> grid;
  std::vector<uint64_t> domain;         // occupied at t - 1 or t
  std::vector<uint64_t> prev_occupancy;
  std::vector<uint32_t> prev_voxels;
  std::vector<int32_t> prev_labels;
  std::vector<Eigen::Matrix<uint16_t, 3, 1>> coord, prev_coord;  // voxel coordinates
  std::vector<int32_t> lab, cls;
  std::vector<Track*> by_label;
  Components parts;
  std::vector<LabelerNode> frontier, next;
  std::vector<uint32_t> touched;
  std::vector<int32_t> scratch;
  std::set<std::pair<int, int>> contacts;  // public ids, first < second
};

}  // namespace voxcap
