// Tests and benchmarks only: people's COCO keypoints in 3D.
#pragma once

#include <algorithm>
#include <array>
#include <map>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "pipeline/geometry/camera.h"
#include "pipeline/keypoints/associate.h"

namespace voxcap {

using Person3D = std::array<Eigen::Vector3d, kCocoKeypoints>;

// A standing person's COCO keypoints facing +x, turned by `yaw` and placed at `at`.
inline Person3D Standing(const Eigen::Vector2d& at, double yaw) {
  // x forward, y left, z up (m).
  const double k[kCocoKeypoints][3] = {
      {0.10, 0.00, 1.62},  {0.08, 0.03, 1.66},  {0.08, -0.03, 1.66}, {0.02, 0.07, 1.64},
      {0.02, -0.07, 1.64}, {0.00, 0.19, 1.44},  {0.00, -0.19, 1.44}, {0.02, 0.24, 1.15},
      {0.02, -0.24, 1.15}, {0.12, 0.22, 0.90},  {0.12, -0.22, 0.90}, {0.00, 0.10, 0.95},
      {0.00, -0.10, 0.95}, {0.05, 0.11, 0.50},  {0.05, -0.11, 0.50}, {0.00, 0.12, 0.08},
      {0.00, -0.12, 0.08}};
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  Person3D p;
  for (int i = 0; i < kCocoKeypoints; ++i)
    p[i] = r * Eigen::Vector3d(k[i][0], k[i][1], k[i][2]) + Eigen::Vector3d(at.x(), at.y(), 0);
  return p;
}

// What a 2D detector would give for `people` in `cams`: each view's
// detections in shuffled order, pixel noise, a share `miss` of keypoints
// not detected, and (`false_detection`) a person seen in view 1's wallpaper.
struct Scene {
  std::vector<std::vector<Detection2D>> views;
  std::map<std::pair<int, int>, int> owner;  // (view, detection) -> person; -1 a false detection
};

inline Scene Detect(const std::vector<Camera>& cams, const std::vector<Person3D>& people, double noise_px,
             double miss, bool false_detection, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, noise_px);
  std::uniform_real_distribution<double> u(0, 1);
  Scene s;
  s.views.resize(cams.size());
  for (size_t v = 0; v < cams.size(); ++v) {
    std::vector<int> order(people.size());
    for (size_t h = 0; h < people.size(); ++h) order[h] = static_cast<int>(h);
    std::shuffle(order.begin(), order.end(), rng);
    for (int h : order) {
      Detection2D d;
      for (int k = 0; k < kCocoKeypoints; ++k) {
        Eigen::Vector2d px;
        if (!cams[v].Project(people[static_cast<size_t>(h)][k], &px) || u(rng) < miss) continue;
        d[k] = {px.x() + n(rng), px.y() + n(rng), static_cast<float>(0.5 + 0.5 * u(rng))};
      }
      s.owner[{static_cast<int>(v), static_cast<int>(s.views[v].size())}] = h;
      s.views[v].push_back(d);
    }
    if (false_detection && v == 1) {  // a person the detector saw in the wallpaper
      Detection2D d;
      for (Keypoint2D& k : d) k = {300 + 400 * u(rng), 100 + 500 * u(rng), 0.6f};
      s.owner[{1, static_cast<int>(s.views[v].size())}] = -1;
      s.views[v].push_back(d);
    }
  }
  return s;
}

}  // namespace voxcap
