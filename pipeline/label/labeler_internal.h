// The labeler's internal state, shared by labeler.cc (labeling) and
// labeler_state.cc (checkpoints); internal to voxcap_label.
#pragma once

#include <cstdint>
#include <set>
#include <utility>
#include <vector>

#include <Eigen/Dense>

#include "pipeline/label/components.h"
#include "pipeline/label/labeler.h"

namespace voxcap {

// Constant-velocity Kalman filter on the floor position (Gammeter et al.).
struct KalmanCv {
  Eigen::Vector4d s = Eigen::Vector4d::Zero();  // x, y, vx, vy
  Eigen::Matrix4d p = Eigen::Matrix4d::Identity();

  void Init(const Eigen::Vector2d& z, double pos_sigma) {
    s << z.x(), z.y(), 0, 0;
    p = Eigen::Matrix4d::Zero();
    p(0, 0) = p(1, 1) = pos_sigma * pos_sigma;
    p(2, 2) = p(3, 3) = 1.0;  // (1 m/s)^2: a person's speed is not known at first
  }
  void Predict(double dt, double accel_sigma) {
    Eigen::Matrix4d f = Eigen::Matrix4d::Identity();
    f(0, 2) = f(1, 3) = dt;
    const double q = accel_sigma * accel_sigma;
    Eigen::Matrix4d qm = Eigen::Matrix4d::Zero();
    qm(0, 0) = qm(1, 1) = q * dt * dt * dt * dt / 4;
    qm(0, 2) = qm(2, 0) = qm(1, 3) = qm(3, 1) = q * dt * dt * dt / 2;
    qm(2, 2) = qm(3, 3) = q * dt * dt;
    s = f * s;
    p = f * p * f.transpose() + qm;
  }
  // Squared Mahalanobis distance of a measurement from the prediction.
  double Distance2(const Eigen::Vector2d& z, double pos_sigma) const {
    const Eigen::Vector2d y = z - s.head<2>();
    const Eigen::Matrix2d sm = p.topLeftCorner<2, 2>() + pos_sigma * pos_sigma * Eigen::Matrix2d::Identity();
    return y.dot(sm.ldlt().solve(y));
  }
  void Update(const Eigen::Vector2d& z, double pos_sigma) {
    const Eigen::Vector2d y = z - s.head<2>();
    const Eigen::Matrix2d sm = p.topLeftCorner<2, 2>() + pos_sigma * pos_sigma * Eigen::Matrix2d::Identity();
    const Eigen::Matrix<double, 4, 2> k = p.leftCols<2>() * sm.inverse();
    s += k * y;
    p = (Eigen::Matrix4d::Identity() - k * (Eigen::Matrix<double, 2, 4>() << 1, 0, 0, 0, 0, 1, 0, 0).finished()) * p;
  }
};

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
