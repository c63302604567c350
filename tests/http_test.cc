// The HTTP front end over real HTTP and WebSocket (a Boost.Beast client)
// against the real voxcap-server binary: the REST/JSON mirror runs a
// session, the live WebSocket carries every result, and bad requests get the
// right status with a JSON error body.
#include <google/protobuf/util/json_util.h>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <boost/beast/websocket.hpp>
#include <atomic>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/joints.h"
#include "sim/detector.h"
#include "tests/support/studio_recording.h"
#include "tests/server_process.h"

namespace voxcap {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
namespace fs = std::filesystem;

constexpr char kToken[] = "http-test-token";

struct Reply {
  int status = 0;
  std::string body;
  std::string content_type, disposition;
  nlohmann::json Json() const { return nlohmann::json::parse(body); }
};

Reply Call(int port, http::verb method, const std::string& target, const std::string& body = "",
           const std::string& token = kToken) {
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port)));
  http::request<http::string_body> req{method, target, 11};
  req.set(http::field::host, "127.0.0.1");
  if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
  if (!body.empty()) {
    req.set(http::field::content_type, "application/json");
    req.body() = body;
  }
  req.prepare_payload();
  beast::error_code wec;
  http::write(stream, req, wec);  // a refused body may break the write; the reply is read anyway
  beast::flat_buffer buf;
  http::response_parser<http::string_body> parser;
  parser.body_limit(1 << 30);
  beast::error_code ec;
  http::read(stream, buf, parser, ec);
  Reply r;
  if (ec) return r;
  r.status = static_cast<int>(parser.get().result_int());
  r.body = parser.get().body();
  r.content_type = std::string(parser.get()[http::field::content_type]);
  r.disposition = std::string(parser.get()[http::field::content_disposition]);
  return r;
}

std::string ToJson(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(m, &out, o).ok());
  return out;
}

const StudioRecording& Recording() {
  static StudioRecording* r = [] {
    auto rec = RenderRecording(std::string(VOXCAP_SOURCE_DIR) + "/scenes/two_people.yaml", 40, 12);
    EXPECT_TRUE(rec.ok()) << rec.status().ToString();
    return new StudioRecording(std::move(*rec));
  }();
  return *r;
}

class HttpTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("voxcap_http_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    ASSERT_TRUE(server_.Start({"--db", (dir_ / "voxcap.db").string(), "--codebook", VOXCAP_DEFAULT_CODEBOOK,
                               "--token", kToken, "--max-message-bytes", "16000000",
                               "--web-root", std::string(VOXCAP_SOURCE_DIR) + "/web"})
                    .ok());
    port_ = server_.http_port();
    ASSERT_GT(port_, 0);
  }
  void TearDown() override {
    EXPECT_EQ(server_.Kill(SIGTERM), 0);
    fs::remove_all(dir_);
  }
  ServerProcess server_;
  fs::path dir_;
  int port_ = 0;
};

