// Exports against ground truth: the studio's true joints are stored, then
// exported; the BVH file read back by our own BVH parser and forward
// kinematics must reproduce every joint, TRC and CSV must hold every frame.
#include <filesystem>
#include <sstream>

#include <gtest/gtest.h>

#include "core/joints.h"
#include "sim/bvh.h"
#include "sim/scene.h"
#include "sim/studio.h"
#include "storage/export.h"
#include "storage/sqlite_store.h"

namespace voxcap {
namespace {

namespace fs = std::filesystem;

class ExportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("voxcap_export_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = SqliteStore::Open((dir_ / "e.db").string(), {});
    ASSERT_TRUE(store.ok());
    store_ = std::move(*store);
    SessionRecord rec;
    rec.name = "export";
    session_ = *store_->CreateSession(rec);
    auto scene = LoadScene(std::string(VOXCAP_SOURCE_DIR) + "/scenes/two_people.yaml");
    ASSERT_TRUE(scene.ok());
    scene->num_frames = 90;
    auto studio = Studio::Create(*scene);
    ASSERT_TRUE(studio.ok());
    for (int f = 0; f < 90; ++f) {
      const FrameTruth t = (*studio)->Truth(f);
      FrameRecord r;
      r.session = session_;
      r.frame = f;
      r.timestamp_us = t.timestamp_us;
      for (const PersonTruth& p : t.people) {
        PoseRecord pose;
        pose.track = p.id;
        for (int j = 0; j < kNumJoints; ++j) {
          for (int k = 0; k < 3; ++k) pose.joints.push_back(static_cast<float>(p.points[j][k]));
          pose.confidence.push_back(1);
        }
        r.poses.push_back(pose);
      }
      truth_.push_back(t);
      ASSERT_TRUE(store_->Append(r).ok());
    }
    ASSERT_TRUE(store_->Flush().ok());
  }
  void TearDown() override {
    store_.reset();
    fs::remove_all(dir_);
  }
  std::string Export(int track, ExportFormat f) {
    std::string out;
    Status s = WriteExport(*store_, session_, track, f, [&](const std::string& c) {
      out += c;
      return true;
    });
    EXPECT_TRUE(s.ok()) << s.ToString();
    return out;
  }

  fs::path dir_;
  std::unique_ptr<SqliteStore> store_;
  int64_t session_ = 0;
  std::vector<FrameTruth> truth_;
};

TEST_F(ExportTest, BvhReproducesEveryJoint) {
  for (int track : {1, 2}) {
    const std::string text = Export(track, ExportFormat::kBvh);
    auto bvh = ParseBvh(text, "export.bvh");
    ASSERT_TRUE(bvh.ok()) << bvh.status().ToString();
    ASSERT_EQ(bvh->num_frames, 90);
    EXPECT_NEAR(bvh->frame_time, 1.0 / 30, 1e-5);
    std::vector<int> index(kNumJoints);
    for (int j = 0; j < kNumJoints; ++j) {
      index[j] = bvh->FindJoint(std::string(JointName(j)));
      ASSERT_GE(index[j], 0) << JointName(j);
    }
    // BVH holds fixed bone lengths (the track's medians); the studio's
    // skeleton maps several BVH spine joints onto one bone, so its lengths
    // vary a little. So: the root exactly, every bone's direction exactly.
    double worst_root = 0, worst_angle = 0;
    std::vector<Eigen::Vector3d> pos;
    for (int f = 0; f < 90; ++f) {
      bvh->ForwardKinematics(f, &pos);
      const PersonTruth* p = nullptr;
      for (const PersonTruth& t : truth_[f].people) if (t.id == track) p = &t;
      ASSERT_TRUE(p);
      std::vector<Eigen::Vector3d> world(kNumJoints);
      for (int j = 0; j < kNumJoints; ++j) {
        // BVH: centimetres, Y up: (x, y, z)_bvh = 100 (x, z, -y)_world.
        const Eigen::Vector3d b = pos[index[j]] / 100.0;
        world[j] = Eigen::Vector3d(b.x(), -b.z(), b.y());
      }
      worst_root = std::max(worst_root, (world[kPelvis] - p->points[kPelvis]).norm());
      for (int j = 1; j < kNumJoints; ++j) {
        const int par = JointParent(j);
        const Eigen::Vector3d got = (world[j] - world[par]).normalized();
        const Eigen::Vector3d want = (p->points[j] - p->points[par]).normalized();
        worst_angle = std::max(worst_angle, std::acos(std::clamp(got.dot(want), -1.0, 1.0)));
      }
    }
    EXPECT_LT(worst_root, 0.0005) << "track " << track;
    EXPECT_LT(worst_angle * 180 / M_PI, 0.1) << "track " << track << ": worst bone direction, degrees";
  }
}

TEST_F(ExportTest, TrcCsvAndJsonLinesHoldEveryPose) {
  const std::string trc = Export(1, ExportFormat::kTrc);
  std::istringstream in(trc);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_GT(lines.size(), 6u);
  EXPECT_EQ(lines[0].rfind("PathFileType\t4\t(X/Y/Z)", 0), 0u);
  EXPECT_EQ(lines[2], "30.00\t30.00\t90\t17\tmm\t30.00\t1\t90");
  EXPECT_EQ(lines.size(), 6u + 90u);
  // Frame 1, pelvis x in millimetres.
  std::istringstream row(lines[6]);
  int frame;
  double time, x;
  row >> frame >> time >> x;
  EXPECT_EQ(frame, 1);
  EXPECT_NEAR(x, truth_[0].people[0].points[kPelvis].x() * 1000, 0.01);

  const std::string csv = Export(0, ExportFormat::kCsv);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1 + 180);
  EXPECT_EQ(csv.rfind("frame,timestamp_us,track,pelvis_x,pelvis_y,pelvis_z,chest_x", 0), 0u);
  const std::string jsonl = Export(2, ExportFormat::kJsonLines);
  EXPECT_EQ(std::count(jsonl.begin(), jsonl.end(), '\n'), 90);

