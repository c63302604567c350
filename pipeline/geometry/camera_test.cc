#include "pipeline/geometry/camera.h"

#include <random>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

namespace voxcap {
namespace {

Camera MakeCamera(std::mt19937& rng, bool distorted) {
  std::uniform_real_distribution<double> u(-1, 1);
  Camera c;
  c.width = 640;
  c.height = 480;
  c.fx = 500 + 50 * u(rng);
  c.fy = c.fx * (1 + 0.01 * u(rng));
  c.cx = 320 + 10 * u(rng);
  c.cy = 240 + 10 * u(rng);
  if (distorted) c.dist = {-0.3 + 0.05 * u(rng), 0.12 + 0.02 * u(rng), 1e-3 * u(rng),
                           1e-3 * u(rng), -0.02 + 0.01 * u(rng)};
  const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
  c.cam_from_world.linear() = Eigen::AngleAxisd(3 * u(rng), axis).toRotationMatrix();
  c.cam_from_world.translation() = Eigen::Vector3d(u(rng), u(rng), 4 + u(rng));
  return c;
}

cv::Mat CvK(const Camera& c) {
  return (cv::Mat_<double>(3, 3) << c.fx, c.skew, c.cx, 0, c.fy, c.cy, 0, 0, 1);
}
cv::Mat CvD(const Camera& c) {
  return (cv::Mat_<double>(1, 5) << c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]);
}

TEST(Camera, ProjectionMatchesOpenCvProjectPoints) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  double worst = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const Camera cam = MakeCamera(rng, /*distorted=*/trial % 4 != 0);
    std::vector<cv::Point3d> pts;
    std::vector<Eigen::Vector3d> world;
    while (pts.size() < 200) {
      // Points in front of the camera, inside a wide field of view.
      Eigen::Vector3d pc(u(rng) * 0.6, u(rng) * 0.45, 1.0);
      pc *= 1 + 4 * (u(rng) + 1);
      const Eigen::Vector3d pw = cam.cam_from_world.inverse() * pc;
      world.push_back(pw);
      pts.emplace_back(pw.x(), pw.y(), pw.z());
    }
    cv::Mat rmat(3, 3, CV_64F), rvec, tvec(3, 1, CV_64F);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) rmat.at<double>(i, j) = cam.cam_from_world.linear()(i, j);
      tvec.at<double>(i) = cam.cam_from_world.translation()(i);
    }
    cv::Rodrigues(rmat, rvec);
    std::vector<cv::Point2d> cv_px;
    cv::projectPoints(pts, rvec, tvec, CvK(cam), CvD(cam), cv_px);
    for (size_t i = 0; i < pts.size(); ++i) {
      Eigen::Vector2d px;
      ASSERT_TRUE(cam.Project(world[i], &px));
      worst = std::max(worst, (px - Eigen::Vector2d(cv_px[i].x, cv_px[i].y)).norm());
    }
  }
  EXPECT_LT(worst, 1e-6) << "max difference to cv::projectPoints in pixels";
}

TEST(Camera, UndistortionMatchesOpenCvUndistortPoints) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 10; ++trial) {
    const Camera cam = MakeCamera(rng, true);
    // Pixels that real points project to (beyond the fold of strong barrel
    // distortion there are pixels no point reaches; undistortion is undefined there).
    std::vector<cv::Point2d> px;
    std::uniform_real_distribution<double> u(-0.75, 0.75);
    while (px.size() < 300) {
      const Eigen::Vector2d p = cam.NormalizedToPixel(cam.Distort({u(rng), u(rng) * 0.75}));
      if (cam.InImage(p)) px.emplace_back(p.x(), p.y());
    }
    std::vector<cv::Point2d> cv_n;
    cv::undistortPoints(px, cv_n, CvK(cam), CvD(cam), cv::noArray(), cv::noArray(),
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200,
                                         1e-15));
    for (size_t i = 0; i < px.size(); ++i) {
      const Eigen::Vector2d n = cam.Undistort(cam.PixelToNormalized({px[i].x, px[i].y}));
      // Compared in pixel units: distance between the two undistorted points times fx.
      EXPECT_LT((n - Eigen::Vector2d(cv_n[i].x, cv_n[i].y)).norm() * cam.fx, 1e-6)
          << "pixel " << px[i];
      // And our undistortion is an exact inverse of the projection.
      const Eigen::Vector2d back = cam.NormalizedToPixel(cam.Distort(n));
      EXPECT_LT((back - Eigen::Vector2d(px[i].x, px[i].y)).norm(), 1e-9) << "pixel " << px[i];
    }
  }
}

