// A session checkpoint through the whole pipeline after segmentation: the
// two-person demo scene (8 VGA cameras, the studio's true masks), carved,
// labelled and given skeletons with the build's default codebook. A
// pipeline restored from the labeler's and the pose stage's state after
// frame k goes on exactly as the one that never stopped: the same voxel
// labels, ids, events and joints, frame after frame.
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "core/bytes.h"
#include <tbb/parallel_for.h>

#include "pipeline/pipeline.h"
#include "sim/detector.h"
#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

constexpr int kFrames = 70;

struct Take {
  std::unique_ptr<Studio> studio;
  std::vector<std::vector<BitMask>> masks;  // [frame][view]
  std::vector<int64_t> timestamps;
};

const Take& TwoPeople() {
  static Take* t = [] {
    auto* take = new Take;
    StatusOr<SceneSpec> scene = LoadScene(std::string(VOXCAP_SOURCE_DIR) + "/scenes/two_people.yaml");
    EXPECT_TRUE(scene.ok()) << scene.status().ToString();
    auto studio = Studio::Create(*scene);
    EXPECT_TRUE(studio.ok()) << studio.status().ToString();
    take->studio = std::move(*studio);
    const Studio& s = *take->studio;
    for (int f = 0; f < kFrames; ++f) {
      const FrameTruth truth = s.Truth(f);
      std::vector<BitMask> views(s.num_views());
      tbb::parallel_for(0, s.num_views(), [&](int v) {
        cv::Mat bgr, ids;
        s.RenderView(truth, v, &bgr, &ids);
        views[v].Reset(ids.cols, ids.rows);
        for (int y = 0; y < ids.rows; ++y)
          for (int x = 0; x < ids.cols; ++x)
            if (ids.at<uint8_t>(y, x)) views[v].Set(x, y);
      });
      take->masks.push_back(std::move(views));
      take->timestamps.push_back(truth.timestamp_us);
    }
    return take;
  }();
  return *t;
}

std::shared_ptr<const Codebook> DefaultCodebook() {
  static std::shared_ptr<const Codebook> cb = [] {
    auto c = Codebook::Load(VOXCAP_DEFAULT_CODEBOOK);
    EXPECT_TRUE(c.ok()) << c.status().ToString();
    return c.ok() ? std::shared_ptr<const Codebook>(std::move(*c)) : nullptr;
  }();
  return cb;
}

Status Step(CapturePipeline& p, const Take& t, int f, FrameOutput* out) {
  VOXCAP_RETURN_IF_ERROR(p.CarveAndLabel(t.masks[f], f, t.timestamps[f], out));
  return p.EstimatePoses(out);
}

TEST(Checkpoint, ARestoredPipelineGoesOnExactlyAsTheOriginal) {
  const Take& t = TwoPeople();
  auto cb = DefaultCodebook();
  ASSERT_TRUE(cb);
  for (int cut : {1, 30, 50}) {  // before the people are tracked, walking, after they met
    auto original = CapturePipeline::Create(t.studio->rig(), {}, cb);
    ASSERT_TRUE(original.ok()) << original.status().ToString();
    std::vector<FrameOutput> want(kFrames);
    std::string label, pose;
    for (int f = 0; f < kFrames; ++f) {
      ASSERT_TRUE(Step(**original, t, f, &want[f]).ok());
      if (f == cut) {
        label = (*original)->LabelState();
        pose = (*original)->PoseState();
      }
    }
    auto restored = CapturePipeline::Create(t.studio->rig(), {}, cb);
    ASSERT_TRUE(restored.ok());
    ASSERT_TRUE((*restored)->RestoreState(label, pose, 1).ok());
    int poses = 0;
    for (int f = cut + 1; f < kFrames; ++f) {
      FrameOutput got;
      ASSERT_TRUE(Step(**restored, t, f, &got).ok());
      ASSERT_EQ(got.labels.voxel_track, want[f].labels.voxel_track) << "cut " << cut << ", frame " << f;
      ASSERT_EQ(got.labels.events.size(), want[f].labels.events.size()) << "cut " << cut << ", frame " << f;
      ASSERT_EQ(got.poses.size(), want[f].poses.size()) << "cut " << cut << ", frame " << f;
      for (size_t k = 0; k < got.poses.size(); ++k) {
        const PersonPose& a = got.poses[k];
        const PersonPose& b = want[f].poses[k];
        EXPECT_EQ(a.track, b.track);
        EXPECT_EQ(a.entry, b.entry) << "cut " << cut << ", frame " << f << ": the decoder goes on as it was";
        for (int j = 0; j < kNumJoints; ++j) {
          ASSERT_EQ(a.joints[j], b.joints[j]) << "cut " << cut << ", frame " << f << ", joint " << j;
        }
        ++poses;
      }
    }
    EXPECT_GT(poses, 0);
    std::printf("cut after frame %d: label state %zu bytes, pose state %zu bytes; %d poses equal\n", cut,
                label.size(), pose.size(), poses);
  }
}

