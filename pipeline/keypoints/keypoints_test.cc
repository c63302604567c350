// The keypoint path's triangulation of joint candidates, against people
// whose 3D keypoints are known: projected into the views of a distorted
// ring with pixel noise, missed keypoints, shuffled detections and a false
// detection, as a 2D detector gives them.
#include "pipeline/keypoints/associate.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/geometry/test_ring.h"
#include "pipeline/keypoints/assemble.h"
#include "pipeline/keypoints/test_people.h"

namespace voxcap {
namespace {

struct Score {
  int truths = 0, found = 0, mixed = 0, stray = 0, twice = 0;  // twice: a joint found again
  double worst_m = 0;
};

// Every candidate against the truth: mixed when its sources are not all one
// person's, stray when no true joint of its type is within 5 cm.
Score Check(const std::vector<Person3D>& people, const Scene& s, const std::vector<JointCandidate>& c) {
  Score r;
  std::map<std::pair<int, int>, bool> found;
  for (const JointCandidate& j : c) {
    int who = -2;
    bool mixed = false;
    for (const JointSource& src : j.sources) {
      const int o = s.owner.at({src.view, src.detection});
      if (who == -2) who = o;
      mixed |= o != who || o < 0;
    }
    r.mixed += mixed;
    if (mixed) continue;
    const double e = (j.position - people[static_cast<size_t>(who)][j.type]).norm();
    if (e > 0.05) {
      ++r.stray;
      continue;
    }
    r.worst_m = std::max(r.worst_m, e);
    r.twice += found.count({who, j.type}) > 0;
    found[{who, j.type}] = true;
  }
  for (size_t h = 0; h < people.size(); ++h)
    for (int k = 0; k < kCocoKeypoints; ++k) {
      int views = 0;
      for (size_t v = 0; v < s.views.size(); ++v)
        for (size_t d = 0; d < s.views[v].size(); ++d)
          if (s.owner.at({static_cast<int>(v), static_cast<int>(d)}) == static_cast<int>(h) &&
              s.views[v][d][k].confidence > 0)
            ++views;
      if (views < 2) continue;
      ++r.truths;
      r.found += found.count({static_cast<int>(h), k}) > 0;
    }
  return r;
}

TEST(JointCandidates, ThreePeopleInEightViews) {
  const std::vector<Camera> cams = TestRing(8);
  const std::vector<Person3D> people = {Standing({-0.6, 0.0}, 0.3), Standing({0.5, 0.3}, 2.0),
                                        Standing({0.0, -0.7}, -1.2)};
  const Scene s = Detect(cams, people, 2.0, 0.1, true, 7);
  std::vector<JointCandidate> c;
  ASSERT_TRUE(TriangulateJointCandidates(cams, s.views, {}, &c).ok());
  const Score r = Check(people, s, c);
  std::printf("8 views, 3 people: %d of %d joints found, %d mixed, %d stray, worst %.1f mm\n", r.found,
              r.truths, r.mixed, r.stray, 1e3 * r.worst_m);
  EXPECT_EQ(r.found, r.truths);
  EXPECT_EQ(r.mixed, 0);
  EXPECT_EQ(r.stray, 0);
  EXPECT_EQ(r.twice, 0);
  // 2 px of noise is 9 mm at 4 m; a joint two views see at a narrow angle
  // is placed a few times worse along their rays.
  EXPECT_LT(r.worst_m, 0.03);
  for (const JointCandidate& j : c) {
    EXPECT_GE(j.sources.size(), 2u);
    EXPECT_LE(j.rms_px, 8.0);
    EXPECT_GT(j.confidence, 0.49f);
  }
}

TEST(JointCandidates, TwoAndThreeViews) {
  const std::vector<Camera> ring = TestRing(8);
  // One person, two views a quarter turn apart: every joint.
  const std::vector<Camera> two = {ring[0], ring[2]};
  const std::vector<Person3D> one = {Standing({0.2, -0.1}, 0.8)};
  Scene s = Detect(two, one, 1.0, 0.0, false, 3);
  std::vector<JointCandidate> c;
  ASSERT_TRUE(TriangulateJointCandidates(two, s.views, {}, &c).ok());
  Score r = Check(one, s, c);
  EXPECT_EQ(r.found, kCocoKeypoints);
  EXPECT_EQ(r.mixed + r.stray, 0);
  // Two people, three views: pairs of views alone could pair one person's
  // wrist with the other's, the third view settles it.
  const std::vector<Camera> three = {ring[0], ring[3], ring[5]};
  const std::vector<Person3D> pair = {Standing({-0.4, 0.1}, 0.0), Standing({0.4, -0.2}, 3.0)};
  s = Detect(three, pair, 2.0, 0.0, false, 4);
  ASSERT_TRUE(TriangulateJointCandidates(three, s.views, {}, &c).ok());
  r = Check(pair, s, c);
  EXPECT_EQ(r.twice, 0);
  std::printf("3 views, 2 people: %d of %d joints found, %d mixed, %d stray\n", r.found, r.truths, r.mixed,
              r.stray);
  EXPECT_EQ(r.found, r.truths);
  EXPECT_EQ(r.mixed + r.stray, 0);
}

TEST(JointCandidates, HostileInputIsRefusedWithTheReason) {
  const std::vector<Camera> cams = TestRing(3);
  const Scene s = Detect(cams, {Standing({0, 0}, 0)}, 1.0, 0.0, false, 1);
  std::vector<JointCandidate> c;
  auto bad = [&](std::vector<std::vector<Detection2D>> views, const std::string& says) {
    c.push_back({});
    const Status st = TriangulateJointCandidates(cams, views, {}, &c);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << says;
    EXPECT_NE(st.message().find(says), std::string::npos) << st.message();
    EXPECT_TRUE(c.empty());
  };
  auto views = s.views;
  views[2][0][9].x = std::nan("");
  bad(views, "view 2 detection 0 keypoint 9");
  views = s.views;
  views[1][0][3].confidence = 1.5f;
  bad(views, "view 1 detection 0 keypoint 3");
  views = s.views;
  views[0][0][0].y = std::numeric_limits<double>::infinity();
  bad(views, "view 0 detection 0 keypoint 0");
  bad({s.views[0], s.views[1]}, "2 views of detections for 3 cameras");
  views = s.views;
  views[0].resize(kMaxDetectionsPerView + 1);
  bad(views, "view 0 holds 65 detections");
  // 257 in all views together: refused; 256 copies of one person (the
  // worst case for pairing: every pair agrees) take well under a second.
  const std::vector<Camera> eight = TestRing(8);
  const Scene one = Detect(eight, {Standing({0, 0}, 0)}, 0.0, 0.0, false, 2);
  std::vector<std::vector<Detection2D>> many(8);
  for (size_t v = 0; v < 8; ++v) many[v].assign(32, one.views[v][0]);
  many[7].push_back(one.views[7][0]);
  c.push_back({});
  EXPECT_EQ(TriangulateJointCandidates(eight, many, {}, &c).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(c.empty());
  many[7].pop_back();
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(TriangulateJointCandidates(eight, many, {}, &c).ok());
  std::vector<KeypointPerson> people;
  ASSERT_TRUE(AssemblePeople(eight, many, c, {}, {}, &people).ok());
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("256 identical detections in 8 views: %zu candidates, %zu people, %.2f s\n", c.size(), people.size(), secs);
  EXPECT_GE(people.size(), 1u);
  AssociationOptions o;
  o.min_views = 1;
  EXPECT_EQ(TriangulateJointCandidates(cams, s.views, o, &c).code(), StatusCode::kInvalidArgument);
  // Points outside the image are left out, not refused; nothing detected is nothing found.
  views = s.views;
  for (Keypoint2D& k : views[0][0]) k.x = -500;
  ASSERT_TRUE(TriangulateJointCandidates(cams, views, {}, &c).ok());
  EXPECT_EQ(c.size(), static_cast<size_t>(kCocoKeypoints));  // the other two views still agree
  ASSERT_TRUE(TriangulateJointCandidates(cams, {{}, {}, {}}, {}, &c).ok());
  EXPECT_TRUE(c.empty());
}

}  // namespace
}  // namespace voxcap