TEST_F(HttpTest, ARestSessionWithTheLiveWebSocket) {
  const StudioRecording& rec = Recording();
  Reply created = Call(port_, http::verb::post, "/v1/sessions", ToJson(rec.SessionRequest("rest")));
  ASSERT_EQ(created.status, 200) << created.body;
  const std::string id = created.Json()["id"];
  EXPECT_EQ(created.Json()["state"], "SESSION_OPEN");
  // The skeleton a viewer draws: names and the parent of each, from the server.
  Reply got = Call(port_, http::verb::get, "/v1/sessions/" + id);
  ASSERT_EQ(got.status, 200) << got.body;
  const nlohmann::json names = got.Json()["joint_names"], parents = got.Json()["joint_parents"];
  ASSERT_EQ(names.size(), static_cast<size_t>(kNumJoints));
  ASSERT_EQ(parents.size(), static_cast<size_t>(kNumJoints));
  for (int j = 0; j < kNumJoints; ++j) {
    EXPECT_EQ(names[j].get<std::string>(), std::string(JointName(j)));
    EXPECT_EQ(parents[j].get<int>(), JointParent(j)) << JointName(j);
  }
  pb::BackgroundUpload up;
  for (const pb::FrameSet& fs : rec.Background()) *up.add_frame_sets() = fs;
  Reply bg = Call(port_, http::verb::post, "/v1/sessions/" + id + "/background", ToJson(up));
  ASSERT_EQ(bg.status, 200) << bg.body;
  EXPECT_EQ(bg.Json()["frames"], 12);

  // The live WebSocket, with the token as a subprotocol.
  std::vector<nlohmann::json> live;
  std::string close_reason;
  net::io_context ioc;
  websocket::stream<tcp::socket> ws(ioc);
  ws.next_layer().connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port_)));
  ws.set_option(websocket::stream_base::decorator([](websocket::request_type& r) {
    r.set(http::field::sec_websocket_protocol, std::string("voxcap, token.") + kToken);
  }));
  websocket::response_type handshake;
  ws.handshake(handshake, "127.0.0.1", "/v1/sessions/" + id + "/live");
  EXPECT_EQ(handshake[http::field::sec_websocket_protocol], "voxcap");
  std::thread reader([&] {
    beast::flat_buffer buf;
    beast::error_code ec;
    while (!ec) {
      ws.read(buf, ec);
      if (ec) break;
      live.push_back(nlohmann::json::parse(beast::buffers_to_string(buf.data())));
      buf.consume(buf.size());
    }
    if (ec == websocket::error::closed) close_reason = "closed normally";
  });

  int posed = 0;
  for (int f = 0; f < 40; ++f) {
    Reply r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", ToJson(rec.FrameSet(f)));
    ASSERT_EQ(r.status, 200) << r.body.substr(0, 300);
    const nlohmann::json j = r.Json();
    ASSERT_EQ(j["frame"], std::to_string(f));
    for (const auto& p : j["people"]) posed += !p["joints"].empty();
  }
  EXPECT_GT(posed, 40);
  // A bad frame set: 400 with the error, and the session goes on.
  pb::FrameSet fewer = rec.FrameSet(39);
  fewer.set_frame(100);
  fewer.mutable_views()->RemoveLast();
  Reply bad = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", ToJson(fewer));
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(bad.Json()["error"]["status"], "INVALID_ARGUMENT");
  EXPECT_NE(bad.Json()["error"]["message"].get<std::string>().find("7 views"), std::string::npos);

  Reply tracks = Call(port_, http::verb::get, "/v1/sessions/" + id + "/tracks");
  ASSERT_EQ(tracks.status, 200);
  ASSERT_EQ(tracks.Json()["tracks"].size(), 2u);
  const int track = tracks.Json()["tracks"][0]["id"];
  // Paged poses.
  size_t paged = 0;
  std::string token;
  for (int page = 0; page < 100; ++page) {
    Reply p = Call(port_, http::verb::get,
                   "/v1/sessions/" + id + "/tracks/" + std::to_string(track) + "/poses?page_size=7" +
                       (token.empty() ? "" : "&page_token=" + token));
    ASSERT_EQ(p.status, 200) << p.body;
    paged += p.Json()["poses"].size();
    token = p.Json()["next_page_token"];
    if (token.empty()) break;
  }
  EXPECT_EQ(static_cast<int64_t>(paged), std::stoll(tracks.Json()["tracks"][0]["frames"].get<std::string>()));
  Reply csv = Call(port_, http::verb::get, "/v1/sessions/" + id + "/export?format=csv&track=" + std::to_string(track));
  ASSERT_EQ(csv.status, 200);
  EXPECT_EQ(csv.content_type, "text/csv");
  EXPECT_NE(csv.disposition.find("session-" + id + "-track-"), std::string::npos);
  EXPECT_EQ(std::count(csv.body.begin(), csv.body.end(), '\n'), static_cast<long>(paged) + 1);

  Reply closed = Call(port_, http::verb::post, "/v1/sessions/" + id + "/close");
  ASSERT_EQ(closed.status, 200);
  EXPECT_EQ(closed.Json()["state"], "SESSION_CLOSED");
  reader.join();
  EXPECT_EQ(close_reason, "closed normally") << "the WebSocket closes with the session";
  ASSERT_EQ(live.size(), 41u) << "40 results and the refused frame set, live";
  for (int f = 0; f < 40; ++f) EXPECT_EQ(live[f]["frame"], std::to_string(f));
  EXPECT_TRUE(live[40].contains("error"));
}

