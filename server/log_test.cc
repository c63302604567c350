#include "server/log.h"

#include <gtest/gtest.h>

namespace voxcap {
namespace {

TEST(LogLine, PlainTokensBareOthersQuotedOnceAndEscaped) {
  const std::string line =
      LogLine("session_open", {{"id", "3"}, {"name", "studio A"}, {"evil", std::string("a\"b\n\xff", 5)}});
  EXPECT_EQ(line.rfind("session_open id=3 name=\"studio A\" evil=\"", 0), 0u) << line;
  EXPECT_EQ(line.find('\n'), std::string::npos) << "no raw line break: a client cannot forge a log line";
  EXPECT_EQ(line.find('\xff'), std::string::npos) << "no invalid UTF-8";
  EXPECT_EQ(line.find("\"\""), std::string::npos) << "quoted once: " << line;
  EXPECT_EQ(LogLine("stopped", {}), "stopped");
  EXPECT_EQ(LogLine("e", {{"empty", ""}}), "e empty=\"\"");
}

TEST(InitLog, LevelsAreNamedAndBadOnesRefused) {
  EXPECT_TRUE(InitLog("debug").ok());
  EXPECT_TRUE(FailureLogged(InternalError("x")));
  EXPECT_TRUE(FailureLogged(InvalidArgumentError("x")));  // debug: clients' mistakes too
  EXPECT_TRUE(InitLog("info").ok());
  EXPECT_TRUE(FailureLogged(InternalError("x")));          // the server's own faults: warn
  EXPECT_FALSE(FailureLogged(InvalidArgumentError("x")));  // the client was told
  Status bad = InitLog("loud");
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("trace, debug, info"), std::string::npos);
}

}  // namespace
}  // namespace voxcap
