#include "pipeline/geometry/triangulate.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/geometry/test_ring.h"

namespace voxcap {
namespace {

std::vector<Camera> Ring(int n) { return TestRing(n); }

std::vector<ViewPixel> Seen(const std::vector<Camera>& cams, const Eigen::Vector3d& p) {
  std::vector<ViewPixel> seen;
  for (int c = 0; c < static_cast<int>(cams.size()); ++c) {
    Eigen::Vector2d px;
    EXPECT_TRUE(cams[c].Project(p, &px));
    seen.push_back({c, px, 1.0});
  }
  return seen;
}

TEST(Triangulate, RecoversPointsThroughStrongDistortion) {
  const std::vector<Camera> cams = Ring(4);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int t = 0; t < 50; ++t) {
    const Eigen::Vector3d p(u(rng), u(rng), 1 + 0.9 * u(rng));
    const std::optional<TriangulatedPoint> r = Triangulate(cams, Seen(cams, p), {});
    ASSERT_TRUE(r.has_value());
    EXPECT_LT((r->point - p).norm(), 1e-6);
    EXPECT_EQ(r->inliers.size(), 4u);
    EXPECT_LT(r->rms_px, 1e-4);
  }
}

TEST(Triangulate, OneViewOnTheWrongThingIsLeftOut) {
  const std::vector<Camera> cams = Ring(5);
  const Eigen::Vector3d p(0.3, -0.2, 1.4);
  std::vector<ViewPixel> seen = Seen(cams, p);
  seen[2].pixel += Eigen::Vector2d(60, -35);  // the detector picked the other wrist
  const std::optional<TriangulatedPoint> r = Triangulate(cams, seen, {});
  ASSERT_TRUE(r.has_value());
  EXPECT_LT((r->point - p).norm(), 1e-6);
  EXPECT_EQ(r->inliers, (std::vector<int>{0, 1, 3, 4}));
}

TEST(Triangulate, PixelNoiseGivesMillimetres) {
  const std::vector<Camera> cams = Ring(4);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 1.0);  // 1 px
  const Eigen::Vector3d p(-0.4, 0.5, 0.9);
  double worst = 0;
  for (int t = 0; t < 100; ++t) {
    std::vector<ViewPixel> seen = Seen(cams, p);
    for (ViewPixel& v : seen) v.pixel += Eigen::Vector2d(noise(rng), noise(rng));
    const std::optional<TriangulatedPoint> r = Triangulate(cams, seen, {});
    ASSERT_TRUE(r.has_value());
    EXPECT_EQ(r->inliers.size(), 4u);
    worst = std::max(worst, (r->point - p).norm());
  }
  EXPECT_LT(worst, 0.02);  // 1 px at 4 m and f = 900 is 4.4 mm; the worst of 100 is a few times that
}

TEST(Triangulate, RefusesWhatCannotMakeAPoint) {
  const std::vector<Camera> cams = Ring(4);
  const std::vector<ViewPixel> seen = Seen(cams, Eigen::Vector3d(0, 0, 1));
  EXPECT_FALSE(Triangulate(cams, {seen[0]}, {}).has_value());  // one view
  EXPECT_FALSE(Triangulate(cams, {seen[0], {7, seen[1].pixel, 1}}, {}).has_value());  // no camera 7
  EXPECT_FALSE(Triangulate(cams, {seen[0], {0, seen[1].pixel, 1}}, {}).has_value());  // camera 0 twice
  EXPECT_FALSE(Triangulate(cams, {seen[0], {1, seen[1].pixel, 0}}, {}).has_value());  // weight 0
  EXPECT_FALSE(
      Triangulate(cams, {seen[0], {1, Eigen::Vector2d(NAN, 3), 1}}, {}).has_value());  // NaN
  // Four views that agree on nothing: each pair's point is far from the others' pixels.
  std::vector<ViewPixel> scattered = seen;
  for (int k = 0; k < 4; ++k) scattered[k].pixel += Eigen::Vector2d(0, 120.0 * k);
  TriangulationOptions three;
  three.min_views = 3;
  EXPECT_FALSE(Triangulate(cams, scattered, three).has_value());
  // A point behind the cameras is not accepted: mirror pixels through the
  // principal point so the rays meet behind.
  std::vector<ViewPixel> behind = seen;
  for (ViewPixel& v : behind) v.pixel = Eigen::Vector2d(2 * 640, 2 * 360) - v.pixel;
  const std::optional<TriangulatedPoint> b = Triangulate(cams, behind, three);
  if (b) {
    for (int k : b->inliers) {
      Eigen::Vector2d px;
      EXPECT_TRUE(cams[behind[k].camera].Project(b->point, &px));
    }
  }
}

}  // namespace
}  // namespace voxcap