// With the body fit on (PoseOptions::body_frames), its samples and the
// body they made are in the state: a restored pipeline goes on exactly as
// the original, bone for bone.
std::string AsPreviousLayout(const std::string& state);

TEST(Checkpoint, TheBodyFitIsPartOfTheState) {
  const Take& t = TwoPeople();
  auto cb = DefaultCodebook();
  ASSERT_TRUE(cb);
  PipelineOptions o;
  o.pose.body_frames = 90;
  constexpr int kCut = 30;
  auto original = CapturePipeline::Create(t.studio->rig(), o, cb);
  ASSERT_TRUE(original.ok()) << original.status().ToString();
  FrameOutput out;
  for (int f = 0; f <= kCut; ++f) ASSERT_TRUE(Step(**original, t, f, &out).ok());
  const std::string label = (*original)->LabelState(), pose = (*original)->PoseState();
  auto restored = CapturePipeline::Create(t.studio->rig(), o, cb);
  ASSERT_TRUE(restored.ok());
  ASSERT_TRUE((*restored)->RestoreState(label, pose, 1).ok());
  // A pipeline without the body's state (the VPE4 layout's reading) differs.
  auto fresh = CapturePipeline::Create(t.studio->rig(), o, cb);
  ASSERT_TRUE(fresh.ok());
  ASSERT_TRUE((*fresh)->RestoreState(label, AsPreviousLayout(pose), 1).ok());
  int poses = 0, differ = 0;
  for (int f = kCut + 1; f < kCut + 10; ++f) {
    FrameOutput a, b, c;
    ASSERT_TRUE(Step(**original, t, f, &a).ok());
    ASSERT_TRUE(Step(**restored, t, f, &b).ok());
    ASSERT_TRUE(Step(**fresh, t, f, &c).ok());
    ASSERT_EQ(a.poses.size(), b.poses.size());
    for (size_t k = 0; k < a.poses.size(); ++k) {
      for (int j = 0; j < kNumJoints; ++j) ASSERT_EQ(a.poses[k].joints[j], b.poses[k].joints[j]) << "frame " << f;
      ASSERT_EQ(a.poses[k].height_m, b.poses[k].height_m);
      ++poses;
    }
    for (size_t k = 0; k < std::min(a.poses.size(), c.poses.size()); ++k) differ += a.poses[k].height_m != c.poses[k].height_m;
  }
  EXPECT_GT(poses, 10);
  EXPECT_GT(differ, 0) << "the body fit changed nothing: the test would not see a lost body";
}

