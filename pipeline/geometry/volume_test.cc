#include "pipeline/geometry/volume.h"

#include <gtest/gtest.h>

namespace voxcap {
namespace {

TEST(Volume, IndexAndCoordAreInverse) {
  Volume v{{-2, -1.5, 0}, 0.035, {120, 120, 68}};
  ASSERT_TRUE(v.Check().ok());
  EXPECT_EQ(v.NumVoxels(), 120 * 120 * 68);
  for (int64_t i : {int64_t{0}, int64_t{1}, int64_t{119}, int64_t{120}, v.NumVoxels() - 1,
                    int64_t{123456}}) {
    EXPECT_EQ(v.Index(v.Coord(i)), i);
  }
  EXPECT_EQ(v.Index(1, 0, 0), 1);
  EXPECT_EQ(v.Index(0, 1, 0), 120);
  EXPECT_EQ(v.Index(0, 0, 1), 120 * 120);
}

TEST(Volume, WorldToCoordRoundTripsCentres) {
  Volume v{{-2, -1.5, 0}, 0.03, {40, 50, 60}};
  for (int z = 0; z < 60; z += 7)
    for (int y = 0; y < 50; y += 5)
      for (int x = 0; x < 40; x += 3) {
        Eigen::Vector3i c;
        ASSERT_TRUE(v.WorldToCoord(v.Center({x, y, z}), &c));
        EXPECT_EQ(c, Eigen::Vector3i(x, y, z));
      }
  Eigen::Vector3i c;
  EXPECT_FALSE(v.WorldToCoord({-2.01, 0, 0.5}, &c));
  EXPECT_FALSE(v.WorldToCoord(v.MaxCorner(), &c));
  EXPECT_EQ((v.MaxCorner() - Eigen::Vector3d(-0.8, 0, 1.8)).norm() < 1e-12, true);
}

TEST(Volume, CheckRejectsBadGrids) {
  EXPECT_FALSE((Volume{{0, 0, 0}, 0, {1, 1, 1}}).Check().ok());
  EXPECT_FALSE((Volume{{0, 0, 0}, 0.1, {0, 1, 1}}).Check().ok());
  EXPECT_FALSE((Volume{{0, std::nan(""), 0}, 0.1, {1, 1, 1}}).Check().ok());
}

}  // namespace
}  // namespace voxcap
