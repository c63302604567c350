#include "pipeline/geometry/camera.h"

#include <cmath>

namespace voxcap {

Eigen::Matrix3d Camera::K() const {
  Eigen::Matrix3d k;
  k << fx, skew, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

void Camera::SetK(const Eigen::Matrix3d& k) {
  fx = k(0, 0);
  skew = k(0, 1);
  cx = k(0, 2);
  fy = k(1, 1);
  cy = k(1, 2);
}

Eigen::Vector2d Camera::Distort(const Eigen::Vector2d& n) const {
  const double x = n.x(), y = n.y();
  const double k1 = dist[0], k2 = dist[1], p1 = dist[2], p2 = dist[3], k3 = dist[4];
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
          y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

Eigen::Vector2d Camera::Undistort(const Eigen::Vector2d& d) const {
  const double k1 = dist[0], k2 = dist[1], p1 = dist[2], p2 = dist[3], k3 = dist[4];
  if (k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0) return d;
  // Newton on Distort(x) = d. OpenCV iterates a fixed point a fixed number of
  // times; Newton reaches machine precision in a few steps and is what the
  // renderer needs to cast exact rays through distorted pixels.
  Eigen::Vector2d x = d;
  Eigen::Vector2d f = Distort(x) - d;
  for (int it = 0; it < 50 && f.squaredNorm() > 1e-30; ++it) {
    const double r2 = x.squaredNorm();
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double dr = k1 + r2 * (2 * k2 + 3 * k3 * r2);
    Eigen::Matrix2d j;
    j(0, 0) = radial + 2 * x.x() * x.x() * dr + 2 * p1 * x.y() + 6 * p2 * x.x();
    j(0, 1) = 2 * x.x() * x.y() * dr + 2 * p1 * x.x() + 2 * p2 * x.y();
    j(1, 0) = j(0, 1);
    j(1, 1) = radial + 2 * x.y() * x.y() * dr + 6 * p1 * x.y() + 2 * p2 * x.x();
    const double det = j.determinant();
    if (!(std::abs(det) > 1e-12)) break;
    Eigen::Vector2d step = j.inverse() * f;
    // Backtracking keeps Newton from jumping past the fold of strong barrel
    // distortion, where the full step would land on the wrong branch.
    double scale = 1.0;
    Eigen::Vector2d next = x - step;
    Eigen::Vector2d f_next = Distort(next) - d;
    while (f_next.squaredNorm() >= f.squaredNorm() && scale > 1e-4) {
      scale *= 0.5;
      next = x - scale * step;
      f_next = Distort(next) - d;
    }
    if (f_next.squaredNorm() >= f.squaredNorm()) break;
    x = next;
    f = f_next;
  }
  return x;
}

Eigen::Vector2d Camera::NormalizedToPixel(const Eigen::Vector2d& n) const {
  return {fx * n.x() + skew * n.y() + cx, fy * n.y() + cy};
}

Eigen::Vector2d Camera::PixelToNormalized(const Eigen::Vector2d& px) const {
  const double y = (px.y() - cy) / fy;
  return {(px.x() - cx - skew * y) / fx, y};
}

bool Camera::ProjectCam(const Eigen::Vector3d& p, Eigen::Vector2d* pixel) const {
  if (!(p.z() > 0)) return false;
  *pixel = NormalizedToPixel(Distort(p.head<2>() / p.z()));
  return true;
}

double Camera::FoldRadius2() const {
  const double k1 = dist[0], k2 = dist[1], k3 = dist[4];
  double prev = 0;
  for (double r = 0.005; r <= 4.0; r += 0.005) {
    const double r2 = r * r;
    const double f = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3)));
    if (f <= prev) return (r - 0.005) * (r - 0.005);
    prev = f;
  }
  return 16.0;
}

Eigen::Vector3d Camera::CenterWorld() const { return cam_from_world.inverse().translation(); }

Eigen::Vector3d Camera::RayWorld(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d n = Undistort(PixelToNormalized(pixel));
  return (cam_from_world.linear().transpose() * Eigen::Vector3d(n.x(), n.y(), 1)).normalized();
}

Status Camera::Check() const {
  auto finite = [](double v) { return std::isfinite(v); };
  if (width <= 0 || height <= 0 || width > kMaxCameraSide || height > kMaxCameraSide) {
    return InvalidArgumentError("image_width/image_height: image size must be 1 to " +
                                std::to_string(kMaxCameraSide) + " pixels a side, got " +
                                std::to_string(width) + "x" + std::to_string(height));
  }
  if (!finite(fx) || !finite(fy) || !finite(cx) || !finite(cy) || !finite(skew)) {
    return InvalidArgumentError("camera_matrix: contains NaN or infinity");
  }
  if (fx <= 0 || fy <= 0) {
    return InvalidArgumentError("camera_matrix: focal length must be positive (fx=" +
                                std::to_string(fx) + ", fy=" + std::to_string(fy) + ")");
  }
  for (double d : dist) {
    if (!finite(d)) return InvalidArgumentError("distortion_coefficients: contains NaN or infinity");
  }
  const Eigen::Matrix3d r = cam_from_world.linear();
  const Eigen::Vector3d t = cam_from_world.translation();
  if (!r.allFinite()) return InvalidArgumentError("rotation: contains NaN or infinity");
  if (!t.allFinite()) return InvalidArgumentError("translation: contains NaN or infinity");
  const double ortho_err = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (ortho_err > 1e-6) {
    return InvalidArgumentError("rotation: not orthonormal (max |R^T R - I| = " +
                                std::to_string(ortho_err) + ")");
  }
  if (r.determinant() < 0) {
    return InvalidArgumentError("rotation: determinant is -1 (a reflection, not a rotation)");
  }
  return OkStatus();
}

}  // namespace voxcap