// Frame uploads waiting for their results (and for room in a full queue)
// hold no HTTP worker: with 40 uploads in flight on a session whose queue
// takes 2, a read of the session is still answered before most of them. (A
// blocking handler held all 4 workers until its result was stored, and the
// read queued behind every upload.)
TEST_F(HttpTest, UploadsWaitingForResultsHoldNoWorker) {
  const StudioRecording& rec = Recording();
  pb::CreateSessionRequest create = rec.SessionRequest("many uploads");
  create.mutable_options()->set_queue_depth(2);
  Reply created = Call(port_, http::verb::post, "/v1/sessions", ToJson(create));
  ASSERT_EQ(created.status, 200) << created.body;
  const std::string id = created.Json()["id"];
  pb::BackgroundUpload up;
  for (const pb::FrameSet& fs : rec.Background()) *up.add_frame_sets() = fs;
  ASSERT_EQ(Call(port_, http::verb::post, "/v1/sessions/" + id + "/background", ToJson(up)).status, 200);

  constexpr int kUploads = 40;
  // Written one after another (so they arrive, and are accepted, in frame
  // order, each a real frame to process), each on its own connection; the
  // answers are read on a thread each.
  net::io_context ioc;
  std::vector<std::unique_ptr<beast::tcp_stream>> streams;
  for (int f = 0; f < kUploads; ++f) {
    auto st = std::make_unique<beast::tcp_stream>(ioc);
    st->connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port_)));
    http::request<http::string_body> req{http::verb::post, "/v1/sessions/" + id + "/frames", 11};
    req.set(http::field::host, "127.0.0.1");
    req.set(http::field::authorization, std::string("Bearer ") + kToken);
    req.set(http::field::content_type, "application/json");
    req.body() = ToJson(rec.FrameSet(f));
    req.prepare_payload();
    http::write(*st, req);
    streams.push_back(std::move(st));
  }
  std::atomic<int> answered{0};
  std::vector<int> status(kUploads, 0);
  std::vector<std::thread> uploads;
  for (int f = 0; f < kUploads; ++f) {
    uploads.emplace_back([&, f] {
      beast::flat_buffer buf;
      http::response<http::string_body> res;
      beast::error_code ec;
      http::read(*streams[f], buf, res, ec);
      if (!ec) status[f] = static_cast<int>(res.result_int());
      answered.fetch_add(1);
    });
  }
  Reply read = Call(port_, http::verb::get, "/v1/sessions/" + id);
  const int before = answered.load();
  for (std::thread& t : uploads) t.join();
  EXPECT_EQ(read.status, 200) << read.body;
  EXPECT_LT(before, kUploads * 3 / 4) << "the read waited behind the uploads";
  // Every upload got its own answer: a result (200), or 400 for a frame
  // index that reached the queue after a higher one (the bodies are parsed
  // on the 4 workers in parallel, so the order of the queue is not the
  // order of the writes).
  int results = 0;
  for (int f = 0; f < kUploads; ++f) {
    EXPECT_TRUE(status[f] == 200 || status[f] == 400) << "upload " << f << ": " << status[f];
    results += status[f] == 200;
  }
  EXPECT_GT(results, 0);
  Reply s = Call(port_, http::verb::get, "/v1/sessions/" + id);
  EXPECT_EQ(s.Json()["frames_processed"].get<std::string>(), std::to_string(kUploads));
}

