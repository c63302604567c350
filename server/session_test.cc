// Unit tests of the session's own helpers (the session itself is tested
// against the real server binary in tests/).
#include "server/session.h"

#include <gtest/gtest.h>

namespace voxcap {
namespace {

int64_t Bytes(const std::vector<std::string>& v) {
  int64_t n = 0;
  for (const std::string& s : v) n += static_cast<int64_t>(s.size());
  return n;
}

TEST(KeepWithin, KeepsEverythingThatFitsAndEvenlySpacedSetsOtherwise) {
  std::vector<std::string> all;
  for (int k = 0; k < 100; ++k) all.push_back(std::string(1000, static_cast<char>('a' + k % 26)) + std::to_string(k));
  EXPECT_EQ(KeepWithin(all, Bytes(all)), all);
  EXPECT_EQ(KeepWithin({}, 10), std::vector<std::string>{});
  const std::vector<std::string> quarter = KeepWithin(all, Bytes(all) / 4);
  EXPECT_LE(Bytes(quarter), Bytes(all) / 4);
  EXPECT_GE(quarter.size(), 23u);
  EXPECT_EQ(quarter.front(), all.front());
  // Evenly spaced, in order: the kept sets come from the whole upload.
  EXPECT_EQ(quarter[quarter.size() / 2], all[(quarter.size() / 2) * 100 / quarter.size()]);
  EXPECT_GT(std::stoi(quarter.back().substr(1000)), 90);
  // Smaller than one frame set: the first one is kept anyway.
  const std::vector<std::string> one = KeepWithin(all, 10);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0], all[0]);
}

}  // namespace
}  // namespace voxcap
