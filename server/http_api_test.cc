// The route table against a real session manager over a real SQLite file
// (the HTTP transport itself is tested against the server binary in tests/).
#include "server/http_api.h"

#include <unistd.h>

#include <filesystem>
#include <functional>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "server/metrics.h"
#include "storage/sqlite_store.h"

namespace voxcap {
namespace {

namespace fs = std::filesystem;

class HttpApiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    db_ = fs::temp_directory_path() / ("voxcap_http_api_" + std::to_string(::getpid()) + ".db");
    auto store = SqliteStore::Open(db_.string(), {});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    sessions_ = std::make_unique<SessionManager>(store_.get(), nullptr, ServerLimits{}, &metrics_);
    api_ = std::make_unique<HttpApi>(sessions_.get(), 1 << 20, [](std::function<void()> f) { f(); });
  }
  void TearDown() override {
    sessions_->Shutdown();
    api_.reset();
    sessions_.reset();
    store_.reset();
    for (const char* ext : {"", "-wal", "-shm", ".lock"}) fs::remove(db_.string() + ext);
  }
  HttpResponse Call(http::verb method, const std::string& target, const std::string& body = "") {
    HttpRequest req{method, target, 11};
    req.body() = body;
    HttpResponse out;
    bool answered = false;
    api_->Handle(req, ParseTarget(target), [&](HttpResponse r) {
      out = std::move(r);
      answered = true;
    });
    EXPECT_TRUE(answered) << target << " is answered at once";
    return out;
  }

  fs::path db_;
  Metrics metrics_;
  std::unique_ptr<SqliteStore> store_;
  std::unique_ptr<SessionManager> sessions_;
  std::unique_ptr<HttpApi> api_;
};

TEST_F(HttpApiTest, RoutesByPathThenMethod) {
  HttpResponse list = Call(http::verb::get, "/v1/sessions");
  EXPECT_EQ(list.result_int(), 200);
  EXPECT_TRUE(nlohmann::json::parse(list.body()).contains("sessions"));
  // HEAD where GET is: the headers, no body.
  HttpResponse head = Call(http::verb::head, "/v1/sessions");
  EXPECT_EQ(head.result_int(), 200);
  EXPECT_TRUE(head.body().empty());
  // A path that exists with other methods: 405 naming them.
  HttpResponse del = Call(http::verb::delete_, "/v1/sessions");
  EXPECT_EQ(del.result_int(), 405);
  EXPECT_EQ(del[http::field::allow], "GET, HEAD, POST");
  HttpResponse get_close = Call(http::verb::get, "/v1/sessions/3/close");
  EXPECT_EQ(get_close.result_int(), 405);
  EXPECT_EQ(get_close[http::field::allow], "POST");
  // No such path: 404; a session id that is not a number: 400.
  EXPECT_EQ(Call(http::verb::get, "/v1/nothing").result_int(), 404);
  EXPECT_EQ(Call(http::verb::get, "/v1/sessions/3/tracks/1").result_int(), 404);
  EXPECT_EQ(Call(http::verb::get, "/v1/sessions/abc").result_int(), 400);
  EXPECT_EQ(Call(http::verb::get, "/v1/sessions/99999999999999999999").result_int(), 400);
  // A session that does not exist: the manager's NOT_FOUND.
  EXPECT_EQ(Call(http::verb::get, "/v1/sessions/42").result_int(), 404);
  EXPECT_EQ(Call(http::verb::get, "/v1/sessions/42/tracks/x/poses").result_int(), 400);
  // Bodies are checked before anything is done.
  EXPECT_EQ(Call(http::verb::post, "/v1/sessions", "").result_int(), 400);
  EXPECT_EQ(Call(http::verb::post, "/v1/sessions", "{\"nope\": 1}").result_int(), 400);
  EXPECT_EQ(Call(http::verb::post, "/v1/sessions/42/frames", "{}").result_int(), 404);
  // Queries map onto the request: a bad integer names its key.
  HttpResponse bad = Call(http::verb::get, "/v1/sessions/42/events?from_us=soon");
  EXPECT_EQ(bad.result_int(), 400);
  EXPECT_NE(bad.body().find("from_us"), std::string::npos);
  HttpResponse fmt = Call(http::verb::get, "/v1/sessions/42/export?format=xls");
  EXPECT_EQ(fmt.result_int(), 400);
  EXPECT_NE(fmt.body().find("csv, jsonl, trc or bvh"), std::string::npos);
}

}  // namespace
}  // namespace voxcap
