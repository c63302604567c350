#include "client/client.h"

#include <gtest/gtest.h>

namespace voxcap {
namespace {

TEST(ClientOptions, DefaultsPassAndBadFieldsAreNamed) {
  EXPECT_TRUE(ClientOptions{}.Check().ok());
  ClientOptions o;
  o.server = "localhost";
  EXPECT_NE(o.Check().message().find("host:port"), std::string::npos);
  o = {};
  o.max_message_bytes = 10;
  EXPECT_NE(o.Check().message().find("max_message_bytes"), std::string::npos);
  o = {};
  o.connect_timeout_ms = 0;
  EXPECT_NE(o.Check().message().find("connect_timeout_ms"), std::string::npos);
  o = {};
  o.token = "abc\r\nX-Injected: 1";  // would split the metadata line
  EXPECT_EQ(o.Check().code(), StatusCode::kInvalidArgument);
  o.token = "abc-._~+/=";
  EXPECT_TRUE(o.Check().ok());
}

TEST(ClientOptions, ConnectRefusesBadOptionsBeforeDialling) {
  ClientOptions o;
  o.server = "";
  StatusOr<std::unique_ptr<VoxcapClient>> c = VoxcapClient::Connect(o);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kInvalidArgument);
}

TEST(ClientOptions, NoServerIsUnavailableWithinTheTimeout) {
  ClientOptions o;
  o.server = "127.0.0.1:1";  // nothing listens on port 1
  o.connect_timeout_ms = 300;
  StatusOr<std::unique_ptr<VoxcapClient>> c = VoxcapClient::Connect(o);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kUnavailable) << c.status().ToString();
}

}  // namespace
}  // namespace voxcap
