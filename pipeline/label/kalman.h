// The constant-velocity Kalman filter on a person's floor position
// (Gammeter et al.), shared by the volume labeler and the keypoint path's
// tracker, so both gate a person the same way.
//
//   KalmanCv kf;
//   kf.Init(floor, sigma);
//   kf.Predict(dt, accel_sigma);
//   if (kf.Distance2(z, sigma) <= gate_chi2) kf.Update(z, sigma);
#pragma once

#include <Eigen/Dense>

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

}  // namespace voxcap
