// Tests only. TestRing: `n` cameras on a 4 m circle 2.5 m up, looking at (0, 0, 1),
// 1280x720 with strong barrel distortion (k1 = -0.28).
#pragma once

#include <cmath>
#include <numbers>
#include <vector>

#include "pipeline/geometry/camera.h"

namespace voxcap {

// A camera of `width` x `height` pixels, focal length `f` pixels, the
// principal point in the middle, radial distortion k1 k2; at the origin.
inline Camera TestCamera(int width, int height, double f, double k1, double k2) {
  Camera c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = f;
  c.cx = width / 2.0;
  c.cy = height / 2.0;
  c.dist = {k1, k2, 0, 0, 0};
  return c;
}

inline std::vector<Camera> TestRing(int n) {
  std::vector<Camera> cams;
  for (int i = 0; i < n; ++i) {
    Camera c = TestCamera(1280, 720, 900, -0.28, 0.09);
    const double a = 2 * std::numbers::pi * i / n;
    const Eigen::Vector3d centre(4 * std::cos(a), 4 * std::sin(a), 2.5);
    const Eigen::Vector3d z = (Eigen::Vector3d(0, 0, 1) - centre).normalized();
    const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d r;
    r << x.transpose(), y.transpose(), z.transpose();
    c.cam_from_world.linear() = r;
    c.cam_from_world.translation() = -r * centre;
    cams.push_back(c);
  }
  return cams;
}

}  // namespace voxcap
