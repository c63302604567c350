// Unit tests of the session's own helpers, the token check and the option
// checks (the session itself is tested
// against the real server binary in tests/).
#include "server/session.h"

#include <atomic>
#include <thread>

#include <gtest/gtest.h>

#include "server/grpc_service.h"
#include "server/http_server.h"
#include "server/server.h"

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

TEST(TokenMatches, ExactBytesOnly) {
  EXPECT_TRUE(TokenMatches("s3cret", "s3cret"));
  EXPECT_FALSE(TokenMatches("s3cre", "s3cret"));
  EXPECT_FALSE(TokenMatches("s3cretX", "s3cret"));
  EXPECT_FALSE(TokenMatches("S3cret", "s3cret"));
  EXPECT_FALSE(TokenMatches("", "s3cret"));
  EXPECT_FALSE(TokenMatches(std::string("s3cret\0", 7), "s3cret"));
}

TEST(OptionChecks, DefaultsPassAndEachBadFieldIsNamed) {
  EXPECT_TRUE(ServerOptions{}.Check().ok());
  EXPECT_TRUE(HttpOptions{}.Check().ok());
  EXPECT_TRUE(SessionLimits{}.Check().ok());
  EXPECT_TRUE(StreamLimits{}.Check().ok());
  auto fails = [](const Status& s, const std::string& names) {
    EXPECT_FALSE(s.ok()) << names;
    EXPECT_NE(s.message().find(names), std::string::npos) << s.message();
  };
  ServerOptions o;
  o.streams.workers = 0;
  fails(o.Check(), "--grpc-threads");
  o = {};
  o.streams.max_streams = 0;
  fails(o.Check(), "--max-streams");
  o = {};
  o.limits.session.checkpoint_frames = 0;
  fails(o.Check(), "checkpoint_frames");
  o = {};
  o.limits.max_sessions = 0;
  fails(o.Check(), "max_sessions");
  o = {};
  o.tls_cert = "cert.pem";
  fails(o.Check(), "--tls-key");
  o = {};
  o.grpc_address = "0.0.0.0:50051";
  fails(o.Check(), "without an API token");
  o.token = "t";
  fails(o.Check(), "clear text");
  o.allow_insecure_remote = true;
  EXPECT_TRUE(o.Check().ok());
  o = {};
  o.token = "a\r\nb";
  fails(o.Check(), "token");
  o = {};
  o.grpc_address = "nocolon";
  fails(o.Check(), "--grpc");
  o = {};
  o.storage.batch_frames = 0;
  fails(o.Check(), "batch_frames");
  SessionLimits l;
  l.max_queue_depth = l.default_queue_depth - 1;
  fails(l.Check(), "max_queue_depth");
  HttpOptions h;
  h.workers = 0;
  fails(h.Check(), "workers");
  h = {};
  h.tls_key_file = "key.pem";
  fails(h.Check(), "certificate and a key");
  StreamLimits st;
  st.idle_timeout_ms = 0;
  fails(st.Check(), "--stream-idle-ms");
}

}  // namespace
}  // namespace voxcap
