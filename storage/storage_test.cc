// Storage against a real SQLite file in a temporary directory.
#include "storage/sqlite_store.h"

#include <sqlite3.h>

#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>

namespace voxcap {
namespace {

namespace fs = std::filesystem;

class StorageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("voxcap_storage_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path() const { return (dir_ / "voxcap.db").string(); }
  fs::path dir_;
};

FrameRecord Frame(int64_t session, int64_t f, int people) {
  FrameRecord r;
  r.session = session;
  r.frame = f;
  r.timestamp_us = 1000000 + f * 33333;
  r.timings_json = R"({"segment_ms": 1.5})";
  for (int p = 1; p <= people; ++p) {
    PoseRecord pose;
    pose.track = p;
    for (int j = 0; j < 17; ++j) {
      pose.joints.insert(pose.joints.end(), {0.1f * p, 0.01f * f, 0.1f * j});
      pose.confidence.push_back(0.5f + 0.01f * j);
    }
    pose.centroid[0] = static_cast<float>(p);
    pose.voxels = 1000 + p;
    r.poses.push_back(pose);
  }
  if (f == 2) r.events.push_back({f, r.timestamp_us, "enter", 1, 0});
  if (f == 50) r.events.push_back({f, r.timestamp_us, "contact_start", 1, 2});
  return r;
}

TEST_F(StorageTest, FramesPosesTracksAndEventsRoundTrip) {
  int64_t session = 0;
  {
    auto store = SqliteStore::Open(Path(), {});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    SessionRecord s;
    s.name = "demo";
    s.rig = "%YAML:1.0\ncameras: []\n";
    auto id = (*store)->CreateSession(s);
    ASSERT_TRUE(id.ok());
    session = *id;
    for (int f = 0; f < 200; ++f) ASSERT_TRUE((*store)->Append(Frame(session, f, f < 100 ? 2 : 1)).ok());
    ASSERT_TRUE((*store)->Flush().ok());
    EXPECT_LE((*store)->batches_committed(), 200 / 30 + 3) << "frames are committed in batches";
    EXPECT_EQ(*(*store)->FrameCount(session), 200);
  }
  // Reopened: everything is there, and the queries page and filter.
  auto store = SqliteStore::Open(Path(), {});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  auto sessions = (*store)->ListSessions();
  ASSERT_TRUE(sessions.ok());
  ASSERT_EQ(sessions->size(), 1u);
  EXPECT_EQ((*sessions)[0].name, "demo");
  EXPECT_EQ((*sessions)[0].rig, "%YAML:1.0\ncameras: []\n");
  auto tracks = (*store)->Tracks(session);
  ASSERT_TRUE(tracks.ok());
  ASSERT_EQ(tracks->size(), 2u);
  EXPECT_EQ((*tracks)[0].frames, 200);
  EXPECT_EQ((*tracks)[1].frames, 100);
  EXPECT_EQ((*tracks)[1].last_frame, 99);
  EXPECT_NEAR((*tracks)[0].height_m, 1.6f, 1e-5);
  std::vector<StoredPose> all;
  int64_t after = -1;
  while (true) {
    auto page = (*store)->Poses(session, 1, 0, INT64_MAX, after, 64);
    ASSERT_TRUE(page.ok());
    if (page->empty()) break;
    after = page->back().frame;
    all.insert(all.end(), page->begin(), page->end());
  }
  ASSERT_EQ(all.size(), 200u);
  const FrameRecord f37 = Frame(session, 37, 2);
  EXPECT_EQ(all[37].pose.joints, f37.poses[0].joints);
  EXPECT_EQ(all[37].pose.confidence, f37.poses[0].confidence);
  EXPECT_EQ(all[37].timestamp_us, f37.timestamp_us);
  auto window = (*store)->Poses(session, 2, Frame(session, 10, 2).timestamp_us,
                                Frame(session, 19, 2).timestamp_us, -1, 1000);
  ASSERT_TRUE(window.ok());
  EXPECT_EQ(window->size(), 10u);
  auto events = (*store)->Events(session, 0, INT64_MAX);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(events->size(), 2u);
  EXPECT_EQ((*events)[1].kind, "contact_start");
  EXPECT_EQ((*events)[1].other, 2);
  EXPECT_TRUE((*store)->CloseSession(session).ok());
  EXPECT_TRUE((*store)->GetSession(session)->closed);
}

TEST_F(StorageTest, ReadsWhileTheWriterCommits) {
  auto store = SqliteStore::Open(Path(), {});
  ASSERT_TRUE(store.ok());
  const int64_t session = *(*store)->CreateSession({});
  std::thread writer([&] {
    for (int f = 0; f < 600; ++f) ASSERT_TRUE((*store)->Append(Frame(session, f, 2)).ok());
  });
  int64_t last = 0;
  for (int k = 0; k < 50; ++k) {
    auto n = (*store)->FrameCount(session);
    ASSERT_TRUE(n.ok()) << n.status().ToString();
    EXPECT_GE(*n, last) << "a reader never sees rows disappear";
    last = *n;
  }
  writer.join();
  ASSERT_TRUE((*store)->Flush().ok());
  EXPECT_EQ(*(*store)->FrameCount(session), 600);
}

// The commit callback fires only once the frame is readable on a fresh
// connection: what the server relies on before it replies to a client.
TEST_F(StorageTest, CommitCallbackMeansTheFrameIsStored) {
  SqliteOptions o;
  o.batch_frames = 7;
  o.batch_ms = 5;
  auto store = SqliteStore::Open(Path(), o);
  ASSERT_TRUE(store.ok());
  const int64_t session = *(*store)->CreateSession({});
  std::mutex mu;
  std::vector<int64_t> committed;
  std::vector<int64_t> missing;
  sqlite3* probe = nullptr;
  ASSERT_EQ(sqlite3_open_v2(Path().c_str(), &probe, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  for (int f = 0; f < 50; ++f) {
    ASSERT_TRUE((*store)->Append(Frame(session, f, 1), [&, f](const Status& s) {
      ASSERT_TRUE(s.ok());
      sqlite3_stmt* st = nullptr;
      sqlite3_prepare_v2(probe, "SELECT count(*) FROM frames WHERE frame = ?1", -1, &st, nullptr);
      sqlite3_bind_int64(st, 1, f);
      sqlite3_step(st);
      const bool there = sqlite3_column_int(st, 0) == 1;
      sqlite3_finalize(st);
      std::lock_guard<std::mutex> l(mu);
      committed.push_back(f);
      if (!there) missing.push_back(f);
    }).ok());
  }
  ASSERT_TRUE((*store)->Flush().ok());
  sqlite3_close(probe);
  std::lock_guard<std::mutex> l(mu);
  ASSERT_EQ(committed.size(), 50u);
  for (int f = 0; f < 50; ++f) EXPECT_EQ(committed[f], f) << "callbacks in append order";
  EXPECT_TRUE(missing.empty()) << missing.size() << " frames were reported before they were stored";
}

TEST_F(StorageTest, PresenceIntervalsBridgeShortGaps) {
  auto store = SqliteStore::Open(Path(), {});
  ASSERT_TRUE(store.ok());
  const int64_t session = *(*store)->CreateSession({});
  // Track 1 in frames 0-9 and 12-19 (a 2-frame gap), track 2 in 0-4 only.
  for (int f = 0; f < 20; ++f) {
    if (f == 10 || f == 11) continue;
    ASSERT_TRUE((*store)->Append(Frame(session, f, f < 5 ? 2 : 1)).ok());
  }
  ASSERT_TRUE((*store)->Flush().ok());
  auto strict = (*store)->Presence(session, 0, 0);
  ASSERT_TRUE(strict.ok());
  ASSERT_EQ(strict->size(), 3u);
  EXPECT_EQ((*strict)[0].track, 1);
  EXPECT_EQ((*strict)[0].first_frame, 0);
  EXPECT_EQ((*strict)[0].last_frame, 9);
  EXPECT_EQ((*strict)[1].first_frame, 12);
  EXPECT_EQ((*strict)[1].frames, 8);
  EXPECT_EQ((*strict)[2].track, 2);
  EXPECT_EQ((*strict)[2].last_frame, 4);
  EXPECT_EQ((*strict)[2].last_us, Frame(session, 4, 0).timestamp_us);
  auto bridged = (*store)->Presence(session, 1, 2);
  ASSERT_TRUE(bridged.ok());
  ASSERT_EQ(bridged->size(), 1u);
  EXPECT_EQ((*bridged)[0].frames, 18);
  EXPECT_FALSE((*store)->Presence(session, 1, -1).ok());
}

TEST_F(StorageTest, CheckpointsAndBackgroundsSurviveAReopen) {
  int64_t session = 0;
  const std::string big(3 << 20, '\x7f');  // a 3 MiB background frame set
  {
    auto store = SqliteStore::Open(Path(), {});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    session = *(*store)->CreateSession({.name = "resumable"});
    EXPECT_EQ(*(*store)->LastFrame(session), -1);
    EXPECT_EQ((*store)->Checkpoint(session).status().code(), StatusCode::kNotFound);
    EXPECT_TRUE((*store)->Background(session)->empty());
    ASSERT_TRUE((*store)->SaveBackground(session, {"first", "second"}).ok());
    ASSERT_TRUE((*store)->SaveBackground(session, {big, std::string("a\0b", 3)}).ok()) << "replaces";
    for (int f = 0; f < 40; ++f) {
      FrameRecord r = Frame(session, f, 1);
      if (f % 15 == 0) r.checkpoint = "state after " + std::to_string(f) + std::string(1, '\0');
      ASSERT_TRUE((*store)->Append(std::move(r)).ok());
    }
    ASSERT_TRUE((*store)->Flush().ok());
    auto c = (*store)->Checkpoint(session);
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    EXPECT_EQ(c->frame, 30);
    EXPECT_EQ(c->state, "state after 30" + std::string(1, '\0'));
    ASSERT_TRUE((*store)->SaveCheckpoint(session, {39, 5000, "at stop"}).ok());
  }
  auto store = SqliteStore::Open(Path(), {});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  EXPECT_EQ(*(*store)->LastFrame(session), 39);
  auto c = (*store)->Checkpoint(session);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->frame, 39);
  EXPECT_EQ(c->timestamp_us, 5000);
  EXPECT_EQ(c->state, "at stop");
  auto b = (*store)->Background(session);
  ASSERT_TRUE(b.ok());
  ASSERT_EQ(b->size(), 2u);
  EXPECT_EQ((*b)[0], big);
  EXPECT_EQ((*b)[1], std::string("a\0b", 3));
}

TEST_F(StorageTest, AVersion2FileIsMigrated) {
  // A database as the previous release left it: schema version 2, a session
  // with frames; it opens, keeps them, and gains the checkpoint tables.
  {
    auto store = SqliteStore::Open(Path(), {});
    ASSERT_TRUE(store.ok());
    const int64_t s = *(*store)->CreateSession({.name = "old"});
    ASSERT_TRUE((*store)->Append(Frame(s, 0, 1)).ok());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(Path().c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "DROP TABLE checkpoints; DROP TABLE background_frames; PRAGMA user_version = 2",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  auto store = SqliteStore::Open(Path(), {});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  EXPECT_EQ(*(*store)->FrameCount(1), 1);
  EXPECT_TRUE((*store)->SaveCheckpoint(1, {0, 0, "x"}).ok());
}

TEST_F(StorageTest, BadFilesAndBadRequestsAreClearErrors) {
  {
    std::ofstream(Path()) << "this is not a database, just some text that is long enough";
  }
  auto bad = SqliteStore::Open(Path(), {});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(bad.status().message().find(Path()), std::string::npos);
  fs::remove(Path());
  {
    auto store = SqliteStore::Open(Path(), {});
    ASSERT_TRUE(store.ok());
    EXPECT_EQ((*store)->GetSession(42).status().code(), StatusCode::kNotFound);
    EXPECT_EQ((*store)->CloseSession(42).code(), StatusCode::kNotFound);
    EXPECT_EQ((*store)->Poses(1, 1, 0, 1, -1, 0).status().code(), StatusCode::kInvalidArgument);
  }
  // A file from a newer schema is refused, not migrated backwards.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(Path().c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "PRAGMA user_version = 99", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  auto newer = SqliteStore::Open(Path(), {});
  ASSERT_FALSE(newer.ok());
  EXPECT_EQ(newer.status().code(), StatusCode::kFailedPrecondition);
  SqliteOptions opt;
  opt.batch_frames = 0;
  EXPECT_EQ(SqliteStore::Open(Path(), opt).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace voxcap
