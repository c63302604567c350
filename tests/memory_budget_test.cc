// The memory budget against the real server binary: a server given 1 GiB
// is sent what once took it past 4 GB (sessions at the documented limits,
// many sessions, background uploads of large raw frames, a flood of large
// HTTP bodies, frame sets in every queue), and its peak resident set (the
// kernel's VmHWM) must stay within the budget while it refuses what does
// not fit with RESOURCE_EXHAUSTED / 429 and keeps serving what does.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "proto/voxcap.grpc.pb.h"
#include "tests/raw_http.h"
#include "tests/server_process.h"
#include "tests/small_rig.h"
#include "tests/sanitizers.h"

namespace voxcap {
namespace {

namespace pb = ::voxcap::v1;
namespace fs = std::filesystem;

constexpr int64_t kBudget = int64_t{1} << 30;

// VmHWM of a process (peak resident set), bytes.
int64_t PeakResident(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (f >> key) {
    if (key == "VmHWM:") {
      int64_t kb = 0;
      f >> kb;
      return kb * 1024;
    }
    f.ignore(1 << 12, '\n');
  }
  return -1;
}

// A rig of `cameras` cameras of w x h around a volume of `dims`.
std::string Rig(int cameras, int w, int h, int dx, int dy, int dz) {
  std::string y = "cameras:\n";
  for (int c = 0; c < cameras; ++c) {
    y += "  - name: c" + std::to_string(c) + "\n    image_width: " + std::to_string(w) +
         "\n    image_height: " + std::to_string(h) + "\n    camera_matrix: [" + std::to_string(w) + ", 0, " +
         std::to_string(w / 2) + ", 0, " + std::to_string(w) + ", " + std::to_string(h / 2) +
         ", 0, 0, 1]\n    rotation_matrix: [1, 0, 0, 0, 0, -1, 0, 1, 0]\n    translation_vector: [" +
         std::to_string(0.1 * c) + ", 1, 4]\n";
  }
  y += "volume:\n  min_corner: [-1, -1, 0]\n  voxel_size: 0.02\n  dims: [" + std::to_string(dx) + ", " +
       std::to_string(dy) + ", " + std::to_string(dz) + "]\n";
  return y;
}

class Budget : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("voxcap_budget_" + std::to_string(getpid()));
    fs::create_directories(dir_);
    ASSERT_TRUE(server_.Start({"--db", (dir_ / "b.db").string(), "--codebook", "", "--memory-budget", "1G",
                               "--max-sessions", "64"})
                    .ok());
    stub_ = pb::Capture::NewStub(grpc::CreateChannel(server_.address(), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    server_.Kill(SIGKILL);
    fs::remove_all(dir_);
  }
  grpc::Status Create(const std::string& rig, pb::Session* out) {
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    pb::CreateSessionRequest r;
    r.set_rig(rig);
    return stub_->CreateSession(&c, r, out);
  }
  void CheckPeak() {
    const int64_t peak = PeakResident(server_.pid());
    std::printf("peak resident set %.1f MiB of a %.0f MiB budget\n", peak / 1048576.0, kBudget / 1048576.0);
    EXPECT_GT(peak, 0);
    // Under TSan the resident set includes its shadow memory (several times
    // the application's): the refusals are still checked, the peak is not.
    if (!kThreadSanitized) {
      EXPECT_LE(peak, kBudget);
    }
  }

  fs::path dir_;
  ServerProcess server_;
  std::unique_ptr<pb::Capture::Stub> stub_;
};

TEST_F(Budget, SessionsAtTheLimitsAreRefusedAtOnceAndTheRestFit) {
  pb::Session s;
  // 64 cameras around 16 Mi voxels: once 4.3 GB and 40 s; now refused
  // before anything is built.
  const auto t0 = std::chrono::steady_clock::now();
  grpc::Status st = Create(Rig(64, 640, 480, 256, 256, 256), &s);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
  EXPECT_NE(st.error_message().find("memory budget"), std::string::npos) << st.error_message();
  EXPECT_LT(secs, 5.0);
  // Sessions of ~60 MiB each until the budget is spent: some fit, the rest
  // are refused, and the process never passes the budget.
  int created = 0, refused = 0;
  for (int i = 0; i < 40; ++i) {
    st = Create(Rig(4, 640, 480, 100, 100, 100), &s);
    if (st.ok()) ++created;
    else if (st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) ++refused;
    else ADD_FAILURE() << st.error_message();
  }
  std::printf("%d sessions created, %d refused\n", created, refused);
  const RawReply m = Get(server_.http_port(), "/metrics");
  EXPECT_NE(m.body.find("voxcap_memory_budget_bytes " + std::to_string(kBudget) + "\n"), std::string::npos);
  EXPECT_NE(m.body.find("voxcap_memory_reserved_bytes "), std::string::npos);
  EXPECT_GT(created, 0);
  EXPECT_GT(refused, 0);
  CheckPeak();
}

TEST_F(Budget, LargeBackgroundUploadsAreChargedAsTheyArrive) {
  pb::Session s;
  const grpc::Status created = Create(Rig(2, 1920, 1080, 40, 40, 40), &s);
  ASSERT_TRUE(created.ok()) << created.error_message();
  // 100 frame sets of 2 raw full-HD views: 1.2 GB decoded; refused partway.
  grpc::ClientContext c;
  pb::BackgroundSummary sum;
  auto w = stub_->UploadBackground(&c, &sum);
  pb::FrameSet f;
  f.set_session_id(s.id());
  for (int v = 0; v < 2; ++v) {
    pb::RawImage* raw = f.add_views()->mutable_raw();
    raw->set_width(1920);
    raw->set_height(1080);
    raw->set_format(pb::PIXEL_BGR8);
    raw->set_data(std::string(size_t{1920} * 1080 * 3, '\x40'));
  }
  int sent = 0;
  for (; sent < 100; ++sent) {
    if (!w->Write(f)) break;
  }
  w->WritesDone();
  const grpc::Status st = w->Finish();
  std::printf("background: %d frame sets written before the server ended the upload\n", sent);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
  CheckPeak();
  // The budget came back: a small session and its upload still work.
  pb::Session small;
  ASSERT_TRUE(Create(SmallRigYaml(), &small).ok());
  grpc::ClientContext c2;
  auto w2 = stub_->UploadBackground(&c2, &sum);
  pb::FrameSet g;
  g.set_session_id(small.id());
  for (int v = 0; v < 2; ++v) g.add_views()->set_jpeg(SmallJpeg());
  w2->Write(g);
  w2->WritesDone();
  EXPECT_TRUE(w2->Finish().ok());
}

TEST_F(Budget, AFloodOfLargeHttpBodiesIsRefusedBeforeItIsRead) {
  // 40 connections each announcing a 60 MiB body (2.4 GB in all): the
  // bodies are charged from their headers; those past the budget get 429.
  const int port = server_.http_port();
  std::vector<int> fds;
  int refused = 0;
  for (int i = 0; i < 40; ++i) {
    const int fd = Connect(port);
    ASSERT_GE(fd, 0);
    const std::string head =
        "POST /v1/sessions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: " +
        std::to_string(60 << 20) + "\r\n\r\n";
    static_cast<void>(write(fd, head.data(), head.size()));
    fds.push_back(fd);
  }
  // Those admitted are fed their bodies; the refused answer at once.
  std::string chunk(1 << 20, ' ');
  for (int fd : fds) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 200) > 0) {
      const RawReply r = ParseReply(ReadAll(fd, 2000));
      if (r.status == 429) ++refused;
      continue;
    }
    for (int k = 0; k < 60; ++k) {
      if (write(fd, chunk.data(), chunk.size()) < 0) break;
    }
  }
  for (int fd : fds) close(fd);
  std::printf("http: %d of 40 large bodies refused\n", refused);
  EXPECT_GT(refused, 0);
  EXPECT_EQ(Get(port, "/healthz").status, 200);
  CheckPeak();
}

}  // namespace
}  // namespace voxcap
