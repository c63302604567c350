// The hostile-client suite: the real voxcap-server binary, attacked over its
// real protocols (raw HTTP bytes on a TCP socket, WebSocket upgrades, gRPC
// with hand-made messages). Every attack of docs/security.md has a test here;
// after each, the server must still be alive and must answer a good client.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "pipeline/codec/codec.h"
#include "pipeline/geometry/rig.h"
#include "core/text.h"
#include "proto/voxcap.grpc.pb.h"
#include "tests/raw_http.h"
#include "tests/server_process.h"
#include "tests/small_rig.h"

namespace voxcap {
namespace {

namespace pb = ::voxcap::v1;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr char kToken[] = "hostile-test-token";

std::string Bearer() { return std::string("Authorization: Bearer ") + kToken + "\r\n"; }

// ---------------------------------------------------------------- fixtures

std::string GoodJpeg() {
  const std::string j = SmallJpeg();
  EXPECT_FALSE(j.empty());
  return j;
}

// A JPEG whose SOF0 header claims `w` x `h` (the scan data is the original's).
std::string JpegClaiming(int w, int h) {
  std::string j = GoodJpeg();
  for (size_t i = 2; i + 9 < j.size(); ++i) {
    if (static_cast<unsigned char>(j[i]) == 0xFF && static_cast<unsigned char>(j[i + 1]) == 0xC0) {
      j[i + 5] = static_cast<char>(h >> 8);
      j[i + 6] = static_cast<char>(h & 255);
      j[i + 7] = static_cast<char>(w >> 8);
      j[i + 8] = static_cast<char>(w & 255);
      return j;
    }
  }
  ADD_FAILURE() << "no SOF0 marker";
  return j;
}

class Hostile : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("voxcap_hostile_" + std::to_string(getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_ / "web" / "sub");
    std::ofstream(*dir_ / "web" / "index.html") << "<html>voxcap</html>";
    std::ofstream(*dir_ / "web" / "sub" / "a.js") << "export const a = 1;";
    std::ofstream(*dir_ / "secret.txt") << "SECRET-OUTSIDE-THE-ROOT";
    std::ofstream(*dir_ / "web" / ".hidden") << "hidden";
    fs::create_symlink(*dir_ / "secret.txt", *dir_ / "web" / "link.txt");
    fs::create_directory_symlink("/etc", *dir_ / "web" / "etc");
    server_ = new ServerProcess;
    const Status s = server_->Start({"--db", (*dir_ / "hostile.db").string(), "--codebook", "",
                                     "--web-root", (*dir_ / "web").string(), "--token", kToken,
                                     "--http-connections", "64", "--http-header-timeout-ms", "1500",
                                     "--max-streams", "12", "--grpc-threads", "3",
                                     "--stream-idle-ms", "1500"});
    ASSERT_TRUE(s.ok()) << s.ToString();
    auto ch = grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials());
    stub_ = pb::Capture::NewStub(ch).release();
  }
  static void TearDownTestSuite() {
    delete stub_;
    delete server_;
    fs::remove_all(*dir_);
    delete dir_;
  }

  // The server answers a good client on both protocols.
  static void ExpectAlive() {
    ASSERT_TRUE(server_->running());
    EXPECT_EQ(Get(server_->http_port(), "/healthz").status, 200);
    grpc::ClientContext c;
    Authorize(&c);
    pb::ListSessionsResponse out;
    const grpc::Status s = stub_->ListSessions(&c, pb::ListSessionsRequest(), &out);
    EXPECT_TRUE(s.ok()) << s.error_message();
  }
  static void Authorize(grpc::ClientContext* c) {
    c->AddMetadata("authorization", std::string("Bearer ") + kToken);
    c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  }
  static grpc::Status Create(const pb::CreateSessionRequest& r, pb::Session* out) {
    grpc::ClientContext c;
    Authorize(&c);
    return stub_->CreateSession(&c, r, out);
  }
  static grpc::Status CreateWithRig(const std::string& rig, pb::Session* out, const std::string& format = "") {
    pb::CreateSessionRequest r;
    r.set_rig(rig);
    r.set_rig_format(format);
    return Create(r, out);
  }
  static grpc::Status Background(int64_t session, const std::vector<std::string>& jpegs) {
    grpc::ClientContext c;
    Authorize(&c);
    pb::BackgroundSummary sum;
    auto w = stub_->UploadBackground(&c, &sum);
    pb::FrameSet f;
    f.set_session_id(session);
    for (const std::string& j : jpegs) f.add_views()->set_jpeg(j);
    w->Write(f);
    w->WritesDone();
    return w->Finish();
  }