// Hybrid mode: the bones the keypoints measured are in the state too: a
// restored pipeline given the same detections goes on exactly as the
// original, and one restored without them (an older layout) does not.
TEST(Checkpoint, TheKeypointsBonesArePartOfTheState) {
  const Take& t = TwoPeople();
  auto cb = DefaultCodebook();
  ASSERT_TRUE(cb);
  const SyntheticDetector detector(t.studio->rig(), {});
  auto step = [&](CapturePipeline& p, int f, FrameOutput* out) {
    VOXCAP_RETURN_IF_ERROR(p.CarveAndLabel(t.masks[f], f, t.timestamps[f], out));
    out->detections = detector.Detect(t.studio->Truth(f)).views;
    return p.EstimatePoses(out);
  };
  constexpr int kCut = 30;
  auto original = CapturePipeline::Create(t.studio->rig(), {}, cb);
  ASSERT_TRUE(original.ok()) << original.status().ToString();
  FrameOutput out;
  for (int f = 0; f <= kCut; ++f) ASSERT_TRUE(step(**original, f, &out).ok());
  const std::string label = (*original)->LabelState(), pose = (*original)->PoseState();
  auto restored = CapturePipeline::Create(t.studio->rig(), {}, cb);
  auto older = CapturePipeline::Create(t.studio->rig(), {}, cb);
  ASSERT_TRUE(restored.ok() && older.ok());
  ASSERT_TRUE((*restored)->RestoreState(label, pose, 1).ok());
  ASSERT_TRUE((*older)->RestoreState(label, AsPreviousLayout(pose), 1).ok());
  int poses = 0, differ = 0;
  for (int f = kCut + 1; f < kCut + 6; ++f) {
    FrameOutput a, b, c;
    ASSERT_TRUE(step(**original, f, &a).ok());
    ASSERT_TRUE(step(**restored, f, &b).ok());
    ASSERT_TRUE(step(**older, f, &c).ok());
    ASSERT_EQ(a.poses.size(), b.poses.size());
    for (size_t k = 0; k < a.poses.size(); ++k) {
      for (int j = 0; j < kNumJoints; ++j) ASSERT_EQ(a.poses[k].joints[j], b.poses[k].joints[j]) << "frame " << f;
      ASSERT_EQ(a.poses[k].height_m, b.poses[k].height_m);
      ++poses;
    }
    for (size_t k = 0; k < std::min(a.poses.size(), c.poses.size()); ++k)
      differ += a.poses[k].height_m != c.poses[k].height_m;
  }
  EXPECT_GT(poses, 5);
  EXPECT_GT(differ, 0) << "the keypoints' bones changed nothing: the test would not see them lost";
}

// The pose state as an earlier release wrote it ("VPE2": no previous axis,
// no previous report and no body fit per person), made from this build's
// by leaving them out.
std::string AsPreviousLayout(const std::string& state) {
  ByteReader r(state);
  ByteWriter w;
  bool ok = true;
  auto f32 = [&](bool keep) {
    float f = 0;
    ok = ok && r.F32(&f);
    if (keep) w.F32(f);
  };
  auto f64 = [&] {
    double d = 0;
    ok = ok && r.F64(&d);
    w.F64(d);
  };
  auto i64 = [&] {
    int64_t i = 0;
    ok = ok && r.I64(&i);
    w.I64(i);
  };
  auto u8 = [&](bool keep = true) {
    uint8_t u = 0;
    ok = ok && r.U8(&u);
    if (keep) w.U8(u);
    return u;
  };
  auto varint = [&] {
    uint64_t v = 0;
    ok = ok && r.Varint(&v);
    w.Varint(v);
    return v;
  };
  uint32_t magic = 0;
  ok = r.U32(&magic);
  w.U32(0x32455056);
  const uint64_t joints = varint(), count = varint();
  for (uint64_t p = 0; p < count && ok; ++p) {
    varint();  // id
    const uint64_t heights = varint();
    for (uint64_t k = 0; k < heights; ++k) f32(true);
    for (uint64_t k = 0; k < joints; ++k) f64();  // bone sums
    varint();                                     // bone frames
    f32(true);                                    // trunk scale
    u8();                                         // have previous
    for (uint64_t k = 0; k < 3 * joints; ++k) f32(true);
    f32(false);  // the previous axis: left out
    f32(false);
    u8(false);  // the previous report: left out
    for (uint64_t k = 0; k < 3 * joints; ++k) f32(false);
    i64();  // previous time, last frame
    i64();
    if (u8()) {  // the decoder's newest layer
      const uint64_t n = varint();
      for (uint64_t k = 0; k < n; ++k) {
        varint();
        varint();
        f32(true);
        f32(true);
      }
    }
    if (u8(false))  // the body fit: left out
      for (uint64_t k = 0; k < joints; ++k) f32(false);
    uint64_t samples = 0;
    ok = ok && r.Varint(&samples);
    for (uint64_t k = 0; k < samples * joints; ++k) f32(false);
    for (int g = 0; g < 4; ++g) {  // the keypoints' bones (VPE6): left out
      uint64_t n = 0;
      ok = ok && r.Varint(&n);
      for (uint64_t k = 0; k < n; ++k) f32(false);
    }
    if (u8(false))
      for (uint64_t k = 0; k < joints; ++k) f32(false);
  }
  EXPECT_TRUE(ok && r.done());
  return w.Take();
}

