#include "io/dataset.h"
#include "sim/studio_dataset.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

namespace voxcap {
namespace {

namespace fs = std::filesystem;
const std::string kSrc = VOXCAP_SOURCE_DIR;

const char* kScene = R"(
name: dataset_test
seed: 5
fps: 25
frames: 6
background_frames: 2
rig:
  ring: {cameras: 3, radius_m: 3.5, height_m: 2.4, width: 200, height: 150, hfov_deg: 75}
volume: {min_corner: [-1.5, -1.5, 0], voxel_size_m: 0.05, dims: [60, 60, 40]}
people:
  - bvh: mocap/cmu/18_01.bvh
    position: [0, 0]
jpeg_quality: 95
noise_sigma: 2
)";

TEST(Dataset, StudioDatasetRoundTrips) {
  StatusOr<SceneSpec> scene = ParseScene(kScene, "dataset_test.yaml", ".");
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  ASSERT_TRUE(studio.ok());
  const std::string dir = (fs::temp_directory_path() / "voxcap_dataset_test").string();
  fs::remove_all(dir);
  int last_progress = 0;
  WriteOptions opt;
  opt.progress = [&](int done, int total) {
    EXPECT_EQ(total, 6);
    last_progress = std::max(last_progress, done);
  };
  StatusOr<WriteStats> stats = WriteStudioDataset(**studio, dir, opt);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(last_progress, 6);

  StatusOr<std::unique_ptr<Dataset>> ds = Dataset::Open(dir);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  Dataset& d = **ds;
  EXPECT_EQ(d.num_views(), 3);
  EXPECT_EQ(d.num_frames(), 6);
  EXPECT_EQ(d.num_background_frames(), 2);
  EXPECT_TRUE(d.has_truth());
  EXPECT_FALSE(d.is_video());
  for (int f = 0; f < 6; f += 5) {
    std::vector<cv::Mat> views, masks;
    int64_t ts = -1;
    ASSERT_TRUE(d.ReadFrame(f, &views, &ts).ok());
    EXPECT_EQ(ts, f * 40000);
    ASSERT_TRUE(d.ReadTruthMasks(f, &masks).ok());
    const FrameTruth t = (*studio)->Truth(f);
    for (int v = 0; v < 3; ++v) {
      cv::Mat bgr, ids;
      (*studio)->RenderView(t, v, &bgr, &ids);
      EXPECT_EQ(cv::countNonZero(masks[v] != ids), 0) << "mask differs, view " << v;
      cv::Mat diff;
      cv::absdiff(views[v], bgr, diff);
      EXPECT_LT(cv::mean(diff)[0], 6.0) << "JPEG q95 (4:2:0) should be close to the render";
    }
    const auto& joints = d.TruthJoints(f);
    ASSERT_EQ(joints.size(), 1u);
    for (int j = 0; j < kNumJoints; ++j) {
      EXPECT_LT((joints[0].joints[j] - t.people[0].points[j]).norm(), 1e-4);
    }
    Volume vol;
    std::vector<int> ids;
    std::vector<std::vector<uint32_t>> per;
    ASSERT_TRUE(d.ReadTruthVoxels(f, &vol, &ids, &per).ok());
    const VoxelTruth vt = (*studio)->Voxels(t);
    EXPECT_EQ(vol.dims, (*studio)->volume().dims);
    ASSERT_EQ(per.size(), 1u);
    EXPECT_EQ(ids[0], 1);
    EXPECT_EQ(per[0], vt.per_person[0]);
  }
  std::vector<cv::Mat> bg;
  ASSERT_TRUE(d.ReadBackground(1, &bg).ok());
  EXPECT_EQ(bg[2].size(), cv::Size(200, 150));
  EXPECT_EQ(d.ReadFrame(6, &bg).code(), StatusCode::kOutOfRange);
  EXPECT_EQ(d.ReadBackground(2, &bg).code(), StatusCode::kOutOfRange);
  StatusOr<Rig> rig = ReadRig(dir + "/rig.yaml");
  ASSERT_TRUE(rig.ok());
  EXPECT_EQ(rig->volume->dims, Eigen::Vector3i(60, 60, 40));
}

// The real recording, as a user has it: a rig file plus one video per camera.
TEST(Dataset, ReadsTheRealUuInfomcvVideos) {
  StatusOr<std::unique_ptr<Dataset>> ds =
      Dataset::Open(kSrc + "/tests/data/uu-infomcv-4cam-1person/dataset.yaml");
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  Dataset& d = **ds;
  EXPECT_TRUE(d.is_video());
  EXPECT_EQ(d.num_views(), 4);
  EXPECT_EQ(d.num_frames(), 426);
  EXPECT_GE(d.num_background_frames(), 132);
  std::vector<cv::Mat> a, b, bg;
  ASSERT_TRUE(d.ReadFrame(300, &a).ok());
  ASSERT_TRUE(d.ReadFrame(10, &b).ok());  // backwards: reopens
  ASSERT_TRUE(d.ReadBackground(5, &bg).ok());
  for (int v = 0; v < 4; ++v) {
    EXPECT_EQ(a[v].size(), cv::Size(644, 486));
    EXPECT_EQ(b[v].size(), cv::Size(644, 486));
  }
  // A person is in the room in frame 300 but not in the background video.
  cv::Mat diff;
  cv::absdiff(a[0], bg[0], diff);
  EXPECT_GT(cv::mean(diff)[0], 1.0);
  EXPECT_EQ(d.ReadFrame(426, &a).code(), StatusCode::kOutOfRange);
}

TEST(Dataset, BadManifestsAreClearErrors) {
  const fs::path dir = fs::temp_directory_path() / "voxcap_bad_manifest";
  fs::create_directories(dir);
  const std::string uu = kSrc + "/tests/data/uu-infomcv-4cam-1person";
  auto open = [&](const std::string& text) {
    std::ofstream(dir / "m.yaml") << text;
    return Dataset::Open((dir / "m.yaml").string());
  };
  EXPECT_EQ(Dataset::Open("/nonexistent").status().code(), StatusCode::kNotFound);
  StatusOr<std::unique_ptr<Dataset>> r = open("kind: video\n");
  EXPECT_NE(r.status().message().find("voxcap_dataset_version"), std::string::npos);
  r = open("voxcap_dataset_version: 1\nkind: video\nrig: " + uu +
           "/rig.yaml\nviews:\n  - video: " + uu + "/cam1/video.avi\n");
  EXPECT_NE(r.status().message().find("1 videos but the rig has 4"), std::string::npos)
      << r.status().ToString();
  // Video frames that disagree with the rig's image size.
  StatusOr<Rig> rig = ReadRig(uu + "/rig.yaml");
  ASSERT_TRUE(rig.ok());
  rig->cameras.resize(1);
  rig->cameras[0].width = 640;
  ASSERT_TRUE(WriteRig(*rig, (dir / "rig1.yaml").string()).ok());
  r = open("voxcap_dataset_version: 1\nkind: video\nrig: rig1.yaml\nviews:\n  - video: " + uu +
           "/cam1/video.avi\n");
  EXPECT_NE(r.status().message().find("644x486 but camera 'cam1' is 640x486"), std::string::npos)
      << r.status().ToString();
  r = open("voxcap_dataset_version: 1\nkind: video\nrig: rig1.yaml\nviews:\n  - video: nope.avi\n");
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace voxcap
