// CapturePipeline::EstimateBytes, the figure the server's memory budget
// charges a session, against what a real pipeline makes the process hold
// (resident set growth through Create, SetBackground and a frame), on rigs
// and volumes of several sizes. The estimate must cover the real growth,
// without being so loose that the budget turns sessions away for nothing.
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "pipeline/pipeline.h"
#include "sim/scene.h"
#include "tests/sanitizers.h"

namespace voxcap {
namespace {

int64_t Resident() {
  std::ifstream statm("/proc/self/statm");
  int64_t size = 0, resident = 0;
  statm >> size >> resident;
  return resident * sysconf(_SC_PAGESIZE);
}

struct Case {
  int cameras, width, height;
  Eigen::Vector3i dims;
};

class EstimateCoversReality : public ::testing::TestWithParam<Case> {};

TEST_P(EstimateCoversReality, OnARealPipeline) {
  if (kSanitized) GTEST_SKIP() << "a sanitizer build: resident memory includes its shadow and redzones";
  const Case c = GetParam();
  RingSpec ring;
  ring.cameras = c.cameras;
  ring.width = c.width;
  ring.height = c.height;
  Rig rig = MakeRingRig(ring, 1);
  Volume v;
  v.min_corner = Eigen::Vector3d(-2, -2, 0);
  v.voxel_size = 4.0 / c.dims.x();
  v.dims = c.dims;
  rig.volume = v;
  const int64_t estimate = CapturePipeline::EstimateBytes(rig, 1);

  // The inputs first, outside the measured growth: three background frames
  // per view and one frame set that is foreground everywhere (the largest
  // hull, so the labeler's per-voxel arrays are at their worst).
  std::vector<std::vector<cv::Mat>> bg(c.cameras);
  for (auto& frames : bg) {
    for (int f = 0; f < 3; ++f) {
      frames.emplace_back(c.height, c.width, CV_8UC3);
      cv::randu(frames.back(), 50, 70);
    }
  }
  std::vector<cv::Mat> frame;
  for (int k = 0; k < c.cameras; ++k) frame.emplace_back(c.height, c.width, CV_8UC3, cv::Scalar(250, 10, 10));
  const int64_t before = Resident();
  auto p = CapturePipeline::Create(rig, {}, nullptr);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  ASSERT_TRUE((*p)->SetBackground(bg).ok());
  FrameOutput out;
  ASSERT_TRUE((*p)->Process(frame, 1, 33333, &out).ok());
  const int64_t grown = Resident() - before;
  std::printf("  hull: %zu of %lld voxels occupied\n", out.hull.voxels.size(),
              static_cast<long long>(rig.volume->NumVoxels()));
  std::printf("%d cameras %dx%d, %dx%dx%d voxels: estimate %.1f MiB, resident growth %.1f MiB\n", c.cameras,
              c.width, c.height, c.dims.x(), c.dims.y(), c.dims.z(), estimate / 1048576.0, grown / 1048576.0);
  EXPECT_GE(estimate, grown);
  EXPECT_LE(estimate, 2 * grown + (int64_t{32} << 20));
}

INSTANTIATE_TEST_SUITE_P(Rigs, EstimateCoversReality,
                         ::testing::Values(Case{8, 640, 480, {100, 100, 50}}, Case{4, 1280, 720, {200, 200, 100}},
                                           Case{16, 320, 240, {160, 160, 120}},
                                           Case{2, 1920, 1080, {80, 80, 60}}));

}  // namespace
}  // namespace voxcap