// A pipeline with the default codebook run over the take's first `frames`;
// `out` gets the last frame's output.
void RunTo(const Take& t, const std::shared_ptr<const Codebook>& cb, int frames,
           std::unique_ptr<CapturePipeline>* pipe, FrameOutput* out) {
  ASSERT_TRUE(cb);
  auto p = CapturePipeline::Create(t.studio->rig(), {}, cb);
  ASSERT_TRUE(p.ok());
  for (int f = 0; f < frames; ++f) ASSERT_TRUE(Step(**p, t, f, out).ok());
  *pipe = std::move(*p);
}

TEST(Checkpoint, APoseStateOfThePreviousReleaseResumes) {
  const Take& t = TwoPeople();
  auto cb = DefaultCodebook();
  std::unique_ptr<CapturePipeline> p;
  FrameOutput out;
  ASSERT_NO_FATAL_FAILURE(RunTo(t, cb, 30, &p, &out));
  ASSERT_FALSE(out.poses.empty());
  const std::string old = AsPreviousLayout(p->PoseState());
  auto q = CapturePipeline::Create(t.studio->rig(), {}, cb);
  ASSERT_TRUE(q.ok());
  const Status restored = (*q)->RestoreState(p->LabelState(), old, 1);
  ASSERT_TRUE(restored.ok()) << restored.ToString();
  // It goes on from there: the same people, close to the original's poses.
  FrameOutput a, b;
  ASSERT_TRUE(Step(*p, t, 30, &a).ok());
  ASSERT_TRUE(Step(**q, t, 30, &b).ok());
  ASSERT_EQ(a.poses.size(), b.poses.size());
  for (size_t k = 0; k < a.poses.size(); ++k) {
    EXPECT_EQ(a.poses[k].track, b.poses[k].track);
    EXPECT_LT((a.poses[k].joints[kPelvis] - b.poses[k].joints[kPelvis]).norm(), 0.1f);
  }
}

TEST(Checkpoint, APoseStateIsRefusedWhenDamaged) {
  const Take& t = TwoPeople();
  auto cb = DefaultCodebook();
  std::unique_ptr<CapturePipeline> p;
  FrameOutput out;
  ASSERT_NO_FATAL_FAILURE(RunTo(t, cb, 20, &p, &out));
  const std::string label = p->LabelState(), pose = p->PoseState();
  ASSERT_FALSE(pose.empty());
  // One pipeline takes every attempt: a refused state leaves it as it was.
  auto q = CapturePipeline::Create(t.studio->rig(), {}, cb);
  ASSERT_TRUE(q.ok());
  for (size_t cut = 1; cut < pose.size(); cut += std::max<size_t>(1, pose.size() / 100)) {
    EXPECT_EQ((*q)->RestoreState(label, pose.substr(0, cut), 1).code(), StatusCode::kDataLoss) << cut;
  }
  int accepted = 0;
  for (size_t i = 0; i < pose.size(); i += 3) {
    std::string bad = pose;
    bad[i] = static_cast<char>(bad[i] ^ 0xa5);
    if ((*q)->RestoreState(label, bad, 1).ok()) {
      ++accepted;
      // Accepted bytes (a flipped float, say): the pipeline must still run
      // (ASan and UBSan check it), whatever it makes of them.
      FrameOutput o;
      static_cast<void>(Step(**q, t, 20, &o));
    }
  }
  std::printf("%zu-byte pose state: every truncation refused, %d of %zu byte flips accepted and run\n",
              pose.size(), accepted, (pose.size() + 2) / 3);
}


