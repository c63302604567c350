#include "sim/bvh.h"

#include <filesystem>
#include <random>

#include <gtest/gtest.h>

#include "sim/mocap.h"

namespace voxcap {
namespace {

namespace fs = std::filesystem;
const std::string kSrc = VOXCAP_SOURCE_DIR;

struct Format {
  const char* path;
  int frames;
  int joints;  // without end sites
  double frame_time;
  const char* root;
  std::vector<BvhChannel> root_channels;
  double unit_m;  // expected detected unit
  int up_axis;    // expected file up axis
};

using C = BvhChannel;
const std::vector<Format>& Formats() {
  static const std::vector<Format> kFormats = {
      // CMU cgspeed 3dsMax-friendly: ASF units, Y up, ZYX.
      {"data/mocap/cmu/131_01.bvh", 994, 31, 0.0083333, "Hips",
       {C::kXposition, C::kYposition, C::kZposition, C::kZrotation, C::kYrotation, C::kXrotation},
       0.0254 / 0.45, 1},
      // CMU cgspeed MotionBuilder-friendly.
      {"data/mocap/cmu/05_20-mb.bvh", 1096, 31, 0.0083333, "Hips",
       {C::kXposition, C::kYposition, C::kZposition, C::kZrotation, C::kYrotation, C::kXrotation},
       0.0254 / 0.45, 1},
      // CMU direct AMC->BVH, ASF joint names.
      {"data/mocap/cmu/18_01.bvh", 303, 31, 0.033333, "hip",
       {C::kXposition, C::kYposition, C::kZposition, C::kZrotation, C::kYrotation, C::kXrotation},
       0.0254 / 0.45, 1},
      // iClone CC rig rooted at RL_BoneRoot: Z-up offsets, but the root's -90 deg
      // X rotation makes the posed skeleton Y-up in the file's world frame.
      {"data/mocap/cmu/002_01.bvh", 171, 101, 0.016667, "RL_BoneRoot",
       {C::kXposition, C::kYposition, C::kZposition, C::kZrotation, C::kYrotation, C::kXrotation},
       0.01, 1},
      // iClone CC rig, Y up (CC_Base_Hip), cm.
      {"data/mocap/cmu/002_04.bvh", 241, 100, 0.016667, "CC_Base_Hip",
       {C::kXposition, C::kYposition, C::kZposition, C::kZrotation, C::kYrotation, C::kXrotation},
       0.01, 1},
      // Daz-friendly CMU skeleton, ~cm, ZXY on joints.
      {"tests/data/mocap/pirouette.bvh", 592, 43, 0.00833333, "hip",
       {C::kXposition, C::kYposition, C::kZposition, C::kZrotation, C::kYrotation, C::kXrotation},
       0.01, 1},
      // Bandai: six channels on every joint, ZXY, cm.
      {"tests/data/mocap/dataset-1_walk_normal_001.bvh", 195, 22, 0.0333333, "joint_Root",
       {C::kXposition, C::kYposition, C::kZposition, C::kZrotation, C::kXrotation, C::kYrotation},
       0.01, 1},
      // Perfume: YXZ, 40 fps, cm.
      {"tests/data/mocap/aachan.bvh", 2820, 23, 0.025, "Hips",
       {C::kXposition, C::kYposition, C::kZposition, C::kYrotation, C::kXrotation, C::kZrotation},
       0.01, 1},
  };
  return kFormats;
}

TEST(Bvh, ParsesEveryFormat) {
  for (const Format& f : Formats()) {
    SCOPED_TRACE(f.path);
    StatusOr<BvhMotion> bvh = ReadBvh(kSrc + "/" + f.path);
    ASSERT_TRUE(bvh.ok()) << bvh.status().ToString();
    EXPECT_EQ(bvh->num_frames, f.frames);
    int joints = 0, channels = 0;
    for (const BvhJoint& j : bvh->joints) {
      joints += !j.end_site;
      channels += static_cast<int>(j.channels.size());
    }
    EXPECT_EQ(joints, f.joints);
    EXPECT_EQ(channels, bvh->num_channels);
    EXPECT_EQ(bvh->values.size(), static_cast<size_t>(f.frames) * bvh->num_channels);
    EXPECT_NEAR(bvh->frame_time, f.frame_time, 1e-7);
    EXPECT_EQ(bvh->joints[0].name, f.root);
    EXPECT_EQ(bvh->joints[0].channels, f.root_channels);
    EXPECT_EQ(bvh->joints[0].parent, -1);
    for (size_t i = 1; i < bvh->joints.size(); ++i) EXPECT_LT(bvh->joints[i].parent, (int)i);
  }
}

TEST(Bvh, OffsetsAndChannelOrderAreKept) {
  StatusOr<BvhMotion> bvh = ReadBvh(kSrc + "/data/mocap/cmu/131_01.bvh");
  ASSERT_TRUE(bvh.ok());
  // 3dsMax-friendly files switch to ZXY below the collar.
  const int shoulder = bvh->FindJoint("LeftShoulder");
  ASSERT_GE(shoulder, 0);
  EXPECT_EQ(bvh->joints[shoulder].channels,
            (std::vector<BvhChannel>{C::kZrotation, C::kXrotation, C::kYrotation}));
  const int head = bvh->FindJoint("Head");
  const int head_end = bvh->FindJoint("Head_end");
  ASSERT_GE(head_end, 0);
  EXPECT_EQ(bvh->joints[head_end].parent, head);
  EXPECT_TRUE(bvh->joints[head_end].end_site);
  EXPECT_NEAR(bvh->joints[head_end].offset.y(), 1.63304, 1e-9);
  EXPECT_NEAR(bvh->values[0], 5.2300, 1e-9);  // first root X position
}

TEST(Bvh, ForwardKinematicsKeepsBoneLengths) {
  for (const Format& f : Formats()) {
    SCOPED_TRACE(f.path);
    StatusOr<BvhMotion> bvh = ReadBvh(kSrc + "/" + f.path);
    ASSERT_TRUE(bvh.ok());
    std::vector<Eigen::Vector3d> p0, p;
    bvh->ForwardKinematics(0, &p0);
    double worst = 0;
    for (int fr = 1; fr < bvh->num_frames; fr += std::max(1, bvh->num_frames / 40)) {
      bvh->ForwardKinematics(fr, &p);
      for (size_t j = 1; j < bvh->joints.size(); ++j) {
        const int par = bvh->joints[j].parent;
        const bool has_pos = !bvh->joints[j].channels.empty() &&
                             bvh->joints[j].channels[0] == C::kXposition;
        if (par <= 0 || has_pos) continue;  // root, or a translated joint (Bandai)
        worst = std::max(worst, std::abs((p[j] - p[par]).norm() - (p0[j] - p0[par]).norm()));
      }
    }
    EXPECT_LT(worst, 1e-6);
  }
}

TEST(Bvh, BandaiTranslationsReplaceOffsets) {
  // In the Bandai files every joint carries positions equal to its OFFSET.
  StatusOr<BvhMotion> bvh = ReadBvh(kSrc + "/tests/data/mocap/dataset-1_walk_normal_001.bvh");
  ASSERT_TRUE(bvh.ok());
  const int spine = bvh->FindJoint("Spine");
  const BvhJoint& j = bvh->joints[spine];
  for (int fr = 0; fr < bvh->num_frames; fr += 20) {
    const double* v = bvh->values.data() + static_cast<size_t>(fr) * bvh->num_channels;
    EXPECT_NEAR(v[j.first_channel], j.offset.x(), 1e-3);
  }
}

TEST(Mocap, MapsEverySkeletonToMetresZUp) {
  for (const Format& f : Formats()) {
    SCOPED_TRACE(f.path);
    StatusOr<MocapClip> clip = LoadMocapClip(kSrc + "/" + f.path, {});
    ASSERT_TRUE(clip.ok()) << clip.status().ToString();
    EXPECT_NEAR(clip->unit_m, f.unit_m, 1e-9);
    EXPECT_EQ(clip->up_axis, f.up_axis);
    EXPECT_GT(clip->height_m, 1.35);
    EXPECT_LT(clip->height_m, 2.05);
    // Anatomy: in the first frame the head is above the pelvis, the pelvis
    // above the knees, and the feet near the floor; left and right are apart.
    const BodyPoints& b = clip->frames[clip->frames.size() / 2];
    EXPECT_GT(b[kHeadTop].z(), b[kHead].z());
    EXPECT_GT(b[kHead].z(), b[kNeck].z());
    EXPECT_GT(b[kNeck].z(), b[kPelvis].z());
    EXPECT_GT(b[kPelvis].z(), 0.6);
    EXPECT_LT(std::min(b[kLAnkle].z(), b[kRAnkle].z()), 0.25);
    EXPECT_GT((b[kLShoulder] - b[kRShoulder]).norm(), 0.2);
    EXPECT_GT((b[kLHip] - b[kRHip]).norm(), 0.1);
    // Sides are not swapped: with Z up, left x forward ... left = up x forward.
    const Eigen::Vector3d fwd = FacingDirection(b);
    const Eigen::Vector3d left = Eigen::Vector3d::UnitZ().cross(fwd);
    EXPECT_GT((b[kLShoulder] - b[kRShoulder]).dot(left), 0.1);
    // The upper arm keeps its length over the clip.
    double lo = 1e9, hi = 0;
    for (const BodyPoints& q : clip->frames) {
      const double l = (q[kLShoulder] - q[kLElbow]).norm();
      lo = std::min(lo, l);
      hi = std::max(hi, l);
    }
    EXPECT_GT(lo, 0.18);
    EXPECT_LT(hi - lo, 1e-6);
  }
}

void ExpectBvhError(const std::string& text, int line, const std::string& needle) {
  StatusOr<BvhMotion> bvh = ParseBvh(text, "bad.bvh");
  ASSERT_FALSE(bvh.ok()) << text;
  EXPECT_EQ(bvh.status().code(), StatusCode::kInvalidArgument);
  const std::string m = bvh.status().message();
  EXPECT_NE(m.find("bad.bvh:" + std::to_string(line) + ":"), std::string::npos) << m;
  EXPECT_NE(m.find(needle), std::string::npos) << m;
}

const char* kGood =
    "HIERARCHY\n"
    "ROOT Hips\n"
    "{\n"
    "  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Spine\n"
    "  {\n"
    "    OFFSET 0 10 0\n"
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 0 5 0\n"
    "    }\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 2\n"
    "Frame Time: 0.5\n"
    "1 2 3 0 0 0 90 0 0\n"
    "1 2 3 0 0 0 0 0 0\n";

TEST(Bvh, SmallFileParsesAndRotates) {
  StatusOr<BvhMotion> bvh = ParseBvh(kGood, "good.bvh");
  ASSERT_TRUE(bvh.ok()) << bvh.status().ToString();
  ASSERT_EQ(bvh->joints.size(), 3u);
  std::vector<Eigen::Vector3d> p;
  bvh->ForwardKinematics(0, &p);
  // Spine rotated 90 degrees about Z: the end site (0, 5, 0) goes to (-5, 0, 0).
  EXPECT_NEAR((p[2] - Eigen::Vector3d(1 - 5, 12, 3)).norm(), 0, 1e-12);
  bvh->ForwardKinematics(1, &p);
  EXPECT_NEAR((p[2] - Eigen::Vector3d(1, 17, 3)).norm(), 0, 1e-12);
}

TEST(Bvh, MalformedFilesReportTheLine) {
  std::string s = kGood;
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string t = s;
    t.replace(t.find(from), from.size(), to);
    return t;
  };
  ExpectBvhError(replace("HIERARCHY", "HIERARCHX"), 1, "HIERARCHY");
  ExpectBvhError(replace("OFFSET 0 10 0", "OFFSET 0 ten 0"), 8, "OFFSET");
  ExpectBvhError(replace("Zrotation Xrotation Yrotation\n    End", "Zrotation Wrotation Yrotation\n    End"), 9, "Wrotation");
  ExpectBvhError(replace("CHANNELS 3", "CHANNELS 9"), 9, "channel count");
  ExpectBvhError(replace("  JOINT Spine\n  {", "  JOINT Spine\n  ["), 7, "'{'");
  ExpectBvhError(replace("Frames: 2", "Frames: 3"), 21, "ends in frame 2");
  ExpectBvhError(replace("1 2 3 0 0 0 0 0 0", "1 2 3 0 0 0 0 x 0"), 20, "bad number");
  ExpectBvhError(replace("Frame Time: 0.5", "Frame Time: -1"), 18, "frame time");
  ExpectBvhError(replace("1 2 3 0 0 0 0 0 0", "1 2 3 0 0 0 0 0 0 7"), 20, "more motion values");
  ExpectBvhError(s.substr(0, s.find("MOTION")), 16, "MOTION");
  ExpectBvhError("", 1, "HIERARCHY");
  ExpectBvhError(replace("Frames: 2", "Frames: 900000000"), 18, "cannot fit");
  std::string deep = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n";
  for (int i = 0; i < 300; ++i) deep += "JOINT j{\nOFFSET 0 0 0\nCHANNELS 0\n";
  StatusOr<BvhMotion> d = ParseBvh(deep, "deep.bvh");
  EXPECT_FALSE(d.ok());
  EXPECT_FALSE(ReadBvh("/nonexistent.bvh").ok());
}

// Every clip of the development set, when it is present on this machine (it is
// not shipped; CI machines may lack it).
TEST(Bvh, WholeDevelopmentSetLoads) {
  const fs::path dev = fs::path(kSrc).parent_path() / "shared/data/mocap";
  if (!fs::exists(dev)) GTEST_SKIP() << "no development mocap set at " << dev;
  int n = 0;
  std::vector<double> heights;
  for (const auto& e : fs::recursive_directory_iterator(dev)) {
    if (e.path().extension() != ".bvh") continue;
    StatusOr<MocapClip> clip = LoadMocapClip(e.path().string(), {});
    ASSERT_TRUE(clip.ok()) << clip.status().ToString();
    EXPECT_GT(clip->height_m, 1.4) << e.path();
    EXPECT_LT(clip->height_m, 2.1) << e.path();
    heights.push_back(clip->height_m);
    ++n;
  }
  EXPECT_GT(n, 200);
  std::sort(heights.begin(), heights.end());
  std::printf("%d clips, standing height min %.2f median %.2f max %.2f m\n", n, heights.front(),
              heights[heights.size() / 2], heights.back());
}



TEST(Mocap, JointMappingPerFamilyIsTheDocumentedOne) {
  // docs/skeleton.md: chest, neck, head, l_shoulder, l_elbow, l_wrist, l_hip,
  // l_knee, l_ankle, l_toe per skeleton family.
  const std::vector<std::pair<std::string, std::vector<std::string>>> expected = {
      {"data/mocap/cmu/05_20-mb.bvh",
       {"Spine", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg",
        "LeftFoot", "LeftToeBase"}},
      {"data/mocap/cmu/131_01.bvh",
       {"Chest", "lowerneck", "Head", "LeftShoulder", "LeftElbow", "LeftWrist", "LeftHip",
        "LeftKnee", "LeftAnkle", "LeftToe"}},
      {"data/mocap/cmu/18_01.bvh",
       {"upperback", "lowerneck", "head", "lhumerus", "lradius", "lwrist", "lfemur", "ltibia",
        "lfoot", "ltoes"}},
      {"tests/data/mocap/pirouette.bvh",
       {"chest", "neck", "head", "lShldr", "lForeArm", "lHand", "lThigh", "lShin", "lFoot",
        "lFoot_end"}},
      {"data/mocap/cmu/002_01.bvh",
       {"CC_Base_Spine02", "CC_Base_NeckTwist01", "CC_Base_Head", "CC_Base_L_Upperarm",
        "CC_Base_L_Forearm", "CC_Base_L_Hand", "CC_Base_L_Thigh", "CC_Base_L_Calf",
        "CC_Base_L_Foot", "CC_Base_L_ToeBase"}},
      {"tests/data/mocap/dataset-1_walk_normal_001.bvh",
       {"Chest", "Neck", "Head", "UpperArm_L", "LowerArm_L", "Hand_L", "UpperLeg_L",
        "LowerLeg_L", "Foot_L", "Toes_L"}},
      {"tests/data/mocap/aachan.bvh",
       {"Chest2", "Neck", "Head", "LeftShoulder", "LeftElbow", "LeftWrist", "LeftHip",
        "LeftKnee", "LeftAnkle", "LeftToe"}},
  };
  const int points[] = {kChest, kNeck, kHead, kLShoulder, kLElbow, kLWrist,
                        kLHip,  kLKnee, kLAnkle, kLToe};
  for (const auto& [path, names] : expected) {
    SCOPED_TRACE(path);
    StatusOr<BvhMotion> bvh = ReadBvh(std::string(VOXCAP_SOURCE_DIR) + "/" + path);
    ASSERT_TRUE(bvh.ok());
    StatusOr<MocapClip> clip = ClipFromBvh(*bvh, path, {});
    ASSERT_TRUE(clip.ok());
    for (size_t k = 0; k < names.size(); ++k) {
      ASSERT_GE(clip->source_joint[points[k]], 0);
      EXPECT_EQ(bvh->joints[clip->source_joint[points[k]]].name, names[k]);
    }
    // Right side mirrors the left one.
    const int r = clip->source_joint[kRWrist];
    ASSERT_GE(r, 0);
    EXPECT_NE(r, clip->source_joint[kLWrist]);
  }
}



TEST(Bvh, CorruptedFilesNeverCrash) {
  std::mt19937 rng(99);
  const std::string good = kGood;
  int errors = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    std::string doc = good;
    const int edits = 1 + static_cast<int>(rng() % 3);
    for (int e = 0; e < edits && !doc.empty(); ++e) {
      const size_t pos = rng() % doc.size();
      switch (rng() % 3) {
        case 0: doc[pos] = static_cast<char>(rng() % 128); break;
        case 1: doc.erase(pos, 1 + rng() % 8); break;
        case 2: doc.insert(pos, 1, "{} \n9-.eX"[rng() % 9]); break;
      }
    }
    StatusOr<BvhMotion> b = ParseBvh(doc, "fuzz.bvh");
    if (!b.ok()) {
      ++errors;
      continue;
    }
    // Whatever parses must be usable: FK on every frame, mapping may refuse.
    std::vector<Eigen::Vector3d> p;
    for (int f = 0; f < b->num_frames; ++f) b->ForwardKinematics(f, &p);
    (void)ClipFromBvh(*b, "fuzz", {});
  }
  EXPECT_GT(errors, 1000);
}

}  // namespace
}  // namespace voxcap