// Keypoint frame sets as a client writes them in JSON: detections only, no
// image; skeletons back, hostile numbers refused with 400 and the reason.
TEST_F(HttpTest, KeypointFrameSetsInJson) {
  const StudioRecording& rec = Recording();
  Reply created = Call(port_, http::verb::post, "/v1/sessions", ToJson(rec.SessionRequest("keypoints")));
  ASSERT_EQ(created.status, 200) << created.body;
  const std::string id = created.Json()["id"].get<std::string>();
  const SyntheticDetector detector(rec.studio->rig(), {});
  auto body = [&](int f) {
    nlohmann::json fs = {{"frame", f}, {"timestamp_us", rec.timestamps[static_cast<size_t>(f)]}, {"views", nlohmann::json::array()}};
    for (const auto& view : detector.Detect(rec.truth[static_cast<size_t>(f)]).views) {
      nlohmann::json dets = nlohmann::json::array();
      for (const Detection2D& d : view) {
        nlohmann::json k = nlohmann::json::array();
        for (const Keypoint2D& p : d) k.push_back(p.x), k.push_back(p.y), k.push_back(p.confidence);
        dets.push_back({{"keypoints", k}});
      }
      fs["views"].push_back({{"detections", dets}});
    }
    return fs;
  };
  int people = 0;
  for (int f = 0; f < 8; ++f) {
    Reply r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", body(f).dump());
    ASSERT_EQ(r.status, 200) << r.body;
    people = static_cast<int>(r.Json().value("people", nlohmann::json::array()).size());
  }
  EXPECT_EQ(people, 2);
  nlohmann::json nan = body(8);
  for (auto& v : nan["views"])
    if (!v["detections"].empty()) {
      v["detections"][0]["keypoints"][0] = "NaN";  // protobuf's JSON takes it as a float
      break;
    }
  Reply r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", nan.dump());
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("not finite"), std::string::npos) << r.body;
  nlohmann::json conf = body(9);
  for (auto& v : conf["views"])
    if (!v["detections"].empty()) {
      v["detections"][0]["keypoints"][2] = 7;
      break;
    }
  r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", conf.dump());
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("confidence is outside [0, 1]"), std::string::npos) << r.body;
  r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", body(10).dump());
  EXPECT_EQ(r.status, 200) << r.body;
}

// The hybrid mode in JSON: images (base64 JPEG) with detections beside
// them; skeletons for both people, and a malformed detection beside the
// images refused with 400 before anything is decoded.
TEST_F(HttpTest, HybridFrameSetsInJson) {
  const StudioRecording& rec = Recording();
  Reply created = Call(port_, http::verb::post, "/v1/sessions", ToJson(rec.SessionRequest("hybrid")));
  ASSERT_EQ(created.status, 200) << created.body;
  const std::string id = created.Json()["id"].get<std::string>();
  pb::BackgroundUpload up;
  for (const pb::FrameSet& fs : rec.Background()) *up.add_frame_sets() = fs;
  ASSERT_EQ(Call(port_, http::verb::post, "/v1/sessions/" + id + "/background", ToJson(up)).status, 200);
  const SyntheticDetector detector(rec.studio->rig(), {});
  auto body = [&](int f) {
    pb::FrameSet fs = rec.FrameSet(f);
    const auto views = detector.Detect(rec.truth[static_cast<size_t>(f)]).views;
    for (size_t v = 0; v < views.size(); ++v)
      for (const Detection2D& d : views[v]) {
        pb::Detection* out = fs.mutable_views(static_cast<int>(v))->add_detections();
        for (const Keypoint2D& k : d) {
          out->add_keypoints(static_cast<float>(k.x));
          out->add_keypoints(static_cast<float>(k.y));
          out->add_keypoints(k.confidence);
        }
      }
    return fs;
  };
  int posed = 0;
  for (int f = 0; f < 12; ++f) {
    Reply r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", ToJson(body(f)));
    ASSERT_EQ(r.status, 200) << r.body.substr(0, 300);
    for (const auto& p : r.Json().value("people", nlohmann::json::array())) posed += !p["joints"].empty();
  }
  EXPECT_GT(posed, 12);
  pb::FrameSet bad = body(12);
  for (pb::View& v : *bad.mutable_views())
    if (v.detections_size() > 0) {
      v.mutable_detections(0)->set_keypoints(2, 7);
      break;
    }
  Reply r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", ToJson(bad));
  EXPECT_EQ(r.status, 400) << r.body.substr(0, 300);
  EXPECT_NE(r.body.find("confidence is outside [0, 1]"), std::string::npos) << r.body.substr(0, 300);
  r = Call(port_, http::verb::post, "/v1/sessions/" + id + "/frames", ToJson(body(13)));
  EXPECT_EQ(r.status, 200) << r.body.substr(0, 300);
}

