// A calibrated camera: OpenCV's pinhole model with k1 k2 p1 p2 k3 distortion and
// the cam_from_world extrinsics. Projection and undistortion agree with
// cv::projectPoints / cv::undistortPoints (tested to 1e-6 px).
//
//   Camera cam = ...;
//   Eigen::Vector2d px;
//   if (cam.Project(world_point, &px) && cam.InImage(px)) { ... }
#pragma once

#include <array>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/status.h"

namespace voxcap {

// Largest image side a camera may declare (pixels).
constexpr int kMaxCameraSide = 16384;

struct Camera {
  std::string name;
  int width = 0;   // pixels
  int height = 0;  // pixels
  // Intrinsics: K = [fx skew cx; 0 fy cy; 0 0 1].
  double fx = 0, fy = 0, cx = 0, cy = 0, skew = 0;
  // k1 k2 p1 p2 k3, OpenCV order.
  std::array<double, 5> dist{};
  // Maps world points (metres, Z up) into the camera frame (x right, y down, z forward).
  Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();

  Eigen::Matrix3d K() const;
  void SetK(const Eigen::Matrix3d& k);

  // Lens distortion of a normalized image point (x/z, y/z).
  Eigen::Vector2d Distort(const Eigen::Vector2d& normalized) const;
  // Inverse of Distort by Newton iteration; converges to ~1e-14 inside the image.
  Eigen::Vector2d Undistort(const Eigen::Vector2d& distorted_normalized) const;

  Eigen::Vector2d NormalizedToPixel(const Eigen::Vector2d& distorted_normalized) const;
  Eigen::Vector2d PixelToNormalized(const Eigen::Vector2d& pixel) const;  // still distorted

  // Projects a point given in the camera frame. False when it is not in front (z <= 0).
  bool ProjectCam(const Eigen::Vector3d& p_cam, Eigen::Vector2d* pixel) const;
  bool Project(const Eigen::Vector3d& p_world, Eigen::Vector2d* pixel) const {
    return ProjectCam(cam_from_world * p_world, pixel);
  }
  // Pixel centre convention of OpenCV: pixel (i, j) covers [i-0.5, i+0.5).
  bool InImage(const Eigen::Vector2d& pixel) const {
    return pixel.x() >= -0.5 && pixel.y() >= -0.5 && pixel.x() < width - 0.5 &&
           pixel.y() < height - 0.5;
  }

  // Squared normalised radius where the radial distortion stops growing (the
  // "fold" of strong barrel distortion). Beyond it the model maps points far
  // outside the field of view back into the image; 16 when there is no fold
  // within r = 4. Cost: a short scan, so callers that project many points
  // compute it once.
  double FoldRadius2() const;
  // Project, but false beyond the fold (pass FoldRadius2() in).
  bool ProjectInView(const Eigen::Vector3d& p_world, double fold_radius2,
                     Eigen::Vector2d* pixel) const {
    const Eigen::Vector3d p = cam_from_world * p_world;
    if (!(p.z() > 0) || p.head<2>().squaredNorm() > fold_radius2 * p.z() * p.z()) return false;
    *pixel = NormalizedToPixel(Distort(p.head<2>() / p.z()));
    return InImage(*pixel);
  }

  Eigen::Vector3d CenterWorld() const;
  // Unit direction in world coordinates of the ray through a pixel (distortion removed).
  Eigen::Vector3d RayWorld(const Eigen::Vector2d& pixel) const;

  // Checks the values a calibration can get wrong; the message names the field.
  Status Check() const;
};

}  // namespace voxcap