// The quality figures: with the true masks the people's predicted
// silhouettes are filled; a frame whose masks come out empty loses both
// people, and says so (segmentation_lost), where a miss would otherwise look
// like two people leaving.
TEST(Quality, PredictedSilhouettesAndALostPersonAreReported) {
  const Take& t = TwoPeople();
  auto p = CapturePipeline::Create(t.studio->rig(), {}, nullptr);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  const int nc = t.studio->num_views();
  constexpr int kLast = 40;
  FrameOutput out;
  int lost = 0;
  for (int f = 0; f <= kLast; ++f) {
    ASSERT_TRUE((*p)->CarveAndLabel(t.masks[f], f, t.timestamps[f], &out).ok());
    for (const LabelEvent& e : out.labels.events) lost += e.kind == LabelEvent::kSegmentationLost;
    ASSERT_EQ(out.views.size(), static_cast<size_t>(nc));
    for (int v = 0; v < nc; ++v) {
      const BitMask& m = t.masks[f][v];
      EXPECT_NEAR(out.views[v].foreground_fraction, static_cast<double>(m.Count()) / (m.width() * m.height()),
                  1e-12);
      EXPECT_TRUE(std::isnan(out.views[v].ambiguous_fraction));  // masks, not images
      if (f == 0) EXPECT_TRUE(std::isnan(out.views[v].predicted_empty_fraction));  // nobody tracked yet
    }
  }
  EXPECT_EQ(lost, 0);
  ASSERT_EQ(out.labels.tracks.size(), 2u);
  for (int v = 0; v < nc; ++v) {
    EXPECT_LT(out.views[v].predicted_empty_fraction, 0.15) << "view " << v;  // filled: the masks hold the people
  }
  // The segmentation "loses" everyone: every view's mask comes out empty.
  std::vector<BitMask> none(nc);
  for (int v = 0; v < nc; ++v) none[v].Reset(t.masks[0][v].width(), t.masks[0][v].height());
  ASSERT_TRUE((*p)->CarveAndLabel(none, kLast + 1, t.timestamps[kLast + 1], &out).ok());
  std::vector<int> gone;
  for (const LabelEvent& e : out.labels.events) {
    if (e.kind == LabelEvent::kSegmentationLost) gone.push_back(e.track);
  }
  EXPECT_EQ(gone.size(), 2u);
  for (int v = 0; v < nc; ++v) {
    EXPECT_EQ(out.views[v].foreground_fraction, 0.0);
    EXPECT_GT(out.views[v].predicted_empty_fraction, 0.99) << "view " << v;
  }
}