TEST(Camera, RayThroughProjectionHitsThePoint) {
  std::mt19937 rng(3);
  const Camera cam = MakeCamera(rng, true);
  const Eigen::Vector3d p = cam.cam_from_world.inverse() * Eigen::Vector3d(0.3, -0.2, 3.0);
  Eigen::Vector2d px;
  ASSERT_TRUE(cam.Project(p, &px));
  const Eigen::Vector3d dir = cam.RayWorld(px);
  const Eigen::Vector3d to_p = (p - cam.CenterWorld()).normalized();
  EXPECT_LT((dir - to_p).norm(), 1e-12);
}

TEST(Camera, PointsBeyondTheDistortionFoldAreNotInView) {
  // The real uu-infomcv camera 1 (k1 = -0.39): a point far outside the field
  // of view lands back inside the image under the polynomial model.
  Camera cam;
  cam.width = 644;
  cam.height = 486;
  cam.fx = 492.3;
  cam.fy = 494.7;
  cam.cx = 341.1;
  cam.cy = 225.1;
  cam.dist = {-0.390, 0.2526, 0.0008, -0.0017, -0.1073};
  const double fold = cam.FoldRadius2();
  EXPECT_GT(fold, 0.5);
  EXPECT_LT(fold, 4.0);
  // Find such a point beyond the fold (more than ~60 degrees off axis).
  Eigen::Vector2d px;
  bool folded_in = false;
  Eigen::Vector3d far;
  for (double x = std::sqrt(fold) + 0.01; x < 4 && !folded_in; x += 0.01) {
    far = Eigen::Vector3d(x, 0.0, 1.0);
    folded_in = cam.Project(far, &px) && cam.InImage(px);
  }
  ASSERT_TRUE(folded_in) << "the polynomial folds far points back into the image";
  EXPECT_FALSE(cam.ProjectInView(far, fold, &px));
  EXPECT_TRUE(cam.ProjectInView(Eigen::Vector3d(0.3, 0.2, 1.0), fold, &px));
  Camera plain = cam;
  plain.dist = {};
  EXPECT_EQ(plain.FoldRadius2(), 16.0);
}

TEST(Camera, PointBehindCameraDoesNotProject) {
  Camera cam;
  cam.width = 10;
  cam.height = 10;
  cam.fx = cam.fy = 10;
  Eigen::Vector2d px;
  EXPECT_FALSE(cam.Project({0, 0, -1}, &px));
  EXPECT_FALSE(cam.Project({0, 0, 0}, &px));
}

TEST(Camera, CheckNamesTheBadField) {
  Camera cam;
  cam.width = 640;
  cam.height = 480;
  cam.fx = cam.fy = 500;
  EXPECT_TRUE(cam.Check().ok());
  Camera bad = cam;
  bad.fx = -1;
  EXPECT_NE(bad.Check().message().find("focal"), std::string::npos);
  bad = cam;
  bad.height = 0;
  EXPECT_NE(bad.Check().message().find("image"), std::string::npos);
  bad = cam;
  bad.cam_from_world.linear()(0, 1) = 0.3;
  EXPECT_NE(bad.Check().message().find("orthonormal"), std::string::npos);
  bad = cam;
  bad.dist[1] = std::nan("");
  EXPECT_NE(bad.Check().message().find("distortion"), std::string::npos);
}

}  // namespace
}  // namespace voxcap