  static fs::path* dir_;
  static ServerProcess* server_;
  static pb::Capture::Stub* stub_;
};
fs::path* Hostile::dir_ = nullptr;
ServerProcess* Hostile::server_ = nullptr;
pb::Capture::Stub* Hostile::stub_ = nullptr;

// ------------------------------------------------------- 1. no file read

TEST_F(Hostile, StaticFilesNeverLeaveTheWebRoot) {
  const int port = server_->http_port();
  ASSERT_EQ(Get(port, "/index.html", Bearer()).status, 200);
  ASSERT_EQ(Get(port, "/sub/a.js", Bearer()).status, 200);
  ASSERT_EQ(Get(port, "/sub/", Bearer()).status, 404);  // no index.html there
  for (const std::string target :
       {"/%2fetc%2fpasswd", "/..%2f..%2f..%2f..%2fetc%2fpasswd", "/%2Fproc%2Fself%2Fcmdline",
        "/../../../../etc/passwd", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/sub/..%2f..%2fsecret.txt",
        "/sub%2f..%2f..%2fsecret.txt", "/..%5c..%5csecret.txt", "/index.html%00.png", "/link.txt",
        "/etc/passwd", "/.hidden", "/%2e%2e", "/./index.html/../../secret.txt",
        "//etc/passwd", "/%252e%252e/secret.txt", "/%c0%af%c0%afetc%c0%afpasswd"}) {
    for (const std::string& auth : {Bearer(), std::string()}) {
      const RawReply r = Get(port, target, auth);
      EXPECT_TRUE(r.status == 404 || r.status == 401) << target << " -> " << r.status;
      EXPECT_EQ(r.body.find("root:"), std::string::npos) << target;
      EXPECT_EQ(r.body.find("SECRET-OUTSIDE"), std::string::npos) << target;
      EXPECT_EQ(r.body.find(kToken), std::string::npos) << target;
      EXPECT_TRUE(nlohmann::json::accept(r.body)) << target << ": " << r.body;
    }
  }
  ExpectAlive();
}

// ------------------------------------------------ 2. no crash from bytes

TEST_F(Hostile, InvalidUtf8InPathsQueriesAndNamesNeverCrashes) {
  const int port = server_->http_port();
  const std::string upgrade =
      "Connection: Upgrade\r\nUpgrade: websocket\r\nSec-WebSocket-Version: 13\r\n"
      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n";
  struct Case {
    std::string target, headers;
  };
  const std::vector<Case> cases = {
      {"/\xff", upgrade},
      {"/\xff", upgrade + Bearer()},
      {"/v1/sessions/%ff/live", upgrade + Bearer()},
      {"/v1/sessions/%ff", Bearer()},
      {"/v1/sessions/%ff", ""},
      {"/v1/sessions/1/tracks/%ff/poses", Bearer()},
      {"/v1/sessions/1/export?format=%ff", Bearer()},
      {"/v1/sessions/1/tracks/1/poses?page_token=%ff%fe&from_us=%ff", Bearer()},
      {"/v1/%ff%c0%80", Bearer()},
      {"/\xc0\xaf\xff", Bearer()},
      {"/v1/sessions/1/export?format=%0d%0aX-Injected:%20yes", Bearer()},
  };
  for (const Case& c : cases) {
    const RawReply r = Raw(port, "GET " + c.target + " HTTP/1.1\r\nHost: x\r\n" + c.headers + "Connection: close\r\n\r\n");
    EXPECT_GE(r.status, 400) << Printable(c.target);
    EXPECT_LT(r.status, 500) << Printable(c.target);
    EXPECT_TRUE(IsValidUtf8(r.body)) << Printable(c.target);
    EXPECT_TRUE(nlohmann::json::accept(r.body)) << Printable(c.target) << ": " << r.body;
    EXPECT_FALSE(r.HasHeader("x-injected")) << Printable(c.target);
    ASSERT_TRUE(server_->running()) << "killed by " << Printable(c.target);
  }
  // A session name with invalid UTF-8 over the JSON mirror, and a NUL / a
  // control character / 10 MB over gRPC: refused, nothing stored.
  const std::string rig = nlohmann::json(SmallRigYaml()).dump();
  for (const std::string& name : {std::string("bad \xff name"), std::string("\xc0\x80")}) {
    const std::string body = "{\"name\":\"" + name + "\",\"rig\":" + rig + "}";
    const RawReply r = Raw(port, "POST /v1/sessions HTTP/1.1\r\nHost: x\r\n" + Bearer() +
                                     "Content-Type: application/json\r\nContent-Length: " +
                                     std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body);
    EXPECT_EQ(r.status, 400) << r.body;
    EXPECT_TRUE(nlohmann::json::accept(r.body)) << r.body;
  }
  for (const std::string& name : {std::string("a\0b", 3), std::string("line\nbreak"),
                                  std::string(10 << 20, 'n')}) {
    pb::CreateSessionRequest req;
    req.set_name(name);
    req.set_rig(SmallRigYaml());
    pb::Session out;
    EXPECT_EQ(Create(req, &out).error_code(), grpc::StatusCode::INVALID_ARGUMENT) << name.size();
  }
  grpc::ClientContext c;
  Authorize(&c);
  pb::ListSessionsResponse all;
  ASSERT_TRUE(stub_->ListSessions(&c, pb::ListSessionsRequest(), &all).ok());
  for (const pb::Session& s : all.sessions()) EXPECT_TRUE(CheckName(s.name(), 256).empty() || s.name().empty());
  ExpectAlive();
}

