// The keypoint path through CapturePipeline::ProcessKeypoints on studio
// scenes, against the truth (issue 16): the studio's synthetic detector
// with its faults (sim/detector.h), skeletons, assembly and identities
// scored by bench/keypoint_score.h. The bounds sit above the development
// figures of docs/keypoints.md (measured with bench/keypoint_eval), so a
// change that loses accuracy fails here; the held-out figures are in the
// docs, not asserted.
#include <cmath>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "bench/keypoint_score.h"

namespace voxcap {
namespace {

std::string Scene(const std::string& name) { return std::string(VOXCAP_SOURCE_DIR) + "/tests/data/scenes/" + name; }

KeypointRun RunScene(const std::string& scene, int cameras, const DetectorFaults& faults) {
  KeypointRunOptions o;
  o.cameras = cameras;
  o.faults = faults;
  StatusOr<KeypointRun> r = RunKeypointScene(Scene(scene), o);
  EXPECT_TRUE(r.ok()) << r.status().message();
  if (!r.ok()) return {};
  const nlohmann::json j = r->ToJson();
  std::printf("%s, %d views: MPJPE %s mm, assembled right %s, contact %s of %lld frames, %d switches, %d tracks\n",
              scene.c_str(), r->views, j["skeletons"]["refined"]["mpjpe_mm"].dump().c_str(),
              j["assembly"]["assembled_right"].dump().c_str(), j["assembly"]["contact_assembled_right"].dump().c_str(),
              static_cast<long long>(r->contact_frames), r->id_switches, r->tracks);
  return *r;
}

// Exact detections: what is left is the trunk's mapping onto the voxcap
// joints (chest and neck on a straight spine, docs/keypoints.md).
TEST(KeypointAccuracy, ExactDetectionsGiveTheJoints) {
  const KeypointRun r = RunScene("label_cross_two.yaml", 3, DetectorFaults::None());
  EXPECT_LT(r.score.refined.mpjpe_mm, 6);
  EXPECT_EQ(r.assembled_frames, r.assembly_frames);
  EXPECT_EQ(r.id_switches, 0);
  EXPECT_EQ(r.tracks, 2);
  EXPECT_EQ(r.unplaced_joint_share, 0);
}

// Two people walk past each other, shoulder to shoulder.
TEST(KeypointAccuracy, TwoPeoplePassingWithDetectorFaults) {
  for (int views : {3, 8}) {
    const KeypointRun r = RunScene("label_cross_two.yaml", views, DetectorFaults{});
    ASSERT_GT(r.assembly_frames, 60);
    ASSERT_GT(r.contact_frames, 0) << "the scene must bring the two into contact";
    EXPECT_LT(r.score.refined.mpjpe_mm, views == 8 ? 26 : 43) << views;
    EXPECT_GE(static_cast<double>(r.assembled_frames) / static_cast<double>(r.assembly_frames), 0.97);
    EXPECT_EQ(r.contact_assembled, r.contact_frames);
    EXPECT_EQ(r.id_switches, 0);
    EXPECT_EQ(r.tracks, 2);
    EXPECT_EQ(r.phantom_tracks, 0);
    EXPECT_GT(r.merged + r.swapped + r.false_people, 10) << "the faults must be there";
    EXPECT_GE(r.score.poses_fraction, 0.95);
  }
}

// Three dancers close together (the Perfume take).
TEST(KeypointAccuracy, ThreeDancersWithDetectorFaults) {
  const KeypointRun r = RunScene("label_perfume.yaml", 8, DetectorFaults{});
  EXPECT_LT(r.score.refined.mpjpe_mm, 30);
  EXPECT_GE(static_cast<double>(r.assembled_frames) / static_cast<double>(r.assembly_frames), 0.98);
  EXPECT_EQ(r.id_switches, 0);
  EXPECT_EQ(r.tracks, 3);
}

}  // namespace
}  // namespace voxcap