  // One-person formats need a track; an unknown track has no poses.
  EXPECT_EQ(DescribeExport(session_, 0, ExportFormat::kBvh).status().code(), StatusCode::kInvalidArgument);
  Status none = WriteExport(*store_, session_, 9, ExportFormat::kTrc, [](const std::string&) { return true; });
  EXPECT_EQ(none.code(), StatusCode::kNotFound);
  Status stopped = WriteExport(*store_, session_, 0, ExportFormat::kCsv, [](const std::string&) { return false; });
  EXPECT_EQ(stopped.code(), StatusCode::kCancelled);
}

// A session longer than a page: every chunk is at most 64 KiB, the header
// comes once, every frame once and in order; poses stored after the export
// started (an open session) are in it too.
TEST_F(ExportTest, ExporterPagesALongSessionInBoundedChunks) {
  SessionRecord rec;
  rec.name = "long";
  const int64_t session = *store_->CreateSession(rec);
  const auto append = [&](int from, int to) {
    for (int f = from; f < to; ++f) {
      FrameRecord r;
      r.session = session;
      r.frame = f;
      r.timestamp_us = f * 33333;
      PoseRecord pose;
      pose.track = 1;
      for (int j = 0; j < kNumJoints; ++j) {
        for (int k = 0; k < 3; ++k) pose.joints.push_back(static_cast<float>(f + 0.001 * j));
        pose.confidence.push_back(1);
      }
      r.poses.push_back(pose);
      ASSERT_TRUE(store_->Append(r).ok());
    }
    ASSERT_TRUE(store_->Flush().ok());
  };
  append(0, 4500);
  auto e = Exporter::Open(*store_, session, 1, ExportFormat::kCsv);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ((*e)->info().filename, "session-" + std::to_string(session) + "-track-1.csv");
  std::string all;
  int chunks = 0;
  while (true) {
    StatusOr<std::string> c = (*e)->Next();
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    if (c->empty()) break;
    EXPECT_LE(c->size(), size_t{64} << 10);
    if (++chunks == 1) append(4500, 5000);  // the session goes on while it is read
    all += *c;
  }
  EXPECT_GT(chunks, 10);
  std::istringstream lines(all);
  std::string line;
  std::getline(lines, line);
  EXPECT_EQ(line.rfind("frame,timestamp_us,track,", 0), 0u);
  int expected = 0;
  while (std::getline(lines, line)) {
    EXPECT_EQ(std::stoi(line.substr(0, line.find(','))), expected) << line.substr(0, 40);
    ++expected;
  }
  EXPECT_EQ(expected, 5000);
  // Past the end it stays at the end.
  EXPECT_TRUE((*e)->Next().ok() && (*e)->Next()->empty());
  // A session that does not exist, before anything is produced.
  EXPECT_EQ(Exporter::Open(*store_, session + 100, 0, ExportFormat::kCsv).status().code(),
            StatusCode::kNotFound);
}

}  // namespace
}  // namespace voxcap
