#include "core/joints.h"

#include <set>

#include <gtest/gtest.h>

namespace voxcap {
namespace {

TEST(Joints, TreeIsRootedAndAcyclic) {
  for (int j = 0; j < kNumJoints; ++j) {
    int steps = 0;
    for (int p = j; p != -1; p = JointParent(p)) ASSERT_LT(++steps, kNumJoints + 1);
    EXPECT_EQ(JointMirror(JointMirror(j)), j);
  }
  EXPECT_EQ(JointParent(kPelvis), -1);
  // Ids beyond the set (the studio's extra body points) are safe to ask about.
  EXPECT_EQ(JointMirror(kNumJoints + 2), kNumJoints + 2);
  EXPECT_EQ(JointParent(-1), -1);
  EXPECT_EQ(JointName(99), "?");
}

TEST(Joints, NamesAreUniqueAndSidesMirror) {
  std::set<std::string_view> names;
  for (int j = 0; j < kNumJoints; ++j) names.insert(JointName(j));
  EXPECT_EQ(names.size(), static_cast<size_t>(kNumJoints));
  for (int j = 0; j < kNumJoints; ++j) {
    std::string_view n = JointName(j), m = JointName(JointMirror(j));
    if (n.starts_with("l_")) {
      EXPECT_EQ(m.substr(2), n.substr(2));
      EXPECT_TRUE(m.starts_with("r_"));
    }
  }
}

TEST(Joints, ShelfAndCocoMappingsKeepSides) {
  EXPECT_EQ(JointName(kShelfFromVoxcap[0]), "r_ankle");
  EXPECT_EQ(JointName(kShelfFromVoxcap[13]), "head_top");
  EXPECT_EQ(JointName(kCocoFromVoxcap[5]), "l_shoulder");
  EXPECT_EQ(JointName(kCocoFromVoxcap[16]), "r_ankle");
}

}  // namespace
}  // namespace voxcap