TEST_F(HttpTest, BadRequestsGetTheRightStatus) {
  auto status = [&](http::verb m, const std::string& t, const std::string& body = "",
                    const std::string& token = kToken) { return Call(port_, m, t, body, token).status; };
  EXPECT_EQ(status(http::verb::get, "/healthz", "", ""), 200) << "health needs no token";
  EXPECT_EQ(status(http::verb::get, "/metrics", "", ""), 401);
  EXPECT_EQ(status(http::verb::get, "/v1/sessions", "", "wrong"), 401);
  Reply missing = Call(port_, http::verb::get, "/v1/sessions", "", "");
  EXPECT_EQ(missing.status, 401);
  EXPECT_EQ(missing.Json()["error"]["status"], "UNAUTHENTICATED");
  EXPECT_EQ(status(http::verb::get, "/metrics"), 200);
  EXPECT_EQ(status(http::verb::post, "/v1/sessions", R"({"rig": "cameras: ["})"), 400);
  EXPECT_EQ(status(http::verb::post, "/v1/sessions", R"({"no_such_field": 1})"), 400);
  EXPECT_EQ(status(http::verb::post, "/v1/sessions", "not json"), 400);
  EXPECT_EQ(status(http::verb::get, "/v1/sessions/77"), 404);
  EXPECT_EQ(status(http::verb::get, "/v1/sessions/abc"), 400);
  EXPECT_EQ(status(http::verb::get, "/v1/nothing"), 404);
  EXPECT_EQ(status(http::verb::delete_, "/v1/sessions"), 405);
  EXPECT_EQ(status(http::verb::get, "/v1/sessions/77/export?format=pdf"), 400);
  // A track that does not fit 32 bits is refused, not wrapped to track 1.
  EXPECT_EQ(status(http::verb::get, "/v1/sessions/77/export?format=trc&track=4294967297"), 400);
  EXPECT_EQ(status(http::verb::get, "/v1/sessions/77/export?format=csv&track=-1"), 400);
  // Static files: served from web/, nothing outside it.
  Reply page = Call(port_, http::verb::get, "/live.html");
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(page.content_type.find("text/html"), std::string::npos);
  EXPECT_EQ(status(http::verb::get, "/../CMakeLists.txt"), 404);
  EXPECT_EQ(status(http::verb::get, "/%2e%2e/CMakeLists.txt"), 404);
  // A body over the limit (16 MB here) is refused before it is read whole.
  Reply big = Call(port_, http::verb::post, "/v1/sessions", std::string(17 << 20, ' '));
  EXPECT_EQ(big.status, 413);
  // The server is still fine.
  EXPECT_EQ(status(http::verb::get, "/v1/sessions"), 200);
  Reply api = Call(port_, http::verb::get, "/openapi.json");
  ASSERT_EQ(api.status, 200);
  for (const char* path : {"/v1/sessions", "/v1/sessions/{session_id}", "/v1/sessions/{session_id}/close",
                           "/v1/sessions/{session_id}/background", "/v1/sessions/{session_id}/frames",
                           "/v1/sessions/{session_id}/live", "/v1/sessions/{session_id}/tracks",
                           "/v1/sessions/{session_id}/tracks/{track}/poses", "/v1/sessions/{session_id}/presence",
                           "/v1/sessions/{session_id}/events", "/v1/sessions/{session_id}/export",
                           "/healthz", "/metrics"}) {
    EXPECT_TRUE(api.Json()["paths"].contains(path)) << path << " is documented";
  }
}

}  // namespace
}  // namespace voxcap
