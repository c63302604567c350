#include "server/http_message.h"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include "proto/voxcap.pb.h"

namespace voxcap {
namespace {

namespace pb = ::voxcap::v1;

TEST(ParseTarget, SegmentsAreDecodedOneByOne) {
  const Target t = ParseTarget("/v1/sessions/%2fetc%2Fpasswd/a+b//c%zz?x=1+2&y=%41&flag");
  ASSERT_EQ(t.segments.size(), 5u);
  EXPECT_EQ(t.segments[0], "v1");
  EXPECT_EQ(t.segments[2], "/etc/passwd");  // an encoded slash stays inside its segment
  EXPECT_EQ(t.segments[3], "a+b");          // '+' is a plus in a path
  EXPECT_EQ(t.segments[4], "c%zz");         // a malformed escape is kept
  EXPECT_EQ(t.path, "/v1/sessions/%2fetc%2Fpasswd/a+b//c%zz");
  EXPECT_EQ(t.query.at("x"), "1 2");  // and a space in a query
  EXPECT_EQ(t.query.at("y"), "A");
  EXPECT_EQ(t.query.at("flag"), "");
  EXPECT_TRUE(ParseTarget("").segments.empty());
  EXPECT_EQ(PercentDecode("%", true), "%");
  EXPECT_EQ(PercentDecode("%4", false), "%4");
  EXPECT_EQ(PercentDecode("%00", false), std::string(1, '\0'));
}

TEST(ParseInt, WholeIntegersOnly) {
  EXPECT_EQ(*ParseInt("n", "-42"), -42);
  for (const char* bad : {"", "4x", " 4", "4 ", "0x10", "99999999999999999999"}) {
    StatusOr<int64_t> v = ParseInt("session id", bad);
    ASSERT_FALSE(v.ok()) << bad;
    EXPECT_EQ(v.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(v.status().message().find("session id"), std::string::npos);
  }
  const Target t = ParseTarget("/x?a=7&b=&c=q");
  EXPECT_EQ(*QueryInt(t, "a", 1), 7);
  EXPECT_EQ(*QueryInt(t, "b", 1), 1);
  EXPECT_EQ(*QueryInt(t, "missing", 3), 3);
  EXPECT_FALSE(QueryInt(t, "c", 0).ok());
}

TEST(ErrorResponse, AlwaysValidJsonWithTheMappedStatus) {
  HttpRequest req{http::verb::get, "/", 11};
  // Invalid UTF-8 and quotes in a message never break the body.
  HttpResponse res = ErrorResponse(NotFoundError("\xff\xfe \"quoted\" \x01"), req);
  EXPECT_EQ(res.result_int(), 404);
  const nlohmann::json j = nlohmann::json::parse(res.body());
  EXPECT_EQ(j["error"]["status"], "NOT_FOUND");
  EXPECT_EQ(j["error"]["code"], static_cast<int>(StatusCode::kNotFound));
  EXPECT_EQ(HttpStatusFor(StatusCode::kResourceExhausted), 429);
  EXPECT_EQ(HttpStatusFor(StatusCode::kUnauthenticated), 401);
  EXPECT_EQ(HttpStatusFor(StatusCode::kInternal), 500);
}

TEST(MethodNotAllowed, NamesTheMethodsAndPrintsNoRawBytes) {
  HttpRequest req{http::verb::delete_, "/v1/sessions/\xff", 11};
  const Target t = ParseTarget("/v1/sessions/\xff");
  HttpResponse res = MethodNotAllowed(req, t, "GET, HEAD");
  EXPECT_EQ(res.result_int(), 405);
  EXPECT_EQ(res[http::field::allow], "GET, HEAD");
  EXPECT_EQ(res.body().find('\xff'), std::string::npos);
  EXPECT_NO_THROW(static_cast<void>(nlohmann::json::parse(res.body())));
}

TEST(QueryToMessage, QueryKeysAreTheRequestsFields) {
  pb::GetPosesRequest r;
  ASSERT_TRUE(QueryToMessage(ParseTarget("/x?from_us=5&to_us=9000000000&page_size=20&page_token=a%2Bb"
                                         "&session_id=77&cache_buster=1&token=secret"),
                             &r)
                  .ok());
  EXPECT_EQ(r.from_us(), 5);
  EXPECT_EQ(r.to_us(), 9000000000);
  EXPECT_EQ(r.page_size(), 20);
  EXPECT_EQ(r.page_token(), "a+b");
  EXPECT_EQ(r.session_id(), 0);  // the path's, never the query's
  Status bad = QueryToMessage(ParseTarget("/x?page_size=9999999999"), &r);
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("page_size"), std::string::npos);
  EXPECT_EQ(QueryToMessage(ParseTarget("/x?from_us=1e3"), &r).code(), StatusCode::kInvalidArgument);
  pb::GetPresenceRequest p;
  ASSERT_TRUE(QueryToMessage(ParseTarget("/x?track=&max_gap_frames=3"), &p).ok());
  EXPECT_EQ(p.track(), 0);
  EXPECT_EQ(p.max_gap_frames(), 3);
}

TEST(Json, RoundTripAndStrictParsing) {
  pb::GetPosesRequest r;
  r.set_session_id(3);
  r.set_track(2);
  pb::GetPosesRequest back;
  ASSERT_TRUE(FromJson(ToJson(r), &back).ok());
  EXPECT_EQ(back.session_id(), 3);
  EXPECT_EQ(back.track(), 2);
  EXPECT_EQ(FromJson("", &back).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(FromJson("{\"no_such_field\": 1}", &back).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(FromJson("[[[[", &back).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace voxcap