// --------------------------------------------- 3. parsers and arithmetic

TEST_F(Hostile, DeepRigsAndOverflowingVolumesAreRefused) {
  pb::Session out;
  // 60,000 deep in YAML flow style (120 KB), 70,000 deep in JSON, and block
  // styles nested past the limit.
  std::string yaml = "cameras: " + std::string(60000, '[') + std::string(60000, ']') + "\n";
  EXPECT_EQ(CreateWithRig(yaml, &out, "yaml").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  std::string json = "{\"cameras\": " + std::string(70000, '[') + std::string(70000, ']') + "}";
  EXPECT_EQ(CreateWithRig(json, &out, "json").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  std::string dashes = "cameras:\n  ";
  for (int i = 0; i < 5000; ++i) dashes += "- ";
  dashes += "x\n";
  EXPECT_EQ(CreateWithRig(dashes, &out, "yaml").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  std::string block = "cameras:\n";
  for (int i = 1; i < 400; ++i) block += std::string(i, ' ') + "k" + std::to_string(i) + ":\n";
  EXPECT_EQ(CreateWithRig(block, &out, "yaml").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // Volume dims whose product wraps to 0.
  pb::CreateSessionRequest r;
  r.set_rig(SmallRigYaml());
  pb::Volume* v = r.mutable_volume();
  for (double x : {0.0, 0.0, 0.0}) v->add_min_corner(x);
  v->set_voxel_size(0.01);
  for (int d : {2097152, 2097152, 4194304}) v->add_dims(d);
  const grpc::Status s = Create(r, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  // A camera 99999999999 pixels wide; two cameras with one name.
  std::string wide = SmallRigYaml(1);
  wide.replace(wide.find("image_width: 64"), 15, "image_width: 99999999999");
  EXPECT_EQ(CreateWithRig(wide, &out).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(CreateWithRig(SmallRigYaml(2, "c0"), &out).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  ExpectAlive();
}

// ---------------------------------------------- 4. no decoder poisoning

TEST_F(Hostile, ABadJpegNeverPoisonsTheNextOne) {
  pb::Session a, b;
  ASSERT_TRUE(CreateWithRig(SmallRigYaml(), &a).ok());
  const std::string good = GoodJpeg();
  std::string header_only = good.substr(0, 300);
  for (const std::string& bad : {JpegClaiming(65535, 65535), JpegClaiming(0, 0),
                                 std::string("\xff\xd8\xff\xd8\xff\xd8"), std::string(1, '\xff')}) {
    // Several times, so the bad image lands on every worker thread.
    for (int k = 0; k < 4; ++k) {
      const grpc::Status s = Background(a.id(), {bad, bad});
      EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
    }
  }
  // A header-only JPEG: libjpeg pads what is missing (a warning), so it may
  // be accepted as a grey frame; what matters is the decoder after it.
  for (int k = 0; k < 4; ++k) {
    const grpc::StatusCode code = Background(a.id(), {header_only, header_only}).error_code();
    EXPECT_TRUE(code == grpc::StatusCode::INVALID_ARGUMENT || code == grpc::StatusCode::OK) << code;
  }
  // Good images decode afterwards, in this session and a new one.
  for (int k = 0; k < 4; ++k) {
    const grpc::Status s = Background(a.id(), {good, good});
    EXPECT_TRUE(s.ok()) << s.error_message();
  }
  ASSERT_TRUE(CreateWithRig(SmallRigYaml(), &b).ok());
  const grpc::Status s = Background(b.id(), {good, good});
  EXPECT_TRUE(s.ok()) << s.error_message();
  ExpectAlive();
}

// -------------------------------------------------- 5. header injection

TEST_F(Hostile, TheTokenCookieNeverCarriesClientBytes) {
  const int port = server_->http_port();
  RawReply r = Get(port, "/index.html?token=x%0d%0aX-Injected:%20yes", Bearer());
  EXPECT_EQ(r.status, 200);
  EXPECT_FALSE(r.HasHeader("x-injected")) << r.head;
  EXPECT_FALSE(r.HasHeader("set-cookie")) << r.head;  // not the server's token: no cookie
  r = Get(port, "/index.html?token=" + std::string(kToken) + "%0d%0aX-Injected:%20yes", Bearer());
  EXPECT_FALSE(r.HasHeader("x-injected")) << r.head;
  EXPECT_FALSE(r.HasHeader("set-cookie")) << r.head;
  r = Get(port, std::string("/index.html?token=") + kToken);
  EXPECT_EQ(r.status, 200);
  EXPECT_NE(r.head.find(std::string("Set-Cookie: voxcap_token=") + kToken + "; Path=/; HttpOnly; SameSite=Strict\r\n"),
            std::string::npos)
      << r.head;
  // The cookie authenticates by itself.
  EXPECT_EQ(Get(port, "/v1/sessions", std::string("Cookie: voxcap_token=") + kToken + "\r\n").status, 200);
  EXPECT_EQ(Get(port, "/v1/sessions", "Cookie: voxcap_token=wrong\r\n").status, 401);
}

// ------------------------------------------------------- 6. no lock-out

TEST_F(Hostile, IdleConnectionsNeverLockOutHealthChecks) {
  const int port = server_->http_port();
  std::vector<int> idle;
  for (int i = 0; i < 300; ++i) {  // the server's cap in this suite is 64
    const int fd = Connect(port);
    if (fd >= 0) idle.push_back(fd);
    if (i % 3 == 0 && fd >= 0) static_cast<void>(write(fd, "GET / HT", 8));  // slow senders too
  }
  const auto t0 = Clock::now();
  const RawReply r = Get(port, "/healthz");
  const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  EXPECT_EQ(r.status, 200);
  EXPECT_LT(ms, 1000) << "health check waited behind idle connections";
  EXPECT_EQ(Get(port, "/v1/sessions", Bearer()).status, 200);
  for (int fd : idle) close(fd);
  // An idle connection is closed by the server after the header timeout (1.5 s here).
  const int fd = Connect(port);
  const auto t1 = Clock::now();
  const std::string got = ReadAll(fd, 10000);
  const double closed_after = std::chrono::duration<double>(Clock::now() - t1).count();
  close(fd);
  EXPECT_TRUE(got.empty());
  EXPECT_LT(closed_after, 6.0);
  EXPECT_GT(closed_after, 1.0);
}

// Threads of a process now (/proc/<pid>/status).
int ThreadCount(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("Threads:", 0) == 0) return std::stoi(line.substr(8));
  }
  return -1;
}

TEST_F(Hostile, IdleGrpcStreamsAreCappedAndReaped) {
  pb::Session s;
  ASSERT_TRUE(CreateWithRig(SmallRigYaml(), &s).ok());
  const int threads_before = ThreadCount(server_->pid());
  // 40 frame streams and background uploads that never send: at most 12
  // are taken (this suite's cap), the rest are refused, and unary calls and
  // health checks still answer.
  struct Open {
    grpc::ClientContext c;
    std::unique_ptr<grpc::ClientReaderWriter<pb::FrameSet, pb::FrameResult>> rw;
    pb::BackgroundSummary summary;
    std::unique_ptr<grpc::ClientWriter<pb::FrameSet>> upload;
    grpc::Status Finish() { return rw ? rw->Finish() : upload->Finish(); }
  };
  std::vector<std::unique_ptr<Open>> open;
  for (int i = 0; i < 40; ++i) {
    auto o = std::make_unique<Open>();
    Authorize(&o->c);
    if (i % 2 == 0) {
      o->rw = stub_->StreamFrames(&o->c);
    } else {
      o->upload = stub_->UploadBackground(&o->c, &o->summary);
    }
    open.push_back(std::move(o));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ExpectAlive();
  // 60 unary calls at once on 3 workers (this suite's --grpc-threads): they
  // wait their turn, none is refused.
  std::atomic<int> answered{0};
  std::vector<std::thread> burst;
  for (int t = 0; t < 6; ++t) {
    burst.emplace_back([&] {
      for (int i = 0; i < 10; ++i) {
        grpc::ClientContext c;
        Authorize(&c);
        pb::ListSessionsResponse all;
        answered += stub_->ListSessions(&c, pb::ListSessionsRequest(), &all).ok();
      }
    });
  }
  for (std::thread& t : burst) t.join();
  EXPECT_EQ(answered.load(), 60);
  // The 12 open calls hold no thread each (gRPC's callback API: a call is a
  // reactor, not a blocked thread); a few more for gRPC's own pools.
  const int threads_open = ThreadCount(server_->pid());
  std::printf("server threads: %d before, %d with 12 open calls\n", threads_before, threads_open);
  EXPECT_GT(threads_before, 0);
  EXPECT_LT(threads_open - threads_before, 8) << threads_before << " threads before, " << threads_open << " with the calls";
  // Every idle call ends without the client doing anything: refused at
  // once, or cancelled by the server once idle for 1.5 s.
  int exhausted = 0, cancelled = 0;
  const auto t0 = Clock::now();
  for (auto& o : open) {
    const grpc::Status st = o->Finish();
    exhausted += st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
    cancelled += st.error_code() == grpc::StatusCode::CANCELLED;
  }
  EXPECT_GE(exhausted, 40 - 12);
  EXPECT_GE(cancelled, 1);
  EXPECT_EQ(exhausted + cancelled, 40);
  EXPECT_GT(std::chrono::duration<double>(Clock::now() - t0).count(), 1.0);
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 20.0);
  ExpectAlive();
}

// ------------------------------------------------------------ 9. smaller

TEST_F(Hostile, MethodsHeadAndNotFound) {
  const int port = server_->http_port();
  RawReply r = Get(port, "/index.html", Bearer(), "HEAD");
  EXPECT_EQ(r.status, 200);
  EXPECT_NE(r.head.find("Content-Length: 19\r\n"), std::string::npos) << r.head;
  EXPECT_TRUE(r.body.empty()) << r.body;
  EXPECT_EQ(Get(port, "/metrics", Bearer(), "POST").status, 405);
  EXPECT_EQ(Get(port, "/healthz", "", "DELETE").status, 405);
  EXPECT_EQ(Get(port, "/openapi.json", Bearer(), "PUT").status, 405);
  EXPECT_EQ(Get(port, "/metrics", Bearer()).status, 200);
  // Oversized headers: 431, not a dropped connection.
  r = Get(port, "/healthz", "X-Big: " + std::string(64 << 10, 'a') + "\r\n");
  EXPECT_EQ(r.status, 431);
  // A track with no poses is NOT_FOUND, as documented.
  pb::Session s;
  ASSERT_TRUE(CreateWithRig(SmallRigYaml(), &s).ok());
  grpc::ClientContext c;
  Authorize(&c);
  pb::GetPosesRequest req;
  req.set_session_id(s.id());
  req.set_track(7);
  pb::GetPosesResponse out;
  EXPECT_EQ(stub_->GetPoses(&c, req, &out).error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(Get(port, "/v1/sessions/" + std::to_string(s.id()) + "/tracks/7/poses", Bearer()).status, 404);
}

// ------------------------------------------ 9. unparsable stream messages

// A FrameSet stream of raw bytes, as a client that sends anything would.
class RawStream {
 public:
  RawStream(const std::string& address, const std::string& method)
      : channel_(grpc::CreateChannel(address, grpc::InsecureChannelCredentials())) {
    ctx_.AddMetadata("authorization", std::string("Bearer ") + kToken);
    ctx_.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    rw_.reset(grpc::internal::ClientReaderWriterFactory<grpc::ByteBuffer, grpc::ByteBuffer>::Create(
        channel_.get(), grpc::internal::RpcMethod(method.c_str(), grpc::internal::RpcMethod::BIDI_STREAMING),
        &ctx_));
  }
  bool Write(const std::string& bytes) {
    grpc::Slice slice(bytes);
    grpc::ByteBuffer b(&slice, 1);
    return rw_->Write(b);
  }
  // Half-closes, reads every reply, returns the status.
  grpc::Status Finish(int* replies) {
    rw_->WritesDone();
    grpc::ByteBuffer b;
    *replies = 0;
    while (rw_->Read(&b)) ++*replies;
    return rw_->Finish();
  }

 private:
  std::shared_ptr<grpc::Channel> channel_;
  grpc::ClientContext ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>> rw_;
};

pb::FrameSet MaskFrameSet(int64_t session, int64_t frame) {
  pb::FrameSet f;
  f.set_session_id(session);
  f.set_frame(frame);
  f.set_timestamp_us(frame * 33333);
  for (int v = 0; v < 2; ++v) {
    pb::Mask* m = f.add_views()->mutable_mask();
    m->set_width(64);
    m->set_height(48);
    m->set_bits(std::string(8 * 48, '\0'));
  }
  return f;
}

TEST_F(Hostile, UnparsableMessagesEndStreamsAndUploadsWithInvalidArgument) {
  pb::Session a;
  ASSERT_TRUE(CreateWithRig(SmallRigYaml(), &a).ok());
  // A length-delimited field whose length runs past the message's end.
  const std::string broken("\x22\x40views", 7);
  pb::FrameSet probe;
  ASSERT_FALSE(probe.ParseFromString(broken)) << "the bytes must really be unparsable";
  {
    RawStream s(server_->address(), "/voxcap.v1.Capture/StreamFrames");
    ASSERT_TRUE(s.Write(MaskFrameSet(a.id(), 0).SerializeAsString()));
    s.Write(broken);
    s.Write(MaskFrameSet(a.id(), 1).SerializeAsString());  // never read: the stream ended
    int replies = 0;
    const grpc::Status st = s.Finish(&replies);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find("message 2 of the stream is not a FrameSet"), std::string::npos)
        << st.error_message();
    EXPECT_EQ(replies, 1) << "the good frame set before it is answered";
  }
  {
    RawStream s(server_->address(), "/voxcap.v1.Capture/UploadBackground");
    s.Write(broken);
    int replies = 0;
    const grpc::Status st = s.Finish(&replies);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find("message 1"), std::string::npos) << st.error_message();
    EXPECT_EQ(replies, 0);
  }
  // The session takes the next good stream.
  {
    RawStream s(server_->address(), "/voxcap.v1.Capture/StreamFrames");
    ASSERT_TRUE(s.Write(MaskFrameSet(a.id(), 2).SerializeAsString()));
    int replies = 0;
    const grpc::Status st = s.Finish(&replies);
    EXPECT_TRUE(st.ok()) << st.error_message();
    EXPECT_EQ(replies, 1);
  }
  ExpectAlive();
}

TEST(HostileStart, HostNamesThatLookLikeLoopbackNeedAToken) {
  int code = 0;
  const std::string out = ServerProcess::RunToExit(
      {"--db", "/tmp/voxcap_hostile_start.db", "--grpc", "127.attacker.example:0", "--http", ""}, &code);
  EXPECT_NE(code, 0);
  EXPECT_NE(out.find("without an API token"), std::string::npos) << out;
  const std::string bad_token = ServerProcess::RunToExit(
      {"--db", "/tmp/voxcap_hostile_start.db", "--grpc", "127.0.0.1:0", "--http", "127.0.0.1:0", "--token",
       "a;b\r\nX: y"},
      &code);
  EXPECT_NE(code, 0);
  EXPECT_NE(bad_token.find("token"), std::string::npos) << bad_token;
}

}  // namespace
}  // namespace voxcap
