#include "core/stats.h"

#include <cmath>

#include <gtest/gtest.h>

namespace voxcap {
namespace {

TEST(Percentile, InterpolatesBetweenRanks) {
  // numpy.percentile([1, 2, 3, 4], [0, 25, 50, 99, 100]) = 1, 1.75, 2.5, 3.97, 4
  const std::vector<double> v = {4, 1, 3, 2};
  EXPECT_DOUBLE_EQ(Percentile(v, 0), 1);
  EXPECT_DOUBLE_EQ(Percentile(v, 0.25), 1.75);
  EXPECT_DOUBLE_EQ(Median(v), 2.5);
  EXPECT_NEAR(Percentile(v, 0.99), 3.97, 1e-12);
  EXPECT_DOUBLE_EQ(Percentile(v, 1), 4);
  EXPECT_DOUBLE_EQ(Percentile({7}, 0.99), 7);
}

TEST(NearestRank, AMeasuredValue) {
  const std::vector<double> v = {4, 1, 3, 2};
  EXPECT_DOUBLE_EQ(NearestRank(v, 0.5), 3);   // rank 1.5 rounds to 2
  EXPECT_DOUBLE_EQ(NearestRank(v, 0.25), 2);  // rank 0.75 rounds to 1
  EXPECT_DOUBLE_EQ(NearestRank(v, 1), 4);
  EXPECT_TRUE(std::isnan(NearestRank({}, 0.5)));
}

TEST(Percentile, NothingMeasuredIsNaN) {
  EXPECT_TRUE(std::isnan(Percentile({}, 0.5)));
  EXPECT_DOUBLE_EQ(Percentile({1, 2}, -3), 1);  // q clamped
  EXPECT_DOUBLE_EQ(Percentile({1, 2}, std::nan("")), 1);
  EXPECT_DOUBLE_EQ(Percentile({1, 2}, 9), 2);
}

}  // namespace
}  // namespace voxcap
