// The keypoint path's assembly into people, the voxcap skeleton it gives,
// and its tracks, against people whose 3D keypoints are known (projected
// as a 2D detector gives them: noise, missed keypoints, shuffled
// detections, a false detection, and the faults named in each test).
#include "pipeline/keypoints/assemble.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include <gtest/gtest.h>

#include "pipeline/geometry/test_ring.h"
#include "pipeline/keypoints/skeleton.h"
#include "pipeline/keypoints/test_people.h"
#include "pipeline/keypoints/track.h"

namespace voxcap {
namespace {

struct Assembled {
  int people = 0, pure = 0;  // people found; of them, holding one true person's detections only
  std::map<int, int> who;    // found person -> true person (-1 mixed)
  double worst_m = 0;        // over the pure people's found joints
  double mean_m = 0;
  int joints = 0;
};

Assembled Score(const std::vector<Person3D>& truth, const Scene& s, const std::vector<KeypointPerson>& found) {
  Assembled r;
  r.people = static_cast<int>(found.size());
  double sum = 0;
  for (size_t i = 0; i < found.size(); ++i) {
    int owner = -2;
    for (const JointSource& d : found[i].detections) {
      const int o = s.owner.at({d.view, d.detection});
      owner = (owner == -2 || owner == o) ? o : -1;
    }
    r.who[static_cast<int>(i)] = owner;
    if (owner < 0) continue;
    ++r.pure;
    for (int k = 0; k < kCocoKeypoints; ++k) {
      if (found[i].confidence[k] <= 0) continue;
      const double e = (found[i].joints[k] - truth[static_cast<size_t>(owner)][k]).norm();
      r.worst_m = std::max(r.worst_m, e);
      sum += e;
      ++r.joints;
    }
  }
  r.mean_m = r.joints ? sum / r.joints : NAN;
  return r;
}

StatusOr<std::vector<KeypointPerson>> AssembleScene(const std::vector<Camera>& cams, const Scene& s,
                                          const AssemblyOptions& o = {}) {
  std::vector<JointCandidate> c;
  VOXCAP_RETURN_IF_ERROR(TriangulateJointCandidates(cams, s.views, {}, &c));
  std::vector<KeypointPerson> people;
  VOXCAP_RETURN_IF_ERROR(AssemblePeople(cams, s.views, c, {}, o, &people));
  return people;
}

TEST(Assembly, ThreePeopleInEightViews) {
  const std::vector<Camera> cams = TestRing(8);
  const std::vector<Person3D> people = {Standing({-0.6, 0.0}, 0.3), Standing({0.5, 0.3}, 2.0),
                                        Standing({0.0, -0.7}, -1.2)};
  const Scene s = Detect(cams, people, 2.0, 0.1, true, 7);
  auto found = AssembleScene(cams, s);
  ASSERT_TRUE(found.ok()) << found.status().message();
  const Assembled r = Score(people, s, *found);
  std::printf("8 views, 3 people: %d found, %d pure, mean %.1f mm, worst %.1f mm\n", r.people, r.pure,
              1e3 * r.mean_m, 1e3 * r.worst_m);
  EXPECT_EQ(r.people, 3);
  EXPECT_EQ(r.pure, 3);
  EXPECT_LT(r.worst_m, 0.03);
  std::set<int> owners;
  for (const auto& [i, o] : r.who) owners.insert(o);
  EXPECT_EQ(owners.size(), 3u);
  for (const KeypointPerson& p : *found) {
    EXPECT_EQ(p.body_joints(), 12);
    EXPECT_EQ(p.swapped_views, 0);
    EXPECT_EQ(p.interpenetration_m, 0);  // a metre apart
    // Every view that saw the person holds one of its detections (the
    // false detection is in view 1, and belongs to nobody).
    EXPECT_EQ(p.detections.size(), 8u);
  }
}

// Two people face to face at handshake distance, seen by 2 and by 3 views:
// where a visual hull would merge them.
TEST(Assembly, TwoPeopleInContactFromTwoAndThreeViews) {
  const std::vector<Camera> ring = TestRing(8);
  const std::vector<Person3D> people = {Standing({-0.3, 0.0}, 0.0), Standing({0.3, 0.05}, 3.1)};
  for (const std::vector<int>& pick : {std::vector<int>{0, 2}, std::vector<int>{1, 3}, std::vector<int>{0, 3, 5},
                                       std::vector<int>{2, 4, 7}}) {
    std::vector<Camera> cams;
    for (int i : pick) cams.push_back(ring[static_cast<size_t>(i)]);
    int pure_people = 0, total = 0;
    double worst = 0;
    for (uint32_t seed = 1; seed <= 10; ++seed) {
      const Scene s = Detect(cams, people, 2.0, 0.05, false, seed);
      auto found = AssembleScene(cams, s);
      ASSERT_TRUE(found.ok());
      const Assembled r = Score(people, s, *found);
      pure_people += r.pure;
      total += r.people;
      if (r.pure == 2) worst = std::max(worst, r.worst_m);
    }
    std::printf("%zu views %d..: %d of 20 people assembled, %d found, worst %.1f mm\n", cams.size(), pick[0],
                pure_people, total, 1e3 * worst);
    EXPECT_EQ(pure_people, 20);
    EXPECT_EQ(total, 20);
    EXPECT_LT(worst, 0.06);
  }
}

TEST(Assembly, ASwappedViewIsSwappedBack) {
  const std::vector<Camera> cams = TestRing(4);
  const std::vector<Person3D> people = {Standing({0.1, 0.2}, 0.7)};
  Scene s = Detect(cams, people, 1.5, 0.0, false, 5);
  for (int k = kCocoLEye; k < kCocoKeypoints; k += 2) std::swap(s.views[2][0][k], s.views[2][0][k + 1]);
  auto found = AssembleScene(cams, s);
  ASSERT_TRUE(found.ok());
  ASSERT_EQ(found->size(), 1u);
  const KeypointPerson& p = (*found)[0];
  EXPECT_EQ(p.swapped_views, 1);
  for (int k = 0; k < kCocoKeypoints; ++k) {
    EXPECT_EQ(p.views[k], 4) << k;
    EXPECT_LT((p.joints[k] - people[0][k]).norm(), 0.03) << k;
  }
}

// A detector that merged two people's keypoints into one detection in a
// view (one arm of the one behind), and saw only one person there.
TEST(Assembly, AMergedDetectionDoesNotMixThePeople) {
  const std::vector<Camera> cams = TestRing(5);
  const std::vector<Person3D> people = {Standing({-0.25, 0.0}, 0.0), Standing({0.3, 0.1}, 2.5)};
  Scene s = Detect(cams, people, 2.0, 0.0, false, 9);
  // View 3: person 1's detection takes person 0's left arm; person 0's goes.
  int d0 = -1, d1 = -1;
  for (const auto& [key, who] : s.owner)
    if (key.first == 3) (who == 0 ? d0 : d1) = key.second;
  ASSERT_GE(d0, 0);
  ASSERT_GE(d1, 0);
  for (int k : {kCocoLShoulder, kCocoLElbow, kCocoLWrist}) s.views[3][static_cast<size_t>(d1)][k] = s.views[3][static_cast<size_t>(d0)][k];
  for (Keypoint2D& k : s.views[3][static_cast<size_t>(d0)]) k.confidence = 0;
  auto found = AssembleScene(cams, s);
  ASSERT_TRUE(found.ok());
  const Assembled r = Score(people, s, *found);
  EXPECT_EQ(r.people, 2);
  EXPECT_EQ(r.pure, 2);
  // The merged keypoints did not pull person 1's arm towards person 0's.
  EXPECT_LT(r.worst_m, 0.03);
}

TEST(Assembly, FalseDetectionsAloneAreNobody) {
  const std::vector<Camera> cams = TestRing(4);
  Scene s;
  s.views.resize(cams.size());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  for (auto& v : s.views)
    for (int d = 0; d < 3; ++d) {
      Detection2D det;
      for (Keypoint2D& k : det) k = {100 + 1000 * u(rng), 50 + 600 * u(rng), 0.8f};
      v.push_back(det);
    }
  auto found = AssembleScene(cams, s);
  ASSERT_TRUE(found.ok());
  EXPECT_TRUE(found->empty());
}

TEST(Assembly, OptionsAndCandidatesAreChecked) {
  const std::vector<Camera> cams = TestRing(3);
  const Scene s = Detect(cams, {Standing({0, 0}, 0)}, 1.0, 0.0, false, 1);
  std::vector<JointCandidate> c;
  ASSERT_TRUE(TriangulateJointCandidates(cams, s.views, {}, &c).ok());
  std::vector<KeypointPerson> out(1);
  AssemblyOptions o;
  o.min_symmetry_ratio = 2;
  EXPECT_EQ(AssemblePeople(cams, s.views, c, {}, o, &out).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(out.empty());
  c[0].sources[0].detection = 5;
  const Status st = AssemblePeople(cams, s.views, c, {}, {}, &out);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("detection 5"), std::string::npos) << st.message();
}

TEST(Interpenetration, CapsulesThatTouch) {
  KeypointPerson a, b;
  a.joints[kCocoLShoulder] = {0, 0, 1.4};
  a.joints[kCocoLElbow] = {0, 0, 1.1};
  a.confidence[kCocoLShoulder] = a.confidence[kCocoLElbow] = 1;
  b = a;
  for (auto& j : b.joints) j.x() += 0.08;  // 2 cm deep with 5 cm radii
  EXPECT_NEAR(Interpenetration(a, b, {}), 0.02, 1e-9);
  for (auto& j : b.joints) j.x() += 0.1;
  EXPECT_EQ(Interpenetration(a, b, {}), 0);
  b.confidence[kCocoLElbow] = 0;  // no limb, no capsule
  for (auto& j : b.joints) j.x() -= 0.18;
  EXPECT_EQ(Interpenetration(a, b, {}), 0);
}

TEST(VoxcapSkeleton, FromAStandingPersonsKeypoints) {
  const Person3D truth = Standing({0.4, -0.2}, 1.0);
  KeypointPerson p;
  for (int k = 0; k < kCocoKeypoints; ++k) p.joints[k] = truth[k], p.confidence[k] = 0.9f;
  VoxcapJoints j;
  std::array<float, kNumJoints> c;
  ASSERT_TRUE(VoxcapFromKeypoints(p, &j, &c));
  EXPECT_LT((j[kLWrist].cast<double>() - truth[kCocoLWrist]).norm(), 1e-6);
  EXPECT_LT((j[kPelvis].cast<double>() - 0.5 * (truth[kCocoLHip] + truth[kCocoRHip])).norm(), 1e-6);
  EXPECT_LT((j[kHead].cast<double>() - 0.5 * (truth[kCocoLEar] + truth[kCocoREar])).norm(), 1e-6);
  // The trunk in order up the spine, the head top above the head.
  EXPECT_LT(j[kPelvis].z(), j[kChest].z());
  EXPECT_LT(j[kChest].z(), j[kNeck].z());
  EXPECT_LT(j[kNeck].z(), j[kHead].z());
  EXPECT_NEAR(j[kHeadTop].z() - j[kHead].z(), 0.184 * (j[kHead].z() - j[kPelvis].z()), 1e-3);
  for (float x : c) EXPECT_FLOAT_EQ(x, 0.9f);
  // Without ears, the head from the face: within a few cm of the ears' midpoint.
  p.confidence[kCocoLEar] = p.confidence[kCocoREar] = 0;
  ASSERT_TRUE(VoxcapFromKeypoints(p, &j, &c));
  EXPECT_LT((j[kHead].cast<double>() - 0.5 * (truth[kCocoLEar] + truth[kCocoREar])).norm(), 0.05);
  // A missing wrist: confidence 0, at its elbow; no hips nor shoulders: nobody.
  p.confidence[kCocoLWrist] = 0;
  ASSERT_TRUE(VoxcapFromKeypoints(p, &j, &c));
  EXPECT_EQ(c[kLWrist], 0);
  EXPECT_EQ(j[kLWrist], j[kLElbow]);
  for (int k : {kCocoLHip, kCocoRHip, kCocoLShoulder, kCocoRShoulder}) p.confidence[k] = 0;
  EXPECT_FALSE(VoxcapFromKeypoints(p, &j, &c));
  for (float x : c) EXPECT_EQ(x, 0);
}

// Two people walk past each other, shoulder to shoulder, while a third
// stands; 4 views at 30 fps: the ids hold, each enters once.
TEST(KeypointTracks, IdsHoldWhenPeoplePass) {
  const std::vector<Camera> cams = TestRing(4);
  KeypointTracker tracker({}, {});
  std::map<int, int> id_of;  // true person -> id
  int switches = 0, enters = 0, contacts = 0;
  for (int f = 0; f < 90; ++f) {
    const double t = f / 30.0;
    const std::vector<Person3D> truth = {Standing({-1.2 + 0.8 * t, 0.22}, 0.0),
                                         Standing({1.2 - 0.8 * t, -0.22}, 3.14), Standing({0.0, 1.3}, -1.5)};
    const Scene s = Detect(cams, truth, 2.0, 0.1, f % 7 == 0, static_cast<uint32_t>(100 + f));
    auto found = AssembleScene(cams, s);
    ASSERT_TRUE(found.ok());
    LabeledFrame labels;
    std::vector<int> ids;
    ASSERT_TRUE(tracker.Track(*found, f, static_cast<int64_t>(f) * 33333, &labels, &ids).ok());
    for (const LabelEvent& e : labels.events) enters += e.kind == LabelEvent::kEnter, contacts += e.kind == LabelEvent::kContactStart;
    const Assembled r = Score(truth, s, *found);
    for (size_t i = 0; i < ids.size(); ++i) {
      const int who = r.who.at(static_cast<int>(i));
      if (ids[i] == 0 || who < 0) continue;
      auto [it, fresh] = id_of.emplace(who, ids[i]);
      switches += !fresh && it->second != ids[i];
    }
    if (f >= 2) {
      EXPECT_EQ(labels.tracks.size(), 3u) << f;
    }
  }
  EXPECT_EQ(id_of.size(), 3u);
  EXPECT_EQ(switches, 0);
  EXPECT_EQ(enters, 3);
  EXPECT_GE(contacts, 1);  // their arms pass within 10 cm
}

}  // namespace
}  // namespace voxcap
