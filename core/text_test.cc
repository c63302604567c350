#include "core/text.h"

#include <cmath>
#include <cstdint>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

namespace voxcap {
namespace {

TEST(Utf8, ValidAndInvalid) {
  EXPECT_TRUE(IsValidUtf8(""));
  EXPECT_TRUE(IsValidUtf8("plain ascii"));
  EXPECT_TRUE(IsValidUtf8("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80"));
  EXPECT_FALSE(IsValidUtf8("\xff"));
  EXPECT_FALSE(IsValidUtf8("\xc3"));              // truncated
  EXPECT_FALSE(IsValidUtf8("\xc0\xaf"));          // overlong '/'
  EXPECT_FALSE(IsValidUtf8("\xed\xa0\x80"));      // surrogate
  EXPECT_FALSE(IsValidUtf8("\xf4\x90\x80\x80"));  // past U+10FFFF
}

TEST(Printable, AlwaysValidJsonText) {
  for (std::string raw : {std::string("\xff\xfe"), std::string("a\0b", 3), std::string("x\r\nSet-Cookie: y"),
                          std::string("\"quoted\\"), std::string("\xc2\x85"), std::string("ok \xc3\xa9")}) {
    const std::string p = Printable(raw);
    EXPECT_TRUE(IsValidUtf8(p)) << p;
    for (unsigned char c : p) EXPECT_GE(c, 0x20) << p;
    EXPECT_NO_THROW(static_cast<void>(nlohmann::json(p).dump()));
  }
  EXPECT_EQ(Printable("\xff"), "\"\\xff\"");
  EXPECT_EQ(Printable("ok \xc3\xa9"), "\"ok \xc3\xa9\"");
  EXPECT_EQ(Printable(std::string(10, 'a'), 4), "\"aaaa\"... (10 bytes)");
}

TEST(CheckName, RefusesWhatBreaksClients) {
  EXPECT_EQ(CheckName("studio A", 64), "");
  EXPECT_NE(CheckName("", 64), "");
  EXPECT_NE(CheckName(std::string(65, 'a'), 64), "");
  EXPECT_NE(CheckName(std::string("a\0b", 3), 64), "");
  EXPECT_NE(CheckName("a\nb", 64), "");
  EXPECT_NE(CheckName("\xff", 64), "");
}

TEST(CheckedMul, Overflow) {
  int64_t n = -1;
  EXPECT_TRUE(CheckedMul({200, 200, 100}, &n));
  EXPECT_EQ(n, 4000000);
  // The dims that once wrapped to 0 voxels.
  EXPECT_FALSE(CheckedMul({2097152, 2097152, 4194304}, &n));
  EXPECT_EQ(n, 4000000);
  EXPECT_FALSE(CheckedMul({-1, 5}, &n));
  EXPECT_TRUE(CheckedMul({}, &n));
  EXPECT_EQ(n, 1);
}

TEST(DoubleToInt, RangeAndNaN) {
  int n = -1;
  EXPECT_TRUE(DoubleToInt(42.0, 1, 100, &n));
  EXPECT_EQ(n, 42);
  EXPECT_FALSE(DoubleToInt(1.34e93, 1, 100, &n));
  EXPECT_FALSE(DoubleToInt(-1.34e93, INT32_MIN, INT32_MAX, &n));
  EXPECT_FALSE(DoubleToInt(std::nan(""), 1, 100, &n));
  EXPECT_FALSE(DoubleToInt(0.5, 1, 100, &n));
  EXPECT_EQ(n, 42);
}

TEST(NestingDepth, FlowBlockAndQuotes) {
  EXPECT_EQ(NestingDepth(""), 0);
  EXPECT_EQ(NestingDepth("a: 1\nb: 2\n"), 1);
  EXPECT_EQ(NestingDepth("a:\n  b:\n    c: 1\n"), 3);
  EXPECT_EQ(NestingDepth("a: [1, [2, [3]]]\n"), 4);
  EXPECT_EQ(NestingDepth("{\"a\": {\"b\": [1]}}"), 4);
  EXPECT_EQ(NestingDepth("a: \"[[[[[[\" # [[[[\n"), 1);
  EXPECT_EQ(NestingDepth("- - - - x\n"), 5);
  EXPECT_EQ(NestingDepth(std::string(60000, '[') + std::string(60000, ']')), 60001);  // the document itself is level 1
  // A flow collection spanning lines keeps the block depth it opened at.
  EXPECT_EQ(NestingDepth("a:\n  b: [\n    [1]\n  ]\n"), 4);
}

}  // namespace
}  // namespace voxcap
