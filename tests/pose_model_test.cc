// The codebook builder and the articulated refinement, against bodies of the
// studio's body model whose joints are known exactly.
#include <cmath>
#include <fstream>
#include <iterator>
#include <numbers>

#include <gtest/gtest.h>

#include <numeric>
#include <random>

#include "pipeline/pose/estimator.h"
#include "pipeline/pose/keypoint_rays.h"
#include "pipeline/pose/refine.h"
#include "sim/codebook_builder.h"
#include "sim/scene.h"

namespace voxcap {
namespace {

const std::string kClip = std::string(VOXCAP_SOURCE_DIR) + "/data/mocap/cmu/131_01.bvh";

// A clip pose scaled to `height`, turned by `yaw` and standing at `at`.
BodyPoints Placed(const MocapClip& clip, double t, double yaw, const Eigen::Vector2d& at,
                  double height = 1.75) {
  BodyPoints p = CanonicalPose(clip.Sample(t), clip.height_m, height);
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (auto& q : p) q = r * q + Eigen::Vector3d(at.x(), at.y(), 0);
  return p;
}

JointPositions Joints(const BodyPoints& p) {
  JointPositions j;
  for (int k = 0; k < kNumJoints; ++k) j[k] = p[k].cast<float>();
  return j;
}

double MeanErrorMm(const JointPositions& a, const JointPositions& b) {
  double s = 0;
  for (int k = 0; k < kNumJoints; ++k) s += static_cast<double>((a[k] - b[k]).norm());
  return 1e3 * s / static_cast<double>(kNumJoints);
}

TEST(CodebookBuilder, CanonicalAndMirroredPoses) {
  StatusOr<MocapClip> clip = LoadMocapClip(kClip, {});
  ASSERT_TRUE(clip.ok());
  const BodyPoints c = CanonicalPose(clip->Sample(3.0), clip->height_m, 1.75);
  EXPECT_NEAR(FacingDirection(c).x(), 1.0, 1e-9);
  EXPECT_NEAR(c[kPelvis].x(), 0, 1e-9);
  EXPECT_NEAR(c[kPelvis].y(), 0, 1e-9);
  const BodyPoints m = MirrorPose(c);
  EXPECT_NEAR(m[kLWrist].y(), -c[kRWrist].y(), 1e-12);
  EXPECT_NEAR(FacingDirection(m).x(), 1.0, 1e-9);  // still facing +x
  const BodyPoints mm = MirrorPose(m);
  for (int k = 0; k < kNumBodyPoints; ++k) EXPECT_NEAR((mm[k] - c[k]).norm(), 0, 1e-12);
}

TEST(CodebookBuilder, HullContainsTheSolidBody) {
  StatusOr<MocapClip> clip = LoadMocapClip(kClip, {});
  ASSERT_TRUE(clip.ok());
  const auto body = BuildBody(CanonicalPose(clip->Sample(2.0), clip->height_m, 1.75), {});
  const Eigen::Vector3f off(0.01f, 0.02f, 0.005f);
  const auto solid = VoxelizeBody(body, 0.03f, off);
  const auto hull = VoxelizeBodyHull(body, 0.03f, off, 8);
  EXPECT_GT(solid.size(), 1500u);
  EXPECT_GT(hull.size(), solid.size());
  EXPECT_LT(hull.size(), 2 * solid.size());
  // Every solid voxel centre is inside the body.
  for (const auto& p : solid) EXPECT_GT(BodyDepth(body, p), 0);
}

TEST(CodebookBuilder, RetrievesATurnedPoseOfItsClipWithItsHeading) {
  CodebookBuildOptions o;
  o.clips = {kClip};
  o.render = CodebookRender::kSolid;  // queried with solid bodies below
  StatusOr<std::unique_ptr<Codebook>> cb = BuildCodebook(o, {});
  ASSERT_TRUE(cb.ok()) << cb.status().ToString();
  StatusOr<MocapClip> clip = LoadMocapClip(kClip, {});
  ASSERT_TRUE(clip.ok());
  int good = 0, n = 0;
  for (double t : {1.52, 3.07, 4.61, 6.13, 7.4}) {
    const double yaw = 3 * 2 * std::numbers::pi / kAngleBins + 0.03;  // 3 bins + 1.7 degrees
    const BodyPoints truth = Placed(*clip, t, yaw, {0.8, -0.5});
    const auto body = BuildBody(truth, {});
    const auto pts = VoxelizeBody(body, 0.03f, Eigen::Vector3f(0.004f, 0.011f, 0.02f));
    CylinderFeature f;
    ComputeCylinderFeature(pts, 0, 1.75f, &f);
    std::vector<PoseCandidate> hits;
    (*cb)->Query(f.values.data(), {}, &hits);
    ASSERT_FALSE(hits.empty());
    const JointPositions placed = PlaceEntry(**cb, hits[0], 1.75f, f.axis, 0);
    const double err = MeanErrorMm(placed, Joints(truth));
    ++n;
    good += err < 45;
    EXPECT_NEAR(hits[0].shift, 3, 1) << "t " << t;
    EXPECT_LT(err, 80) << "t " << t;
  }
  EXPECT_GE(good, n - 1);
  EXPECT_FALSE(BuildCodebook({}, {}).ok());
}

// The same clips, named in another order and by another path, give the
// same codebook and the same index graph, byte for byte (merging and the
// index depend on the order entries come in; parallel index inserts would
// give another graph every build).
TEST(CodebookBuilder, TheSameClipsInAnyOrderGiveTheSameCodebook) {
  const std::string dir = std::string(VOXCAP_SOURCE_DIR) + "/data/mocap/cmu/";
  auto build = [](std::vector<std::string> clips, const std::string& out, uint64_t seed = 1) -> std::string {
    CodebookBuildOptions o;
    o.clips = std::move(clips);
    o.seed = seed;
    o.sample_fps = 10;
    o.render = CodebookRender::kSolid;
    StatusOr<std::unique_ptr<Codebook>> cb = BuildCodebook(o, {});
    EXPECT_TRUE(cb.ok()) << cb.status().ToString();
    if (!cb.ok()) return "";
    EXPECT_TRUE((*cb)->Save(out).ok());
    std::ifstream f(out, std::ios::binary), g(out + ".hnsw", std::ios::binary);
    std::string index(std::istreambuf_iterator<char>(g), {});
    EXPECT_GT(index.size(), 1000u);
    return std::string(std::istreambuf_iterator<char>(f), {}) + index;
  };
  const std::string tmp = ::testing::TempDir();
  const std::string a = build({dir + "18_01.bvh", dir + "002_01.bvh", dir + "131_03.bvh"}, tmp + "/order_a.vxcb");
  const std::string b = build({dir + "131_03.bvh", dir + "../cmu/002_01.bvh", dir + "18_01.bvh"},
                              tmp + "/order_b.vxcb");
  ASSERT_GT(a.size(), 1000u);
  EXPECT_TRUE(a == b) << "sizes " << a.size() << " and " << b.size();
  // Another placement seed is another codebook (voxcap-codebook --seed).
  const std::string c = build({dir + "18_01.bvh", dir + "002_01.bvh", dir + "131_03.bvh"}, tmp + "/seed_2.vxcb", 2);
  EXPECT_EQ(a.size(), c.size());
  EXPECT_FALSE(a == c);
}

class Refine : public ::testing::Test {
 protected:
  void SetUp() override {
    StatusOr<MocapClip> clip = LoadMocapClip(kClip, {});
    ASSERT_TRUE(clip.ok());
    truth_ = Placed(*clip, 5.0, 0.7, {0.4, 0.3});
    other_ = Placed(*clip, 5.75, 0.7, {0.4, 0.3});  // later in the walk: arms and legs elsewhere
    before_ = Placed(*clip, 5.0 - 1.0 / 30, 0.7, {0.4, 0.3});  // the frame before
    voxels_ = VoxelizeBody(BuildBody(truth_, {}), 0.03f, Eigen::Vector3f(0.01f, 0.0f, 0.02f));
    model_ = BodyModel::FromJoints(Joints(truth_), 1.75f);
  }
  // The truth with the root shifted and the left forearm and right shin
  // swung by ~30 degrees.
  JointPositions Perturbed() const {
    JointPositions init = Joints(truth_);
    for (auto& j : init) j += Eigen::Vector3f(0.04f, -0.03f, 0.02f);
    const Eigen::Matrix3f r = Eigen::AngleAxisf(0.5f, Eigen::Vector3f::UnitY()).toRotationMatrix();
    init[kLWrist] = init[kLElbow] + r * (init[kLWrist] - init[kLElbow]);
    init[kRAnkle] = init[kRKnee] + r * (init[kRAnkle] - init[kRKnee]);
    return init;
  }
  // The ring of four cameras VoxelizeBodyHull carves with, and its hull of
  // the truth (phantom volume included).
  static Rig FourCameraRing() {
    RingSpec ring;
    ring.cameras = 4;
    ring.radius_m = 4.2;
    ring.target = {0, 0, 0.9};
    return MakeRingRig(ring, 1);
  }
  std::vector<Eigen::Vector3f> FourCameraHull() const {
    return VoxelizeBodyHull(BuildBody(truth_, {}), 0.03f, Eigen::Vector3f(0.01f, 0.0f, 0.02f), 4);
  }
  BodyPoints truth_, other_, before_;
  std::vector<Eigen::Vector3f> voxels_;
  BodyModel model_;
};

TEST_F(Refine, RecoversJointsFromAPerturbedStart) {
  const JointPositions init = Perturbed();
  const double before = MeanErrorMm(init, Joints(truth_));
  PoseRefiner refiner({});
  RefineResult out;
  ASSERT_TRUE(refiner.Refine(voxels_, 0.03f, model_, init, {}, nullptr, 0, &out).ok());
  const double after = MeanErrorMm(out.joints, Joints(truth_));
  std::printf("refine: %.1f mm -> %.1f mm in %d iterations\n", before, after, out.iterations);
  EXPECT_LT(after, 25);
  EXPECT_LT(after, 0.5 * before);
  for (float c : out.confidence) EXPECT_GT(c, 0.5f);
  // Bone lengths are the model's.
  for (int j = 1; j < kNumJoints; ++j)
    EXPECT_NEAR((out.joints[j] - out.joints[JointParent(j)]).norm(), model_.bone_m[j], 1e-4);
}

TEST_F(Refine, RecombinationTakesTheLimbThatExplainsTheVoxels) {
  // Start from another pose of the clip; the true pose is one of the alternatives.
  const JointPositions init = Joints(other_);
  const std::vector<JointPositions> alts = {Joints(other_), Joints(truth_)};
  PoseRefiner refiner({});
  RefineResult with, without;
  ASSERT_TRUE(refiner.Refine(voxels_, 0.03f, model_, init, alts, nullptr, 0, &with).ok());
  ASSERT_TRUE(refiner.Refine(voxels_, 0.03f, model_, init, {}, nullptr, 0, &without).ok());
  const double e_with = MeanErrorMm(with.joints, Joints(truth_));
  const double e_without = MeanErrorMm(without.joints, Joints(truth_));
  std::printf("init %.1f mm; ", MeanErrorMm(init, Joints(truth_)));
  for (int k = 0; k < kNumJoints; ++k) std::printf("%d:%.0f ", k, 1e3 * (with.joints[k] - Joints(truth_)[k]).norm());
  std::printf("\nfrom another pose: %.1f mm with recombination (%d limbs), %.1f mm without\n",
              e_with, with.limbs_replaced, e_without);
  EXPECT_GE(with.limbs_replaced, 1);
  EXPECT_LT(e_with, 40);
  EXPECT_LE(e_with, e_without + 1);
}

TEST_F(Refine, AWrongRetrievalIsOutFittedByThePreviousPose) {
  // The decoder retrieved a pose from elsewhere in the walk (no alternative
  // holds the true limbs); the previous frame's pose, moved with the person,
  // is the second start, and its fit explains the voxels better.
  const JointPositions decoded = Joints(other_), predicted = Joints(before_);
  RefineOptions on, off;
  on.track_hypothesis = true;
  off.track_hypothesis = false;
  RefineResult tracked, alone;
  ASSERT_TRUE(PoseRefiner(on).Refine(voxels_, 0.03f, model_, decoded, {}, &predicted, 1.0f / 30, &tracked,
                                     &predicted).ok());
  ASSERT_TRUE(PoseRefiner(off).Refine(voxels_, 0.03f, model_, decoded, {}, &predicted, 1.0f / 30, &alone,
                                      &predicted).ok());
  const double e_tracked = MeanErrorMm(tracked.joints, Joints(truth_));
  const double e_alone = MeanErrorMm(alone.joints, Joints(truth_));
  std::printf("wrong retrieval (%.1f mm off): %.1f mm with the track hypothesis, %.1f mm without\n",
              MeanErrorMm(decoded, Joints(truth_)), e_tracked, e_alone);
  EXPECT_TRUE(tracked.started_from_prediction);
  EXPECT_FALSE(alone.started_from_prediction);
  // Where the two fits placed a joint far apart, it is reported uncertain;
  // where they agree, not.
  int uncertain = 0, agreed = 0;
  for (int j = 0; j < kNumJoints; ++j) {
    const float apart = (tracked.joints[j] - alone.joints[j]).norm();
    std::printf("%s %.0f mm apart, confidence %.2f\n", std::string(JointName(j)).c_str(), 1e3 * apart,
                tracked.confidence[j]);
    if (apart > 0.2f) {
      ++uncertain;
      EXPECT_LT(tracked.confidence[j], 0.1f) << JointName(j);
    }
    if (apart < 0.05f) {
      ++agreed;
      EXPECT_GT(tracked.confidence[j], 0.5f) << JointName(j);
    }
  }
  EXPECT_GT(uncertain, 0);
  EXPECT_GT(agreed, 0);
  EXPECT_LT(e_tracked, 25);
  EXPECT_GT(e_alone, e_tracked + 10);
}

TEST_F(Refine, ALostTrackDoesNotOverruleARightRetrieval) {
  // The other way round: the prediction is wrong (the track lost the pose),
  // the decoded pose is the frame before's; the decoded fit is kept.
  const JointPositions decoded = Joints(before_), predicted = Joints(other_);
  RefineOptions on;
  on.track_hypothesis = true;
  RefineResult out;
  ASSERT_TRUE(PoseRefiner(on).Refine(voxels_, 0.03f, model_, decoded, {}, nullptr, 1.0f / 30, &out, &predicted).ok());
  EXPECT_FALSE(out.started_from_prediction);
  EXPECT_LT(MeanErrorMm(out.joints, Joints(truth_)), 25);
}

// The body fit measures the person's bones: from a model whose legs are
// 15 % short, arms 12 % long and spine 10 % short, one frame of the true
// body's voxels brings the lengths most of the way back.
TEST_F(Refine, TheBodyFitMeasuresTheBones) {
  BodyModel wrong = model_;
  for (int j : {kLKnee, kRKnee, kLAnkle, kRAnkle}) wrong.bone_m[j] *= 0.85f;
  for (int j : {kLElbow, kRElbow, kLWrist, kRWrist}) wrong.bone_m[j] *= 1.12f;
  for (int j : {kChest, kNeck}) wrong.bone_m[j] *= 0.9f;
  // The true pose's directions on the wrong bones.
  const JointPositions truth = Joints(truth_);
  JointPositions init;
  init[0] = truth[0];
  for (int j = 1; j < kNumJoints; ++j)
    init[j] = init[JointParent(j)] + wrong.bone_m[j] * (truth[j] - truth[JointParent(j)]).normalized();
  auto bone_error_mm = [&](const std::array<float, kNumJoints>& b) {
    double sum = 0;
    for (int j = 1; j < kNumJoints; ++j) sum += std::abs(b[j] - model_.bone_m[j]);
    return 1e3 * sum / (kNumJoints - 1);
  };
  RefineOptions o;
  o.fit_body = true;
  o.body_min_confidence = 0;
  RefineResult out;
  ASSERT_TRUE(PoseRefiner(o).Refine(voxels_, 0.03f, wrong, init, {}, nullptr, 0, &out).ok());
  ASSERT_TRUE(out.body_fitted);
  const double before = bone_error_mm(wrong.bone_m), after = bone_error_mm(out.body_bone_m);
  std::printf("bone lengths: %.1f mm off -> %.1f mm off\n", before, after);
  for (int j = 1; j < kNumJoints; ++j)
    std::printf("  %s: true %.0f, model %.0f, fitted %.0f mm\n", std::string(JointName(j)).c_str(),
                1e3 * model_.bone_m[j], 1e3 * wrong.bone_m[j], 1e3 * out.body_bone_m[j]);
  EXPECT_LT(after, 0.5 * before);
  // Left and right are one length.
  EXPECT_FLOAT_EQ(out.body_bone_m[kLKnee] / wrong.bone_m[kLKnee], out.body_bone_m[kRKnee] / wrong.bone_m[kRKnee]);
  // The fitted pose is the frame's pose, with the model's bones.
  for (int j = 1; j < kNumJoints; ++j)
    EXPECT_NEAR((out.joints[j] - out.joints[JointParent(j)]).norm(), wrong.bone_m[j], 1e-4);
  // Without the option, or on a frame not every joint of which is confident, no body fit.
  RefineResult plain;
  ASSERT_TRUE(PoseRefiner({}).Refine(voxels_, 0.03f, wrong, init, {}, nullptr, 0, &plain).ok());
  EXPECT_FALSE(plain.body_fitted);
  o.body_min_confidence = 1.01f;
  EXPECT_EQ(PoseRefiner(o).Refine(voxels_, 0.03f, wrong, init, {}, nullptr, 0, &plain).code(),
            StatusCode::kInvalidArgument);
}

// The silhouettes against phantom volume: four cameras carve a hull with
// wedges of volume no body part is in, which the coverage of the hull's
// voxels pulls the limbs into; the rays through each view's outline only
// ask that some part of the body lies along them. From the perturbed start
// of RecoversJointsFromAPerturbedStart, and from another pose of the walk
// with the true one among the alternatives (limb recombination).
TEST_F(Refine, TheSilhouettesHoldAgainstPhantomVolume) {
  const Rig rig = FourCameraRing();
  const std::vector<Eigen::Vector3f> hull = FourCameraHull();
  ASSERT_GT(hull.size(), voxels_.size() * 11 / 10);  // phantom volume
  const JointPositions perturbed = Perturbed();
  RefineOptions with, without;
  with.silhouette_weight = 1.0f;
  without.silhouette_weight = 0.0f;
  const std::vector<JointPositions> alts = {Joints(other_), Joints(truth_)};
  for (int k = 0; k < 2; ++k) {
    const JointPositions init = k == 0 ? perturbed : Joints(other_);
    const std::span<const JointPositions> offered(alts.data(), k == 0 ? 0 : alts.size());
    RefineResult a, b, c;
    ASSERT_TRUE(PoseRefiner(without).Refine(hull, 0.03f, model_, init, offered, nullptr, 0, &a, nullptr, rig.cameras).ok());
    ASSERT_TRUE(PoseRefiner(with).Refine(hull, 0.03f, model_, init, offered, nullptr, 0, &b, nullptr, rig.cameras).ok());
    // The option without cameras is the fit without silhouettes.
    ASSERT_TRUE(PoseRefiner(with).Refine(hull, 0.03f, model_, init, offered, nullptr, 0, &c).ok());
    const double e_without = MeanErrorMm(a.joints, Joints(truth_)), e_with = MeanErrorMm(b.joints, Joints(truth_));
    std::printf("4-camera hull (%zu voxels, solid %zu), start %.1f mm: %.1f mm without silhouettes, %.1f mm with\n",
                hull.size(), voxels_.size(), MeanErrorMm(init, Joints(truth_)), e_without, e_with);
    for (int j = 0; j < kNumJoints; ++j)
      std::printf("  %s %.0f -> %.0f mm\n", std::string(JointName(j)).c_str(),
                  1e3 * (a.joints[j] - Joints(truth_)[j]).norm(), 1e3 * (b.joints[j] - Joints(truth_)[j]).norm());
    EXPECT_LT(e_with, e_without);
    EXPECT_EQ(MeanErrorMm(c.joints, a.joints), 0);
  }
}

// What a detector reports of `p` in every camera of `rig`: the true
// joints (shoulders to ankles, the head's ears either side of the head
// joint) with `noise_px` of pixel noise, confidence 0.9.
std::vector<std::vector<Detection2D>> Detect(const Rig& rig, const std::vector<BodyPoints>& people, double noise_px,
                                             std::mt19937* rng) {
  std::normal_distribution<double> noise(0, noise_px);
  std::vector<std::vector<Detection2D>> views(rig.cameras.size());
  for (size_t v = 0; v < rig.cameras.size(); ++v)
    for (const BodyPoints& p : people) {
      Detection2D d{};
      const Eigen::Vector3d side = (p[kLHip] - p[kRHip]).normalized();
      auto put = [&](int k, const Eigen::Vector3d& x) {
        Eigen::Vector2d px;
        if (!rig.cameras[v].Project(x, &px)) return;
        d[k] = {px.x() + noise(*rng), px.y() + noise(*rng), 0.9f};
      };
      for (int k = kCocoLShoulder; k < kCocoKeypoints; ++k) put(k, p[k]);
      put(kCocoLEar, p[kHead] + 0.075 * side);
      put(kCocoREar, p[kHead] - 0.075 * side);
      views[v].push_back(d);
    }
  return views;
}

// Hybrid mode: the detectors' keypoints as rays in the fit. On the
// 4-camera hull of TheSilhouettesHoldAgainstPhantomVolume, from the same
// two starts, the keypoints (3 px of noise) place the joints nearer the
// truth than the voxels alone; a view whose detection is another pose's
// (a wrong association) is outweighed by the three right ones (Huber).
TEST_F(Refine, KeypointRaysPlaceTheJointsThePhantomVolumeHides) {
  const Rig rig = FourCameraRing();
  const std::vector<Eigen::Vector3f> hull = FourCameraHull();
  std::mt19937 rng(7);
  const auto detections = Detect(rig, {truth_}, 3.0, &rng);
  const std::vector<int> every_view(rig.cameras.size(), 0);
  std::vector<JointRay> rays, wrong;
  KeypointRays(rig.cameras, detections, every_view, {}, &rays);
  ASSERT_EQ(rays.size(), 4u * 13);
  // View 2's detection replaced by another pose's.
  auto mixed = detections;
  mixed[2] = Detect(rig, {other_}, 3.0, &rng)[2];
  KeypointRays(rig.cameras, mixed, every_view, {}, &wrong);
  const JointPositions perturbed = Perturbed();
  const std::vector<JointPositions> alts = {Joints(other_)};
  for (int k = 0; k < 2; ++k) {
    const JointPositions init = k == 0 ? perturbed : Joints(other_);
    const std::span<const JointPositions> offered(alts.data(), k == 0 ? 0 : alts.size());
    RefineResult a, b, c, off;
    PoseRefiner refiner({});
    ASSERT_TRUE(refiner.Refine(hull, 0.03f, model_, init, offered, nullptr, 0, &a, nullptr, rig.cameras).ok());
    ASSERT_TRUE(refiner.Refine(hull, 0.03f, model_, init, offered, nullptr, 0, &b, nullptr, rig.cameras, rays).ok());
    ASSERT_TRUE(refiner.Refine(hull, 0.03f, model_, init, offered, nullptr, 0, &c, nullptr, rig.cameras, wrong).ok());
    RefineOptions no_weight;
    no_weight.keypoint_weight = 0;
    ASSERT_TRUE(PoseRefiner(no_weight).Refine(hull, 0.03f, model_, init, offered, nullptr, 0, &off, nullptr,
                                              rig.cameras, rays).ok());
    const double e_voxels = MeanErrorMm(a.joints, Joints(truth_)), e_keypoints = MeanErrorMm(b.joints, Joints(truth_)),
                 e_wrong = MeanErrorMm(c.joints, Joints(truth_));
    std::printf("4-camera hull, start %.1f mm: voxels alone %.1f mm, with keypoints %.1f mm, one view wrong %.1f mm\n",
                MeanErrorMm(init, Joints(truth_)), e_voxels, e_keypoints, e_wrong);
    EXPECT_LT(e_keypoints, 0.75 * e_voxels);
    EXPECT_LT(e_keypoints, 30);
    EXPECT_LT(e_wrong, e_voxels);
    EXPECT_EQ(MeanErrorMm(off.joints, a.joints), 0);  // weight 0: the rays are ignored
  }
  // Rays that are not rays are refused.
  std::vector<JointRay> bad = rays;
  bad[0].direction *= 2;
  RefineResult out;
  EXPECT_EQ(PoseRefiner({}).Refine(hull, 0.03f, model_, perturbed, {}, nullptr, 0, &out, nullptr, rig.cameras, bad).code(),
            StatusCode::kInvalidArgument);
  bad = rays;
  bad[3].joint = kNumJoints;
  EXPECT_EQ(PoseRefiner({}).Refine(hull, 0.03f, model_, perturbed, {}, nullptr, 0, &out, nullptr, rig.cameras, bad).code(),
            StatusCode::kInvalidArgument);
}

// Detections go to the person of the labeled volume they fall on: three
// people (two of them side by side, 0.6 m apart), each view's detections
// shuffled, a false detection beside them and one person missed in a view.
TEST(Hybrid, DetectionsGoToThePeopleTheyFallOn) {
  StatusOr<MocapClip> clip = LoadMocapClip(kClip, {});
  ASSERT_TRUE(clip.ok());
  const std::vector<BodyPoints> people = {Placed(*clip, 2.0, 0.3, {-0.3, 0.2}), Placed(*clip, 4.0, 2.0, {0.3, 0.2}),
                                          Placed(*clip, 6.0, -1.0, {0.5, -1.2})};
  std::vector<std::vector<Eigen::Vector3f>> voxels;
  for (const BodyPoints& p : people) voxels.push_back(VoxelizeBody(BuildBody(p, {}), 0.03f, Eigen::Vector3f::Zero()));
  const std::vector<std::span<const Eigen::Vector3f>> spans(voxels.begin(), voxels.end());
  RingSpec ring;
  ring.cameras = 6;
  ring.radius_m = 4.0;
  ring.target = {0, 0, 0.9};
  const Rig rig = MakeRingRig(ring, 1);
  std::mt19937 rng(3);
  auto detections = Detect(rig, people, 2.0, &rng);
  // Owner of every detection, then shuffled; view 1 misses person 2, view
  // 4 has a false person (a copy of person 0 moved 150 px aside).
  std::vector<std::vector<int>> owner(rig.cameras.size());
  for (size_t v = 0; v < detections.size(); ++v) {
    owner[v] = {0, 1, 2};
    if (v == 1) detections[v].pop_back(), owner[v].pop_back();
    if (v == 4) {
      Detection2D f = detections[v][0];
      for (Keypoint2D& k : f) k.x += 150;
      detections[v].push_back(f);
      owner[v].push_back(-1);
    }
    std::vector<size_t> order(detections[v].size());
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<Detection2D> d;
    std::vector<int> o;
    for (size_t i : order) d.push_back(detections[v][i]), o.push_back(owner[v][i]);
    detections[v] = d;
    owner[v] = o;
  }
  std::vector<std::vector<int>> assigned;
  ASSERT_TRUE(AssignDetections(rig.cameras, spans, 0.03f, detections, {}, &assigned).ok());
  ASSERT_EQ(assigned.size(), 3u);
  int right = 0, total = 0;
  for (int p = 0; p < 3; ++p)
    for (size_t v = 0; v < rig.cameras.size(); ++v) {
      if (v == 1 && p == 2) {
        EXPECT_EQ(assigned[p][v], -1);  // not detected in this view: nobody else's detection
        continue;
      }
      ++total;
      right += assigned[p][v] >= 0 && owner[v][static_cast<size_t>(assigned[p][v])] == p;
    }
  // Side by side, one of the two may hide most of the other in one view.
  EXPECT_GE(right, total - 1);
  for (size_t v = 0; v < rig.cameras.size(); ++v)
    for (int p = 0; p < 3; ++p) {
      if (assigned[p][v] >= 0) {
        EXPECT_NE(owner[v][static_cast<size_t>(assigned[p][v])], -1);  // never the false one
      }
    }
  std::printf("%d of %d (person, view) pairs got their own detection\n", right, total);
  // Hostile detections are refused, naming the keypoint.
  detections[0][0][3].confidence = 2;
  const Status s = AssignDetections(rig.cameras, spans, 0.03f, detections, {}, &assigned);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("keypoint 3"), std::string::npos) << s.message();
}

// Hostile geometry: a 16384-pixel square camera and a person's voxels a
// few centimetres from its lens. The depth buffer stays at most 2^20 cells
// and a voxel covers at most 33 x 33 of them, so this is quick and small
// (ASan checks the bounds); the detection still goes to the person.
TEST(Hybrid, HugeViewsAndVoxelsAtTheLensStayBounded) {
  Camera cam;
  cam.name = "huge";
  cam.width = cam.height = kMaxCameraSide;
  cam.fx = cam.fy = 8000;
  cam.cx = cam.cy = kMaxCameraSide / 2.0;
  cam.cam_from_world = Eigen::Isometry3d::Identity();  // looking along +z from the origin
  std::vector<Eigen::Vector3f> voxels;
  for (int i = 0; i < 2000; ++i)
    voxels.emplace_back(0.001f * (i % 40) - 0.02f, 0.001f * (i / 40 % 50) - 0.025f, 0.02f);
  const std::vector<std::span<const Eigen::Vector3f>> people = {voxels};
  Detection2D d{};
  for (Keypoint2D& k : d) k = {cam.cx + 10, cam.cy - 10, 0.9f};
  std::vector<std::vector<int>> assigned;
  ASSERT_TRUE(AssignDetections({cam}, people, 0.03f, {{d}}, {}, &assigned).ok());
  ASSERT_EQ(assigned.size(), 1u);
  EXPECT_EQ(assigned[0][0], 0);
}

TEST_F(Refine, BadInputIsRefused) {
  PoseRefiner refiner({});
  RefineResult out;
  EXPECT_EQ(refiner.Refine({}, 0.03f, model_, Joints(truth_), {}, nullptr, 0, &out).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(refiner.Refine(voxels_, 0, model_, Joints(truth_), {}, nullptr, 0, &out).code(),
            StatusCode::kInvalidArgument);
  BodyModel zero;
  EXPECT_EQ(refiner.Refine(voxels_, 0.03f, zero, Joints(truth_), {}, nullptr, 0, &out).code(),
            StatusCode::kInvalidArgument);
  RefineOptions bad;
  bad.silhouette_rays = 0;
  EXPECT_EQ(PoseRefiner(bad).Refine(voxels_, 0.03f, model_, Joints(truth_), {}, nullptr, 0, &out).code(),
            StatusCode::kInvalidArgument);
  bad = {};
  bad.iterations = 0;
  EXPECT_EQ(PoseRefiner(bad).Refine(voxels_, 0.03f, model_, Joints(truth_), {}, nullptr, 0, &out).code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace voxcap