// Guided carving with the true masks: in two of the eight views the
// colour model "could not decide" on the people (their pixels moved from
// the mask to the undecided set). Colour alone then carves most of them
// away; with the previous frame's people as the prior they come back, and
// nothing outside the hull of the whole masks is added. With nobody left
// to see, an all-undecided view adds nothing: the prior fades.
TEST(Guide, ThePreviousFramesPeopleKeepWhatTwoViewsCouldNotDecide) {
  const Take& t = TwoPeople();
  const int nc = t.studio->num_views();
  PipelineOptions opt, off;
  opt.guide.enabled = true;
  opt.guide.untracked_prior = false;  // the tracked people alone
  off.guide.enabled = false;
  auto guided = CapturePipeline::Create(t.studio->rig(), opt, nullptr);
  auto plain = CapturePipeline::Create(t.studio->rig(), off, nullptr);
  auto whole = CapturePipeline::Create(t.studio->rig(), {}, nullptr);
  ASSERT_TRUE(guided.ok() && plain.ok() && whole.ok());
  auto blank = [&](int v) {
    BitMask b;
    b.Reset(t.masks[0][v].width(), t.masks[0][v].height());
    return b;
  };
  int64_t truth = 0, kept_plain = 0, kept_guided = 0, outside = 0;
  double worst = 1;  // the guided hull's worst frame
  FrameOutput g, q, w;
  for (int f = 0; f < 40; ++f) {
    std::vector<BitMask> masks = t.masks[f], undecided(nc);
    for (int v = 0; v < nc; ++v) undecided[v] = blank(v);
    if (f >= 10) {  // views 2 and 5 lose the people to "undecided"
      for (int v : {2, 5}) std::swap(masks[v], undecided[v]);
    }
    ASSERT_TRUE((*guided)->CarveAndLabel(masks, f, t.timestamps[f], &g, nullptr, &undecided).ok());
    ASSERT_TRUE((*plain)->CarveAndLabel(masks, f, t.timestamps[f], &q, nullptr, &undecided).ok());
    ASSERT_TRUE((*whole)->CarveAndLabel(t.masks[f], f, t.timestamps[f], &w).ok());
    EXPECT_EQ(q.guided_voxels, 0);
    if (f < 10) {
      EXPECT_EQ(g.guided_voxels, 0) << "frame " << f;  // nothing undecided
      continue;
    }
    truth += static_cast<int64_t>(w.hull.voxels.size());
    int64_t kf = 0;
    for (uint32_t v : w.hull.voxels) kf += g.hull.Get(v);
    worst = std::min(worst, static_cast<double>(kf) / std::max<size_t>(1, w.hull.voxels.size()));
    for (uint32_t v : w.hull.voxels) kept_plain += q.hull.Get(v), kept_guided += g.hull.Get(v);
    for (uint32_t v : g.hull.voxels) outside += !w.hull.Get(v);
    EXPECT_EQ(g.labels.tracks.size(), 2u) << "frame " << f;
  }
  ASSERT_GT(truth, 0);
  const double plain_recall = static_cast<double>(kept_plain) / truth;
  const double guided_recall = static_cast<double>(kept_guided) / truth;
  std::printf("whole-mask hull kept: colour alone %.3f, guided %.3f (worst frame %.3f); %lld voxels outside it\n",
              plain_recall, guided_recall, worst, static_cast<long long>(outside));
  // 30 frames with two views blind: the limbs that swing faster than the
  // margin are lost for a while, and the silhouettes' 1-pixel edge in the
  // two views (the carver grows foreground by a pixel, not "undecided"):
  // 0.84 of the whole-mask hull, 0.79 at worst.
  EXPECT_LT(plain_recall, 0.1);
  EXPECT_GT(guided_recall, 0.8);
  EXPECT_GT(worst, 0.75);
  EXPECT_EQ(outside, 0);
  // Everyone gone, every pixel of every view undecided: nothing is kept.
  std::vector<BitMask> none(nc), all(nc);
  for (int v = 0; v < nc; ++v) {
    none[v] = blank(v);
    all[v] = blank(v);
    for (int y = 0; y < all[v].height(); ++y)
      for (int x = 0; x < all[v].width(); ++x) all[v].Set(x, y);
  }
  ASSERT_TRUE((*guided)->CarveAndLabel(none, 40, t.timestamps[40], &g, nullptr, &all).ok());
  EXPECT_EQ(g.guided_voxels, 0);
  EXPECT_TRUE(g.hull.voxels.empty());
  // Masks from a client carry no undecided pixels: nothing to guide with.
  ASSERT_TRUE((*guided)->CarveAndLabel(t.masks[41], 41, t.timestamps[41], &g).ok());
  EXPECT_EQ(g.guided_voxels, 0);
  // A flooded frame (every pixel foreground), then every pixel undecided: the
  // whole volume is no prior (it would cost more than the carving).
  ASSERT_TRUE((*guided)->CarveAndLabel(all, 42, t.timestamps[42], &g, nullptr, &all).ok());
  const size_t flooded = g.hull.voxels.size();
  ASSERT_GT(flooded, size_t{1} << 18);
  ASSERT_TRUE((*guided)->CarveAndLabel(none, 43, t.timestamps[43], &g, nullptr, &all).ok());
  EXPECT_EQ(g.guided_voxels, 0);
}