namespace voxcap {
namespace {

// One clip of every family in the project: SkeletonFamily names each as
// docs/skeleton.md's family table does.
TEST(Mocap, NamesEverySkeletonFamily) {
  const std::vector<std::pair<std::string, std::string>> clips = {
      {"data/mocap/cmu/05_20-mb.bvh", "cmu-mb"},        {"data/mocap/cmu/131_01.bvh", "cmu-3dsmax"},
      {"data/mocap/cmu/18_01.bvh", "cmu-amc"},          {"tests/data/mocap/pirouette.bvh", "daz"},
      {"data/mocap/cmu/002_01.bvh", "iclone"},          {"tests/data/mocap/dataset-1_walk_normal_001.bvh", "bandai"},
      {"tests/data/mocap/aachan.bvh", "perfume"}};
  for (const auto& [path, family] : clips) {
    StatusOr<BvhMotion> bvh = ReadBvh(std::string(VOXCAP_SOURCE_DIR) + "/" + path);
    ASSERT_TRUE(bvh.ok()) << bvh.status().ToString();
    EXPECT_EQ(SkeletonFamily(*bvh), family) << path;
  }
  StatusOr<BvhMotion> tiny = ParseBvh(
      "HIERARCHY\nROOT Body\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
      " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.033\n0 0 0\n",
      "tiny.bvh");
  ASSERT_TRUE(tiny.ok()) << tiny.status().ToString();
  EXPECT_EQ(SkeletonFamily(*tiny), "unknown");
}

}  // namespace
}  // namespace voxcap
