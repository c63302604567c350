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
#include "sim/scene.h"
#include "sim/studio.h"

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

// A keypoint session's checkpoint (its tracks and joint filters): a
// pipeline restored from it mid-scene goes on exactly as the one that
// never stopped, ids and joints alike; broken bytes are refused.
TEST(KeypointAccuracy, ACheckpointGoesOnExactly) {
  StatusOr<SceneSpec> scene = LoadScene(Scene("label_cross_two.yaml"));
  ASSERT_TRUE(scene.ok());
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  ASSERT_TRUE(studio.ok());
  const SyntheticDetector detector((*studio)->rig(), {});
  auto a = CapturePipeline::Create((*studio)->rig(), {}, nullptr);
  auto b = CapturePipeline::Create((*studio)->rig(), {}, nullptr);
  ASSERT_TRUE(a.ok() && b.ok());
  std::string state;
  int checked = 0;
  for (int f = 0; f < 60; ++f) {
    const FrameTruth truth = (*studio)->Truth(f);
    const KeypointFrame d = detector.Detect(truth);
    FrameOutput oa, ob;
    ASSERT_TRUE((*a)->ProcessKeypoints(d.views, f, truth.timestamp_us, &oa).ok());
    if (f == 30) {
      state = (*a)->LabelState();
      // Broken bytes: refused, and b is left as it was (fresh).
      for (size_t cut : {size_t{3}, state.size() / 2, state.size() - 1})
        EXPECT_EQ((*b)->RestoreState(state.substr(0, cut), {}, 1).code(), StatusCode::kDataLoss) << cut;
      std::string flipped = state;
      flipped[flipped.size() / 3] ^= 0x5a;
      const Status st = (*b)->RestoreState(flipped, {}, 1);
      EXPECT_TRUE(st.ok() || st.code() == StatusCode::kDataLoss) << st.ToString();
      ASSERT_TRUE((*b)->RestoreState(state, {}, 1).ok());
      continue;
    }
    if (f < 30) continue;
    ASSERT_TRUE((*b)->ProcessKeypoints(d.views, f, truth.timestamp_us, &ob).ok());
    ASSERT_EQ(oa.poses.size(), ob.poses.size()) << f;
    for (size_t i = 0; i < oa.poses.size(); ++i) {
      EXPECT_EQ(oa.poses[i].track, ob.poses[i].track) << f;
      for (int j = 0; j < kNumJoints; ++j) EXPECT_EQ(oa.poses[i].joints[j], ob.poses[i].joints[j]) << f << " " << j;
      ++checked;
    }
    EXPECT_EQ(oa.labels.events.size(), ob.labels.events.size()) << f;
  }
  EXPECT_GE(checked, 2 * 29);
}

}  // namespace
}  // namespace voxcap
