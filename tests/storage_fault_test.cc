// Storage faults against the real server binary: a disk that fills up and
// is freed (a small tmpfs), a database that is read-only at start, deleted
// while running, held by another server, or whose -shm file cannot be
// written. The truth is the database file itself, read after the server is
// gone: every frame the server acknowledged as stored must be in it.
//
// Mounting needs root (CI runs as root); without it the test says so and
// skips.
#include <sqlite3.h>
#include <sys/mount.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "proto/voxcap.grpc.pb.h"
#include "tests/raw_http.h"
#include "tests/server_process.h"
#include "tests/small_rig.h"

namespace voxcap {
namespace {

namespace pb = ::voxcap::v1;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// A tmpfs of `mb` MiB mounted for the test's lifetime.
class TmpMount {
 public:
  explicit TmpMount(int mb) {
    dir_ = fs::temp_directory_path() / ("voxcap_fault_" + std::to_string(getpid()) + "_" + std::to_string(++n_));
    fs::create_directories(dir_);
    const std::string opts = "size=" + std::to_string(mb) + "m";
    mounted_ = mount("tmpfs", dir_.c_str(), "tmpfs", 0, opts.c_str()) == 0;
  }
  ~TmpMount() {
    if (mounted_) umount2(dir_.c_str(), MNT_DETACH);
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  bool mounted() const { return mounted_; }
  const fs::path& dir() const { return dir_; }
  bool Remount(bool read_only) {
    return mount("tmpfs", dir_.c_str(), "tmpfs", MS_REMOUNT | (read_only ? MS_RDONLY : 0), nullptr) == 0;
  }

 private:
  static inline int n_ = 0;
  fs::path dir_;
  bool mounted_ = false;
};

// Fills the file system holding `dir` with a ballast file until it is full.
void Fill(const fs::path& file) {
  std::FILE* f = std::fopen(file.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::vector<char> block(1 << 16, 'x');
  while (std::fwrite(block.data(), 1, block.size(), f) == block.size()) {
  }
  std::fclose(f);
}

// The frames the database file holds for a session.
std::set<int64_t> StoredFrames(const fs::path& db, int64_t session) {
  std::set<int64_t> out;
  sqlite3* h = nullptr;
  EXPECT_EQ(sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(h, "SELECT frame FROM frames WHERE session = ?1", -1, &st, nullptr), SQLITE_OK);
  sqlite3_bind_int64(st, 1, session);
  while (sqlite3_step(st) == SQLITE_ROW) out.insert(sqlite3_column_int64(st, 0));
  sqlite3_finalize(st);
  sqlite3_close(h);
  return out;
}

std::string IntegrityCheck(const fs::path& db) {
  sqlite3* h = nullptr;
  sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(h, "PRAGMA integrity_check", -1, &st, nullptr);
  std::string r = sqlite3_step(st) == SQLITE_ROW ? reinterpret_cast<const char*>(sqlite3_column_text(st, 0)) : "?";
  sqlite3_finalize(st);
  sqlite3_close(h);
  return r;
}

// A client of one server: sessions, mask frame sets (no decoding, so the
// frames are cheap), health.
class Client {
 public:
  explicit Client(const std::string& address)
      : channel_(grpc::CreateChannel(address, grpc::InsecureChannelCredentials())),
        stub_(pb::Capture::NewStub(channel_)) {}

  grpc::Status Resume(int64_t session, pb::Session* out) {
    grpc::ClientContext c;
    pb::ResumeSessionRequest r;
    r.set_session_id(session);
    return stub_->ResumeSession(&c, r, out);
  }

  int64_t CreateSession() {
    grpc::ClientContext c;
    pb::CreateSessionRequest r;
    r.set_rig(SmallRigYaml());
    pb::Session s;
    const grpc::Status st = stub_->CreateSession(&c, r, &s);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return s.id();
  }

  // Streams frames [first, first + n); returns each frame's result: true =
  // acknowledged as stored, false = refused or not stored.
  std::vector<std::pair<int64_t, bool>> Stream(int64_t session, int64_t first, int n) {
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    auto rw = stub_->StreamFrames(&c);
    std::vector<std::pair<int64_t, bool>> out;
    std::thread reader([&] {
      pb::FrameResult r;
      while (rw->Read(&r)) out.emplace_back(r.frame(), !(r.has_error() && r.error().code() != 0));
    });
    for (int i = 0; i < n; ++i) {
      pb::FrameSet f;
      f.set_session_id(session);
      f.set_frame(first + i);
      f.set_timestamp_us((first + i) * 33333);
      for (int v = 0; v < 2; ++v) {
        pb::Mask* m = f.add_views()->mutable_mask();
        m->set_width(64);
        m->set_height(48);
        m->set_bits(std::string(8 * 48, '\0'));
      }
      if (!rw->Write(f)) break;
    }
    rw->WritesDone();
    reader.join();
    const grpc::Status st = rw->Finish();
    EXPECT_TRUE(st.ok() || st.error_code() == grpc::StatusCode::UNAVAILABLE) << st.error_message();
    return out;
  }

  // grpc.health.v1 Check for the whole server, through the generic stub (no
  // generated health stubs ship with Debian's gRPC): the empty request, and
  // a response whose field 1 is the status (1 = SERVING).
  bool Serving() {
    grpc::GenericStub generic(channel_);
    grpc::CompletionQueue cq;
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    grpc::ByteBuffer request, response;
    grpc::Slice empty;
    request = grpc::ByteBuffer(&empty, 1);
    auto call = generic.PrepareUnaryCall(&c, "/grpc.health.v1.Health/Check", request, &cq);
    call->StartCall();
    grpc::Status st;
    call->Finish(&response, &st, reinterpret_cast<void*>(1));
    void* tag = nullptr;
    bool ok = false;
    if (!cq.Next(&tag, &ok) || !ok || !st.ok()) return false;
    std::vector<grpc::Slice> slices;
    if (!response.Dump(&slices).ok()) return false;
    std::string bytes;
    for (const grpc::Slice& sl : slices) bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
    return bytes == std::string("\x08\x01", 2);
  }

 private:
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::Capture::Stub> stub_;
};

// Waits up to `ms` for `pred`.
template <typename F>
bool Eventually(F pred, int ms) {
  const auto end = Clock::now() + std::chrono::milliseconds(ms);
  while (Clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return pred();
}

// "<status> <body>" of GET /healthz.
std::string HealthzBody(int port) {
  const RawReply r = Get(port, "/healthz");
  return std::to_string(r.status) + " " + r.body;
}

// A database made by a server that then stopped cleanly.
void MakeDatabase(const fs::path& db) {
  ServerProcess server;
  ASSERT_TRUE(server.Start({"--db", db.string(), "--codebook", ""}).ok());
  ASSERT_EQ(server.Kill(SIGTERM), 0);
}

#define REQUIRE_MOUNT(m) \
  if (!(m).mounted()) GTEST_SKIP() << "cannot mount a tmpfs (not root?): the storage fault tests need one"

TEST(StorageFaults, DiskFullThenFreedResumesWithoutLosingAcknowledgedFrames) {
  TmpMount disk(12);
  REQUIRE_MOUNT(disk);
  const fs::path db = disk.dir() / "voxcap.db";
  ServerProcess server;
  ASSERT_TRUE(server.Start({"--db", db.string(), "--codebook", ""}).ok());
  Client client(server.address());
  const int64_t session = client.CreateSession();
  std::vector<std::pair<int64_t, bool>> all;
  auto add = [&](const std::vector<std::pair<int64_t, bool>>& r) { all.insert(all.end(), r.begin(), r.end()); };

  add(client.Stream(session, 0, 30));  // healthy
  for (auto& [f, ok] : all) EXPECT_TRUE(ok) << f;
  Fill(disk.dir() / "ballast");
  // Writes now fail: their results say so, and health turns.
  int64_t next = 30;
  bool refused = false;
  for (int round = 0; round < 20 && !refused; ++round) {
    auto r = client.Stream(session, next, 200);
    next += 200;
    for (auto& [f, ok] : r) refused |= !ok;
    add(r);
  }
  ASSERT_TRUE(refused) << "a full disk never failed a batch";
  EXPECT_TRUE(Eventually([&] { return !client.Serving(); }, 3000));
  const std::string full = HealthzBody(server.http_port());
  EXPECT_EQ(full.rfind("503 ", 0), 0u) << full;
  EXPECT_NE(full.find("disk full"), std::string::npos) << full;
  // Space returns: health comes back by itself and writing resumes.
  fs::remove(disk.dir() / "ballast");
  EXPECT_TRUE(Eventually([&] { return client.Serving(); }, 5000)) << HealthzBody(server.http_port());
  auto after = client.Stream(session, next, 30);
  for (auto& [f, ok] : after) EXPECT_TRUE(ok) << "frame " << f << " after space returned";
  add(after);
  EXPECT_EQ(HealthzBody(server.http_port()), "200 ok\n");
  ASSERT_EQ(server.Kill(SIGTERM), 0);

  const std::set<int64_t> stored = StoredFrames(db, session);
  int acked = 0, failed = 0;
  for (auto& [f, ok] : all) {
    if (ok) {
      ++acked;
      EXPECT_TRUE(stored.count(f)) << "frame " << f << " was acknowledged but is not stored";
    } else {
      ++failed;
    }
  }
  EXPECT_GT(failed, 0);
  EXPECT_GE(acked, 60);
  EXPECT_EQ(IntegrityCheck(db), "ok");
  std::printf("disk full: %d frames acknowledged (all stored), %d refused while full\n", acked, failed);
}

TEST(StorageFaults, ReadOnlyDatabaseIsRefusedAtStart) {
  TmpMount disk(8);
  REQUIRE_MOUNT(disk);
  const fs::path db = disk.dir() / "voxcap.db";
  MakeDatabase(db);
  ASSERT_TRUE(disk.Remount(true));
  int code = 0;
  const std::string out = ServerProcess::RunToExit(
      {"--db", db.string(), "--codebook", "", "--grpc", "127.0.0.1:0", "--http", ""}, &code);
  EXPECT_NE(code, 0) << out;
  EXPECT_TRUE(out.find("read-only") != std::string::npos || out.find("cannot") != std::string::npos) << out;
  ASSERT_TRUE(disk.Remount(false));
}

TEST(StorageFaults, DeletedDatabaseIsDetectedWhileRunning) {
  const fs::path dir = fs::temp_directory_path() / ("voxcap_deleted_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path db = dir / "voxcap.db";
  ServerProcess server;
  ASSERT_TRUE(server.Start({"--db", db.string(), "--codebook", ""}).ok());
  Client client(server.address());
  const int64_t session = client.CreateSession();
  for (auto& [f, ok] : client.Stream(session, 0, 10)) EXPECT_TRUE(ok);
  fs::remove(db);
  fs::remove(db.string() + "-wal");
  fs::remove(db.string() + "-shm");
  // Noticed without any write (the writer checks the file every second) ...
  EXPECT_TRUE(Eventually([&] { return !client.Serving(); }, 4000));
  const std::string h = HealthzBody(server.http_port());
  EXPECT_NE(h.find("deleted"), std::string::npos) << h;
  // ... and nothing more is acknowledged.
  for (auto& [f, ok] : client.Stream(session, 10, 10)) EXPECT_FALSE(ok) << "frame " << f;
  server.Kill(SIGKILL);
  fs::remove_all(dir);
}

TEST(StorageFaults, OneServerPerDatabase) {
  const fs::path dir = fs::temp_directory_path() / ("voxcap_twice_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path db = dir / "voxcap.db";
  ServerProcess first;
  ASSERT_TRUE(first.Start({"--db", db.string(), "--codebook", ""}).ok());
  int code = 0;
  const std::string out = ServerProcess::RunToExit(
      {"--db", db.string(), "--codebook", "", "--grpc", "127.0.0.1:0", "--http", ""}, &code);
  EXPECT_NE(code, 0);
  EXPECT_NE(out.find("in use by another voxcap server (pid " + std::to_string(first.pid()) + ")"),
            std::string::npos)
      << out;
  // The first server is untouched and its sessions stay live.
  Client client(first.address());
  const int64_t s = client.CreateSession();
  for (auto& [f, ok] : client.Stream(s, 0, 5)) EXPECT_TRUE(ok);
  ASSERT_EQ(first.Kill(SIGTERM), 0);
  // Once it is gone, the database is free again.
  ServerProcess second;
  EXPECT_TRUE(second.Start({"--db", db.string(), "--codebook", ""}).ok());
  fs::remove_all(dir);
}

TEST(StorageFaults, UnwritableShmIsRefusedNotFatal) {
  TmpMount disk(8);
  REQUIRE_MOUNT(disk);
  const fs::path db = disk.dir() / "voxcap.db";
  MakeDatabase(db);
  // A read-only -shm (a read-only bind mount of an empty file over it).
  const fs::path shm = db.string() + "-shm";
  std::ofstream(shm).close();
  const fs::path src = disk.dir() / "empty";
  std::ofstream(src).close();
  ASSERT_EQ(mount(src.c_str(), shm.c_str(), nullptr, MS_BIND, nullptr), 0);
  ASSERT_EQ(mount(nullptr, shm.c_str(), nullptr, MS_REMOUNT | MS_BIND | MS_RDONLY, nullptr), 0);
  int code = 0;
  const std::string out = ServerProcess::RunToExit(
      {"--db", db.string(), "--codebook", "", "--grpc", "127.0.0.1:0", "--http", ""}, &code);
  umount2(shm.c_str(), MNT_DETACH);
  EXPECT_EQ(code, 1) << out;  // a clean refusal, not a signal
  EXPECT_NE(out.find("-shm cannot be written"), std::string::npos) << out;
}

TEST(StorageFaults, SigkillMidStreamNeverLosesAnAcknowledgedFrame) {
  // 20 times: a server on the same database is killed (SIGKILL) while a
  // client streams; after each, every frame it acknowledged as stored is in
  // the file and the file passes integrity_check.
  const fs::path dir = fs::temp_directory_path() / ("voxcap_kill_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path db = dir / "voxcap.db";
  int total_acked = 0;
  for (int round = 0; round < 20; ++round) {
    ServerProcess server;
    ASSERT_TRUE(server.Start({"--db", db.string(), "--codebook", ""}).ok()) << "round " << round;
    Client client(server.address());
    const int64_t session = client.CreateSession();
    std::vector<std::pair<int64_t, bool>> results;
    std::thread streamer([&] { results = client.Stream(session, 0, 100000); });
    std::this_thread::sleep_for(std::chrono::milliseconds(150 + 37 * round));
    server.Kill(SIGKILL);
    streamer.join();
    const std::set<int64_t> stored = StoredFrames(db, session);
    int acked = 0;
    for (auto& [f, ok] : results) {
      if (!ok) continue;
      ++acked;
      EXPECT_TRUE(stored.count(f)) << "round " << round << ": frame " << f << " acknowledged, not stored";
    }
    EXPECT_GT(acked, 0) << "round " << round;
    EXPECT_EQ(IntegrityCheck(db), "ok") << "round " << round;
    total_acked += acked;
  }
  std::printf("20 SIGKILLs mid-stream: %d frames acknowledged, all stored, integrity ok\n", total_acked);
  fs::remove_all(dir);
}

TEST(StorageFaults, ACleanStopCheckpointsAndADamagedCheckpointIsRefused) {
  const fs::path dir = fs::temp_directory_path() / ("voxcap_resume_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path db = dir / "voxcap.db";
  int64_t session = 0;
  {
    ServerProcess server;
    // Checkpoints only every 1000 frames: the one a clean stop writes is what counts.
    ASSERT_TRUE(server.Start({"--db", db.string(), "--codebook", "", "--checkpoint-frames", "1000"}).ok());
    Client client(server.address());
    session = client.CreateSession();
    ASSERT_EQ(client.Stream(session, 0, 25).size(), 25u);
    ASSERT_EQ(server.Kill(SIGTERM), 0);
  }
  auto checkpoint_frame = [&] {
    sqlite3* h = nullptr;
    sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr);
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(h, "SELECT frame FROM checkpoints WHERE session = ?1", -1, &st, nullptr);
    sqlite3_bind_int64(st, 1, session);
    const int64_t f = sqlite3_step(st) == SQLITE_ROW ? sqlite3_column_int64(st, 0) : -2;
    sqlite3_finalize(st);
    sqlite3_close(h);
    return f;
  };
  EXPECT_EQ(checkpoint_frame(), 24) << "the stop checkpoints the last frame";
  {
    ServerProcess server;
    ASSERT_TRUE(server.Start({"--db", db.string(), "--codebook", ""}).ok());
    // GET is not how a session is resumed; POST is.
    EXPECT_EQ(Get(server.http_port(), "/v1/sessions/" + std::to_string(session) + "/resume").status, 405);
    const RawReply r = Raw(server.http_port(), "POST /v1/sessions/" + std::to_string(session) +
                                                   "/resume HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n"
                                                   "Connection: close\r\n\r\n");
    EXPECT_EQ(r.status, 200) << r.body;
    EXPECT_NE(r.body.find("\"last_frame\":\"24\""), std::string::npos) << r.body;
    Client client(server.address());
    ASSERT_EQ(client.Stream(session, 25, 5).size(), 5u);
    server.Kill(SIGKILL);
  }
  // The checkpoint's bytes damaged (as a bad disk would): the resume is
  // refused with DATA_LOSS and says why; the history stays readable.
  {
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(h, "UPDATE checkpoints SET state = substr(state, 1, length(state) / 2)", nullptr,
                           nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(h);
  }
  ServerProcess server;
  ASSERT_TRUE(server.Start({"--db", db.string(), "--codebook", ""}).ok());
  Client client(server.address());
  pb::Session out;
  const grpc::Status st = client.Resume(session, &out);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::DATA_LOSS) << st.error_message();
  EXPECT_NE(st.error_message().find("checkpoint"), std::string::npos) << st.error_message();
  EXPECT_EQ(Get(server.http_port(), "/v1/sessions/" + std::to_string(session)).status, 200);
  EXPECT_TRUE(client.Serving()) << "one bad session does not make the server unhealthy";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace voxcap
