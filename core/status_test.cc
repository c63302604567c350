#include "core/status.h"

#include <gtest/gtest.h>

namespace voxcap {
namespace {

StatusOr<int> Half(int x) {
  if (x % 2 != 0) return InvalidArgumentError("odd: " + std::to_string(x));
  return x / 2;
}

Status Chain(int x, int* out) {
  VOXCAP_ASSIGN_OR_RETURN(*out, Half(x));
  return OkStatus();
}

TEST(Status, CodesMatchGrpcNumbers) {
  EXPECT_EQ(static_cast<int>(StatusCode::kInvalidArgument), 3);
  EXPECT_EQ(static_cast<int>(StatusCode::kUnauthenticated), 16);
  EXPECT_EQ(InvalidArgumentError("x").ToString(), "INVALID_ARGUMENT: x");
}

TEST(Status, PropagatesThroughMacros) {
  int v = 0;
  EXPECT_TRUE(Chain(8, &v).ok());
  EXPECT_EQ(v, 4);
  Status s = Chain(3, &v);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.WithPrefix("f").message(), "f: odd: 3");
}

}  // namespace
}  // namespace voxcap
