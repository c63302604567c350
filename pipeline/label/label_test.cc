#include "pipeline/label/labeler.h"

#include <random>

#include <gtest/gtest.h>

#include "pipeline/label/components.h"

namespace voxcap {
namespace {

Volume SmallVolume(Eigen::Vector3i dims, double voxel = 0.035) {
  Volume v;
  v.min_corner = Eigen::Vector3d(-dims.x() * voxel / 2, -dims.y() * voxel / 2, 0);
  v.voxel_size = voxel;
  v.dims = dims;
  return v;
}

Hull HullOf(const Volume& vol, const std::vector<int64_t>& voxels) {
  Hull h;
  h.occupancy.assign((vol.NumVoxels() + 63) / 64, 0);
  for (int64_t v : voxels) h.occupancy[v >> 6] |= uint64_t{1} << (v & 63);
  FinishHull(vol, &h);
  return h;
}

TEST(Components, RunUnionFindEqualsBreadthFirst) {
  std::mt19937 rng(3);
  for (const Eigen::Vector3i& dims : {Eigen::Vector3i(17, 9, 5), Eigen::Vector3i(64, 3, 7),
                                     Eigen::Vector3i(1, 1, 40), Eigen::Vector3i(30, 30, 30)}) {
    const Volume vol = SmallVolume(dims);
    for (double density : {0.05, 0.3, 0.6, 0.95}) {
      std::vector<int64_t> set;
      for (int64_t v = 0; v < vol.NumVoxels(); ++v) {
        if (std::uniform_real_distribution<double>(0, 1)(rng) < density) set.push_back(v);
      }
      const Hull h = HullOf(vol, set);
      Components a, b;
      ConnectedComponents6(vol, h.voxels, nullptr, &a);
      ConnectedComponents6Bfs(vol, h.voxels, nullptr, &b);
      ASSERT_EQ(a.count, b.count) << dims.transpose() << " " << density;
      EXPECT_EQ(a.label, b.label);
      EXPECT_EQ(a.size, b.size);
      // With classes: only equal classes connect, class 0 is left out.
      std::vector<int32_t> cls(h.voxels.size());
      for (auto& c : cls) c = static_cast<int32_t>(rng() % 3);
      ConnectedComponents6(vol, h.voxels, cls.data(), &a);
      ConnectedComponents6Bfs(vol, h.voxels, cls.data(), &b);
      ASSERT_EQ(a.count, b.count);
      EXPECT_EQ(a.label, b.label);
      for (size_t i = 0; i < cls.size(); ++i) {
        if (cls[i] == 0) {
          EXPECT_EQ(a.label[i], 0);
        }
      }
    }
  }
}

// Voxels of a ball (centre in metres, radius in metres).
std::vector<int64_t> Ball(const Volume& vol, Eigen::Vector3d c, double r) {
  std::vector<int64_t> out;
  for (int z = 0; z < vol.dims.z(); ++z)
    for (int y = 0; y < vol.dims.y(); ++y)
      for (int x = 0; x < vol.dims.x(); ++x) {
        if ((vol.Center(Eigen::Vector3i(x, y, z)) - c).norm() <= r) out.push_back(vol.Index(x, y, z));
      }
  return out;
}

// Two "people" (tall ellipsoid-ish stacks of balls) walk towards each other
// along x, touch for several frames (one connected component) and part.
struct TwoWalkers {
  Volume vol = SmallVolume({100, 40, 52});
  Eigen::Vector3d Pos(int who, int f) const {
    const double x = who == 0 ? -1.2 + 0.025 * f : 1.2 - 0.025 * f;
    return Eigen::Vector3d(x, who == 0 ? -0.17 : 0.17, 0);  // shoulders overlap 6 cm
  }
  std::vector<int64_t> Body(int who, int f) const {
    std::vector<int64_t> v;
    for (double z : {0.3, 0.6, 0.9, 1.2, 1.45}) {
      auto b = Ball(vol, Pos(who, f) + Eigen::Vector3d(0, 0, z), z > 1.4 ? 0.12 : 0.2);
      v.insert(v.end(), b.begin(), b.end());
    }
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
  }
};

TEST(Labeler, IdentitiesSurviveContact) {
  TwoWalkers s;
  VolumeLabeler labeler(s.vol, {});
  int contact_frames = 0, starts = 0, ends = 0, enters = 0;
  int64_t right = 0, total = 0, cc_merged_frames = 0;
  int id_of[2] = {0, 0};
  for (int f = 0; f < 96; ++f) {
    std::vector<int64_t> a = s.Body(0, f), b = s.Body(1, f);
    std::vector<int64_t> all = a;
    all.insert(all.end(), b.begin(), b.end());
    std::sort(all.begin(), all.end());
    all.erase(std::unique(all.begin(), all.end()), all.end());
    const Hull h = HullOf(s.vol, all);
    LabeledFrame out;
    ASSERT_TRUE(labeler.Label(h, f, f * 33333, &out).ok());
    Components cc;
    ConnectedComponents6(s.vol, h.voxels, nullptr, &cc);
    cc_merged_frames += cc.count == 1;
    for (const auto& e : out.events) {
      starts += e.kind == LabelEvent::kContactStart;
      ends += e.kind == LabelEvent::kContactEnd;
      enters += e.kind == LabelEvent::kEnter;
      if (e.kind == LabelEvent::kEnter) {
        EXPECT_EQ(e.frame, 2) << "born after 3 frames";
      }
    }
    bool touching = false;
    for (const auto& e : out.events) touching |= e.kind == LabelEvent::kContactStart;
    contact_frames += touching;
    if (f < 2) {
      EXPECT_TRUE(out.tracks.empty());
      continue;
    }
    ASSERT_EQ(out.tracks.size(), 2u) << "frame " << f;
    // Who is who: fixed at birth from the x order.
    if (id_of[0] == 0) {
      id_of[0] = out.tracks[0].centroid.x() < out.tracks[1].centroid.x() ? out.tracks[0].id : out.tracks[1].id;
      id_of[1] = id_of[0] == out.tracks[0].id ? out.tracks[1].id : out.tracks[0].id;
    }
    for (int who = 0; who < 2; ++who) {
      const std::vector<int64_t>& body = who ? b : a;
      const std::vector<int64_t>& other = who ? a : b;
      for (int64_t v : body) {
        if (std::binary_search(other.begin(), other.end(), v)) continue;  // shared voxels
        const size_t i = std::lower_bound(h.voxels.begin(), h.voxels.end(), v) - h.voxels.begin();
        right += out.voxel_track[i] == id_of[who];
        ++total;
      }
    }
  }
  EXPECT_GT(cc_merged_frames, 5) << "the walkers must really merge into one component";
  EXPECT_EQ(enters, 2);
  EXPECT_GE(starts, 1);
  EXPECT_EQ(starts, ends);
  const double acc = static_cast<double>(right) / total;
  std::printf("two walkers through contact: %lld merged frames, voxel label accuracy %.4f\n",
              static_cast<long long>(cc_merged_frames), acc);
  EXPECT_GE(acc, 0.98);
}

TEST(Labeler, ReappearingPersonGetsTheIdBackAndPhantomsNeverBecomeTracks) {
  const Volume vol = SmallVolume({80, 40, 50});
  LabelOptions opt;
  opt.max_missing_frames = 10;
  VolumeLabeler labeler(vol, opt);
  auto body = [&](double x) {
    std::vector<int64_t> v;
    for (double z : {0.3, 0.7, 1.1, 1.4}) {
      auto b = Ball(vol, Eigen::Vector3d(x, 0, z), 0.2);
      v.insert(v.end(), b.begin(), b.end());
    }
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
  };
  int first_id = 0, leaves = 0;
  for (int f = 0; f < 50; ++f) {
    const double x = -1.0 + 0.03 * f;
    std::vector<int64_t> v;
    const bool occluded = f >= 12 && f < 18;  // gone for 6 frames
    const bool gone = f >= 30;                // then gone for good
    if (!occluded && !gone) v = body(x);
    if (f == 5 || f == 6) {  // a 2-frame phantom blob, big enough to be a candidate
      auto p = Ball(vol, Eigen::Vector3d(0.9, 0.3, 0.5), 0.25);
      v.insert(v.end(), p.begin(), p.end());
      std::sort(v.begin(), v.end());
    }
    LabeledFrame out;
    ASSERT_TRUE(labeler.Label(HullOf(vol, v), f, f * 33333, &out).ok());
    for (const auto& e : out.events) {
      if (e.kind == LabelEvent::kLeave) {
        ++leaves;
        EXPECT_EQ(e.track, first_id);
        EXPECT_EQ(e.frame, 29) << "leave carries the last frame the person was seen";
        EXPECT_EQ(f, 29 + opt.max_missing_frames + 1);
      }
    }
    if (f >= 2 && !occluded && !gone) {
      ASSERT_EQ(out.tracks.size(), 1u) << "frame " << f << ": the phantom must not become a track";
      if (first_id == 0) first_id = out.tracks[0].id;
      EXPECT_EQ(out.tracks[0].id, first_id) << "frame " << f;
      if (f > 20) {
        EXPECT_NEAR(out.tracks[0].velocity.x(), 0.03 * 30, 0.25) << "frame " << f;
      }
    }
    if (occluded || gone) {
      EXPECT_TRUE(out.tracks.empty());
    }
  }
  EXPECT_EQ(leaves, 1);
}

TEST(Labeler, SmallFragmentsGoToTheirNeighbourOrNobody) {
  const Volume vol = SmallVolume({80, 40, 50});
  VolumeLabeler labeler(vol, {});
  auto sorted = [](std::vector<int64_t> v) {
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
  };
  // A wide person: the search will label whatever is left inside this later.
  auto wide = Ball(vol, Eigen::Vector3d(0, 0, 0.8), 0.6);
  for (int f = 0; f < 3; ++f) {
    LabeledFrame out;
    ASSERT_TRUE(labeler.Label(HullOf(vol, wide), f, f * 33333, &out).ok());
  }
  // Now the person is a small ball on the right; a piece stays behind at the
  // far left (> T_v from the body: an outlier), and a piece of a limb sits
  // 3 voxels off the body (cut off by the carving: kept).
  std::vector<int64_t> body = Ball(vol, Eigen::Vector3d(0.3, 0, 0.8), 0.25);
  const auto stray = Ball(vol, Eigen::Vector3d(-0.5, 0, 0.8), 0.05);
  const auto limb = Ball(vol, Eigen::Vector3d(0.3, 0, 0.8 + 0.25 + 0.1 + 0.05), 0.05);
  std::vector<int64_t> all = body;
  all.insert(all.end(), stray.begin(), stray.end());
  all.insert(all.end(), limb.begin(), limb.end());
  const Hull h = HullOf(vol, sorted(all));
  LabeledFrame out;
  ASSERT_TRUE(labeler.Label(h, 3, 3 * 33333, &out).ok());
  ASSERT_EQ(out.tracks.size(), 1u);
  auto label_of = [&](int64_t v) {
    return out.voxel_track[std::lower_bound(h.voxels.begin(), h.voxels.end(), v) - h.voxels.begin()];
  };
  for (int64_t p : stray) EXPECT_EQ(label_of(p), 0) << "a stray piece far from the body is dropped";
  for (int64_t p : limb) EXPECT_EQ(label_of(p), out.tracks[0].id) << "a cut-off limb near it is kept";
}

// The walkers' hull at frame f (0..95), made once.
const Hull& WalkersHull(const TwoWalkers& s, int f) {
  static const std::vector<Hull> hulls = [&] {
    std::vector<Hull> out;
    for (int k = 0; k < 96; ++k) {
      std::vector<int64_t> all = s.Body(0, k), b = s.Body(1, k);
      all.insert(all.end(), b.begin(), b.end());
      std::sort(all.begin(), all.end());
      all.erase(std::unique(all.begin(), all.end()), all.end());
      out.push_back(HullOf(s.vol, all));
    }
    return out;
  }();
  return hulls.at(f);
}

void ExpectSameFrame(const LabeledFrame& a, const LabeledFrame& b, int f) {
  ASSERT_EQ(a.voxel_track, b.voxel_track) << "frame " << f;
  ASSERT_EQ(a.tracks.size(), b.tracks.size()) << "frame " << f;
  for (size_t k = 0; k < a.tracks.size(); ++k) {
    EXPECT_EQ(a.tracks[k].id, b.tracks[k].id) << "frame " << f;
    EXPECT_EQ(a.tracks[k].floor, b.tracks[k].floor) << "frame " << f;
    EXPECT_EQ(a.tracks[k].velocity, b.tracks[k].velocity) << "frame " << f;
  }
  ASSERT_EQ(a.events.size(), b.events.size()) << "frame " << f;
  for (size_t k = 0; k < a.events.size(); ++k) {
    EXPECT_EQ(a.events[k].kind, b.events[k].kind) << "frame " << f;
    EXPECT_EQ(a.events[k].track, b.events[k].track) << "frame " << f;
  }
}

TEST(Labeler, ARestoredStateGoesOnExactlyAsTheOriginal) {
  // Checkpoints before the people are born, while they touch and after:
  // a labeler restored from any of them labels the rest of the walk exactly
  // as the one that never stopped.
  TwoWalkers s;
  for (int cut : {1, 2, 10, 40, 48, 55, 70}) {
    VolumeLabeler original(s.vol, {});
    std::string state;
    std::vector<LabeledFrame> want(96);
    for (int f = 0; f < 96; ++f) {
      ASSERT_TRUE(original.Label(WalkersHull(s, f), f, f * 33333, &want[f]).ok());
      if (f == cut) state = original.SaveState();
    }
    VolumeLabeler restored(s.vol, {});
    ASSERT_TRUE(restored.RestoreState(state).ok()) << "cut " << cut;
    for (int f = cut + 1; f < 96; ++f) {
      LabeledFrame got;
      ASSERT_TRUE(restored.Label(WalkersHull(s, f), f, f * 33333, &got).ok());
      ExpectSameFrame(want[f], got, f);
    }
    if (cut == 40) std::printf("label state of two walkers: %zu bytes\n", state.size());
  }
}

TEST(Labeler, AfterAGapARestoredStateKeepsTheIds) {
  // A resumed session loses the frames between its checkpoint and the crash:
  // 12 frames (0.4 s) are skipped here, the walkers in contact meanwhile.
  TwoWalkers s;
  VolumeLabeler original(s.vol, {});
  LabeledFrame out;
  std::string state;
  for (int f = 0; f <= 36; ++f) ASSERT_TRUE(original.Label(WalkersHull(s, f), f, f * 33333, &out).ok());
  ASSERT_EQ(out.tracks.size(), 2u);
  const int left_id = out.tracks[0].centroid.x() < out.tracks[1].centroid.x() ? out.tracks[0].id : out.tracks[1].id;
  state = original.SaveState();
  VolumeLabeler restored(s.vol, {});
  ASSERT_TRUE(restored.RestoreState(state).ok());
  int enters = 0;
  for (int f = 49; f < 96; ++f) {
    ASSERT_TRUE(restored.Label(WalkersHull(s, f), f, f * 33333, &out).ok());
    for (const auto& e : out.events) enters += e.kind == LabelEvent::kEnter;
    ASSERT_EQ(out.tracks.size(), 2u) << "frame " << f;
    // Walker 0 walks towards +x: after they pass it is the one on the right.
    const bool passed = s.Pos(0, f).x() > s.Pos(1, f).x();
    const TrackState& a = out.tracks[0].centroid.x() < out.tracks[1].centroid.x() ? out.tracks[0] : out.tracks[1];
    const TrackState& b = &a == &out.tracks[0] ? out.tracks[1] : out.tracks[0];
    EXPECT_EQ(passed ? b.id : a.id, left_id) << "frame " << f;
  }
  EXPECT_EQ(enters, 0) << "nobody is born again";
}

TEST(Labeler, ADamagedStateIsRefusedAndChangesNothing) {
  TwoWalkers s;
  VolumeLabeler original(s.vol, {});
  LabeledFrame out;
  for (int f = 0; f <= 20; ++f) ASSERT_TRUE(original.Label(WalkersHull(s, f), f, f * 33333, &out).ok());
  const std::string state = original.SaveState();
  VolumeLabeler other(SmallVolume({100, 40, 51}), {});
  EXPECT_EQ(other.RestoreState(state).code(), StatusCode::kDataLoss) << "another volume";
  int refused = 0, tried = 0;
  for (size_t cut = 0; cut < state.size(); cut += std::max<size_t>(1, state.size() / 200)) {
    VolumeLabeler l(s.vol, {});
    ++tried;
    refused += !l.RestoreState(state.substr(0, cut)).ok();
  }
  EXPECT_EQ(refused, tried) << "every truncation is refused";
  // Bytes flipped anywhere: never a crash (ASan / UBSan check the reads), and
  // a refused state leaves the labeler as it was.
  for (size_t i = 0; i < state.size(); i += 7) {
    std::string bad = state;
    bad[i] = static_cast<char>(bad[i] ^ 0x5a);
    VolumeLabeler l(s.vol, {});
    ASSERT_TRUE(l.RestoreState(state).ok());
    const Status st = l.RestoreState(bad);
    LabeledFrame a, b;
    const Status labeled = l.Label(WalkersHull(s, 21), 21, 21 * 33333, &a);  // accepted or not: no crash
    if (!st.ok()) {
      EXPECT_EQ(st.code(), StatusCode::kDataLoss);
      ASSERT_TRUE(labeled.ok());
      VolumeLabeler ref(s.vol, {});
      ASSERT_TRUE(ref.RestoreState(state).ok());
      ASSERT_TRUE(ref.Label(WalkersHull(s, 21), 21, 21 * 33333, &b).ok());
      ExpectSameFrame(b, a, 21);
    }
  }
  // A resumed session's history may hold ids the state has not seen.
  VolumeLabeler l(s.vol, {});
  l.ReserveIds(40);
  for (int f = 0; f <= 3; ++f) ASSERT_TRUE(l.Label(WalkersHull(s, f), f, f * 33333, &out).ok());
  ASSERT_EQ(out.tracks.size(), 2u);
  EXPECT_EQ(out.tracks[0].id, 40);
  EXPECT_EQ(out.tracks[1].id, 41);
}

TEST(Labeler, BadInputIsAnError) {
  const Volume vol = SmallVolume({20, 20, 20});
  VolumeLabeler labeler(vol, {});
  LabeledFrame out;
  Hull wrong;
  wrong.occupancy.assign(3, 0);
  EXPECT_EQ(labeler.Label(wrong, 0, 0, &out).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(labeler.Label(HullOf(vol, {}), 0, 1000, &out).ok());
  EXPECT_EQ(labeler.Label(HullOf(vol, {}), 1, 500, &out).code(), StatusCode::kInvalidArgument);
  LabelOptions bad;
  bad.birth_frames = 0;
  VolumeLabeler b(vol, bad);
  EXPECT_FALSE(b.Label(HullOf(vol, {}), 0, 0, &out).ok());
  EXPECT_EQ(labeler.search_distance_voxels(), 7);
  EXPECT_EQ(labeler.min_person_voxels(), 1000);
}

}  // namespace
}  // namespace voxcap