// A person the colour model half loses from the very first frame: in two
// views the upper half of everyone's silhouette is "undecided". Colour alone
// carves only the legs, too little to be a person; with the untracked prior
// the guided carving grows the hull back up frame by frame (a voxel of
// margin each), the people are found, and nothing outside the hull of the
// whole masks is added.
TEST(Guide, TheUntrackedPriorFindsPeopleHalfLostFromTheStart) {
  const Take& t = TwoPeople();
  const int nc = t.studio->num_views();
  auto run = [&](bool untracked, int64_t* kept, int64_t* truth, int64_t* outside, size_t* people) {
    PipelineOptions opt;
    opt.guide.enabled = true;
    opt.guide.untracked_prior = untracked;
    auto p = CapturePipeline::Create(t.studio->rig(), opt, nullptr);
    auto whole = CapturePipeline::Create(t.studio->rig(), {}, nullptr);
    ASSERT_TRUE(p.ok() && whole.ok());
    *kept = *truth = *outside = 0;
    FrameOutput g, w;
    for (int f = 0; f < 45; ++f) {
      std::vector<BitMask> masks = t.masks[f], undecided(nc);
      for (int v = 0; v < nc; ++v) {
        undecided[v].Reset(masks[v].width(), masks[v].height());
        if (v != 2 && v != 5) continue;
        int top = masks[v].height(), bottom = -1;
        for (int y = 0; y < masks[v].height(); ++y)
          for (int x = 0; x < masks[v].width(); ++x)
            if (masks[v].Get(x, y)) top = std::min(top, y), bottom = std::max(bottom, y);
        for (int y = 0; y <= (top + bottom) / 2; ++y) {
          for (int x = 0; x < masks[v].width(); ++x) {
            if (!masks[v].Get(x, y)) continue;
            masks[v].Row(y)[x >> 6] &= ~(uint64_t{1} << (x & 63));
            undecided[v].Set(x, y);
          }
        }
      }
      ASSERT_TRUE((*p)->CarveAndLabel(masks, f, t.timestamps[f], &g, nullptr, &undecided).ok());
      ASSERT_TRUE((*whole)->CarveAndLabel(t.masks[f], f, t.timestamps[f], &w).ok());
      if (f < 35) continue;  // the last ten frames are scored
      *truth += static_cast<int64_t>(w.hull.voxels.size());
      for (uint32_t v : w.hull.voxels) *kept += g.hull.Get(v);
      for (uint32_t v : g.hull.voxels) *outside += !w.hull.Get(v);
    }
    *people = g.labels.tracks.size();
  };
  int64_t kept = 0, truth = 0, outside = 0;
  size_t people = 0;
  run(false, &kept, &truth, &outside, &people);
  const double tracked_only = static_cast<double>(kept) / std::max<int64_t>(1, truth);
  const size_t people_tracked_only = people;
  run(true, &kept, &truth, &outside, &people);
  const double with_untracked = static_cast<double>(kept) / std::max<int64_t>(1, truth);
  std::printf("whole-mask hull kept: tracked prior %.3f (%zu people), untracked prior too %.3f (%zu people); "
              "%lld voxels outside it\n",
              tracked_only, people_tracked_only, with_untracked, people, static_cast<long long>(outside));
  EXPECT_EQ(people_tracked_only, 0u);
  EXPECT_LT(tracked_only, 0.6);
  EXPECT_EQ(people, 2u);
  // Growing back a voxel of margin a frame, the upper bodies (~30 voxels
  // tall at 30 mm) take a second to come back.
  EXPECT_GT(with_untracked, 0.7);
  EXPECT_EQ(outside, 0);
}

}  // namespace
}  // namespace voxcap
