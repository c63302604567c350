// A session checkpoint through the whole pipeline after segmentation: the
// two-person demo scene (8 VGA cameras, the studio's true masks), carved,
// labelled and given skeletons with the build's default codebook. A
// pipeline restored from the labeler's and the pose stage's state after
// frame k goes on exactly as the one that never stopped: the same voxel
// labels, ids, events and joints, frame after frame.
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <tbb/parallel_for.h>

#include "pipeline/pipeline.h"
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

TEST(Checkpoint, APoseStateIsRefusedWhenDamaged) {
  const Take& t = TwoPeople();
  auto cb = DefaultCodebook();
  ASSERT_TRUE(cb);
  auto p = CapturePipeline::Create(t.studio->rig(), {}, cb);
  ASSERT_TRUE(p.ok());
  FrameOutput out;
  for (int f = 0; f < 20; ++f) ASSERT_TRUE(Step(**p, t, f, &out).ok());
  const std::string label = (*p)->LabelState(), pose = (*p)->PoseState();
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

}  // namespace
}  // namespace voxcap
