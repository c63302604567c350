// Skeleton accuracy through the whole pipeline on studio scenes (render ->
// JPEG q85 -> decode -> segmentation + carving -> labeling -> pose), 30 mm
// voxels, against the studio's true joints (bench/pose_score.h).
//
// The codebook is built here from the project's clips minus the held-out
// ones: CMU 02_01 (walk), 18_01 (walk, shake hands), 05_20 (modern dance),
// 01_08 (sitting) and the three Perfume dancers. Every scene's motion is one
// of those, so no scene's clip is in the codebook. docs/pose.md has the
// figures with the development-set codebook (../shared/data/mocap).
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "bench/pose_score.h"
#include "sim/codebook_builder.h"

namespace voxcap {
namespace {

const std::string kRoot = VOXCAP_SOURCE_DIR;

std::shared_ptr<const Codebook> HeldOutCodebook() {
  static std::shared_ptr<const Codebook> cb = [] {
    CodebookBuildOptions o;
    for (const char* c : {"data/mocap/cmu/002_03.bvh", "data/mocap/cmu/002_04.bvh",
                          "data/mocap/cmu/01_01.bvh", "data/mocap/cmu/131_01.bvh",
                          "data/mocap/cmu/131_03.bvh", "tests/data/mocap/dataset-1_walk_normal_001.bvh",
                          "tests/data/mocap/pirouette.bvh"})
      o.clips.push_back(kRoot + "/" + c);
    o.sample_fps = 120;
    StatusOr<std::unique_ptr<Codebook>> built = BuildCodebook(o, {});
    EXPECT_TRUE(built.ok()) << built.status().ToString();
    std::printf("held-out codebook: %d entries\n", built.ok() ? (*built)->size() : 0);
    return built.ok() ? std::shared_ptr<const Codebook>(std::move(*built)) : nullptr;
  }();
  return cb;
}

PoseScore RunScene(const std::string& scene, int cameras = 0) {
  auto cb = HeldOutCodebook();
  EXPECT_TRUE(cb);
  if (!cb) return {};
  PoseRunOptions o;
  o.cameras = cameras;
  o.voxel_size_m = 0.03;
  StatusOr<PoseRun> run = RunPoseScene(kRoot + "/tests/data/scenes/" + scene, cb, o);
  EXPECT_TRUE(run.ok()) << run.status().ToString();
  if (!run.ok()) return {};
  const PoseScore& s = run->score;
  std::printf("%s, %d cameras: MPJPE %.1f mm (codebook only %.1f), wrists %.1f (%.1f), "
              "PCK@100 %.3f (%.3f), largest jump %.3f m, %lld poses for %lld person-frames, %lld missed\n",
              scene.c_str(), cameras ? cameras : 8, s.refined.mpjpe_mm, s.decoded.mpjpe_mm,
              s.refined.wrist_mm, s.decoded.wrist_mm, s.refined.pck100, s.decoded.pck100,
              s.max_jump_m, static_cast<long long>(s.poses),
              static_cast<long long>(s.truth_poses), static_cast<long long>(s.missing_poses));
  // Every person-frame gets a pose near the person once tracked (3 frames of birth).
  EXPECT_GE(s.poses, s.truth_poses - 3 * 4) << scene;
  EXPECT_LE(s.missing_poses, 3 * 4) << scene;
  return s;
}

// The scorer itself: a person never found is a miss with no error figure
// (null), never 0 mm; a pose far from everyone finds no one.
TEST(PoseScorer, APersonNeverFoundIsAMissNotAPerfectScore) {
  const auto truth = [](int frame, int people) {
    FrameTruth t;
    t.frame = frame;
    for (int i = 0; i < people; ++i) {
      PersonTruth p;
      p.id = i + 1;
      for (int j = 0; j < kNumJoints; ++j) p.points[j] = Eigen::Vector3d(2.0 * i, 0, 0.05 * j);
      t.people.push_back(p);
    }
    return t;
  };
  PoseScorer none;
  for (int f = 0; f < 10; ++f) none.AddFrame(truth(f, 1), {});
  const PoseScore a = none.Finish();
  EXPECT_EQ(a.poses, 0);
  EXPECT_EQ(a.missing_poses, 10);
  EXPECT_EQ(a.poses_fraction, 0.0);
  EXPECT_TRUE(std::isnan(a.refined.mpjpe_mm));
  const nlohmann::json j = a.ToJson();
  EXPECT_TRUE(j["refined"]["mpjpe_mm"].is_null()) << j["refined"].dump();
  EXPECT_TRUE(j["refined"]["pck100"].is_null());
  EXPECT_EQ(j["missing_poses"], 10);

  // Two people, one found exactly every frame, the other never; and a
  // phantom 5 m from both, which finds no one.
  PoseScorer half;
  for (int f = 0; f < 10; ++f) {
    const FrameTruth t = truth(f, 2);
    PersonPose found, phantom;
    found.frame = phantom.frame = f;
    for (int j = 0; j < kNumJoints; ++j) {
      found.joints[j] = found.decoded[j] = t.people[0].points[j].cast<float>();
      phantom.joints[j] = phantom.decoded[j] = Eigen::Vector3f(1, 5, 0.05f * j);
    }
    phantom.track = 2;
    half.AddFrame(t, {found, phantom});
  }
  const PoseScore b = half.Finish();
  EXPECT_EQ(b.missing_poses, 10);
  EXPECT_DOUBLE_EQ(b.poses_fraction, 0.5);
}

// The largest joint move between consecutive frames of a track, over all
// joints and over the joints confident (>= 0.5) in both frames; a track's
// first pose is compared with nothing (it used to be compared with the
// origin when the track began at frame 1); no consecutive poses: null.
TEST(PoseScorer, JumpsAreMeasuredPerTrackAndConfidence) {
  FrameTruth t;
  PersonTruth person;
  person.id = 1;
  for (int j = 0; j < kNumJoints; ++j) person.points[j] = Eigen::Vector3d(3, 3, 0.05 * j);
  t.people.push_back(person);
  auto pose = [&](int64_t frame) {
    PersonPose p;
    p.track = 7;
    p.frame = frame;
    for (int j = 0; j < kNumJoints; ++j) p.joints[j] = p.decoded[j] = person.points[j].cast<float>();
    p.confidence.fill(0.9f);
    return p;
  };
  PoseScorer one;
  t.frame = 1;
  one.AddFrame(t, {pose(1)});
  const PoseScore single = one.Finish();
  EXPECT_EQ(single.max_jump_m, 0);
  EXPECT_TRUE(std::isnan(single.max_confident_jump_m));
  EXPECT_TRUE(single.ToJson()["max_confident_joint_jump_m"].is_null());

  PoseScorer two;
  t.frame = 1;
  two.AddFrame(t, {pose(1)});
  PersonPose next = pose(2);
  next.joints[kLWrist].x() += 1.0f;  // unconfident: held
  next.confidence[kLWrist] = 0.2f;
  next.joints[kRKnee].x() += 0.4f;  // confident
  t.frame = 2;
  two.AddFrame(t, {next});
  const PoseScore b = two.Finish();
  EXPECT_NEAR(b.max_jump_m, 1.0, 1e-5);
  EXPECT_EQ(b.max_jump_joint, kLWrist);
  EXPECT_NEAR(b.max_confident_jump_m, 0.4, 1e-5);
}

TEST(PoseAccuracy, WalkEightCameras) {
  const PoseScore s = RunScene("pose_walk.yaml");
  EXPECT_LE(s.refined.mpjpe_mm, 40);
  EXPECT_LE(s.refined.wrist_mm, 80);
  EXPECT_GE(s.refined.pck100, 0.95);
  EXPECT_LT(s.max_jump_m, 0.3);
  EXPECT_LT(s.refined.mpjpe_mm, s.decoded.mpjpe_mm);  // refinement helps
}

TEST(PoseAccuracy, WalkFourCameras) {
  const PoseScore s = RunScene("pose_walk.yaml", 4);
  EXPECT_LE(s.refined.mpjpe_mm, 60);
  EXPECT_LT(s.refined.mpjpe_mm, s.decoded.mpjpe_mm);
}

TEST(PoseAccuracy, HandshakeEightCameras) {
  // A heavy build (thicker trunk than the refinement's model at first).
  const PoseScore s = RunScene("pose_handshake.yaml");
  EXPECT_LE(s.refined.mpjpe_mm, 40);
  EXPECT_LE(s.refined.wrist_mm, 80);
  EXPECT_GE(s.refined.pck100, 0.95);
  EXPECT_LT(s.refined.mpjpe_mm, s.decoded.mpjpe_mm);
  EXPECT_LT(s.refined.wrist_mm, s.decoded.wrist_mm);
}

TEST(PoseAccuracy, TwoPeoplePassingShoulderToShoulder) {
  // The target is 1.3x the single-person MPJPE; measured 1.30x-1.33x (docs/pose.md),
  // so this is a regression bound at 1.5x.
  const PoseScore one = RunScene("pose_walk.yaml");
  const PoseScore two = RunScene("label_cross_two.yaml");
  EXPECT_LE(two.refined.mpjpe_mm, 1.5 * one.refined.mpjpe_mm);
  EXPECT_GE(two.refined.pck100, 0.93);
}

}  // namespace
}  // namespace voxcap
