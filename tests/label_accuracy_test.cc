// Labeling accuracy on studio scenes, through the whole front end: render ->
// JPEG q85 -> decode -> sparse segmentation + carving -> search type volume
// labeling, scored against the studio's per-person voxels (bench/label_score.h).
// VOXCAP_TRACE=1 prints the people's floor positions every 6 frames (for
// designing scenes where people pass close without walking through each other).
#include <cstdio>
#include <cstdlib>

#include <gtest/gtest.h>
#include <tbb/parallel_for.h>

#include "bench/label_score.h"
#include "pipeline/carve/carver.h"
#include "pipeline/codec/codec.h"
#include "pipeline/label/labeler.h"
#include "pipeline/segment/segmenter.h"
#include "io/files.h"
#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

cv::Mat ThroughJpeg(const cv::Mat& img, int quality) {
  StatusOr<cv::Mat> out = JpegRoundTrip(img, quality);
  return out.ok() ? *out : cv::Mat();
}

struct SceneRun {
  LabelScore score;
  int enters = 0, leaves = 0, contact_starts = 0;
  double min_pelvis_distance_m = 1e9;
};

SceneRun RunScene(const std::string& file) {
  SceneRun run;
  StatusOr<SceneSpec> scene = LoadScene(std::string(VOXCAP_SOURCE_DIR) + "/tests/data/scenes/" + file);
  EXPECT_TRUE(scene.ok()) << scene.status().ToString();
  if (!scene.ok()) return run;
  StatusOr<std::unique_ptr<Studio>> studio_or = Studio::Create(*scene);
  EXPECT_TRUE(studio_or.ok()) << studio_or.status().ToString();
  if (!studio_or.ok()) return run;
  const Studio& studio = **studio_or;
  const int views = studio.num_views();
  std::vector<std::unique_ptr<ColourDistortionSegmenter>> segs(views);
  tbb::parallel_for(0, views, [&](int v) {
    std::vector<cv::Mat> bgs;
    for (int k = 0; k < scene->num_background_frames; ++k) {
      cv::Mat img;
      studio.RenderBackground(k, v, &img);
      bgs.push_back(ThroughJpeg(img, scene->jpeg_quality));
    }
    auto s = ColourDistortionSegmenter::FromEmptyFrames(bgs, {});
    if (s.ok()) segs[v] = std::move(*s);
  });
  std::vector<ColourDistortionSegmenter*> seg_ptrs;
  for (auto& s : segs) {
    EXPECT_TRUE(s);
    if (!s) return run;
    seg_ptrs.push_back(s.get());
  }
  StatusOr<ProjectionTable> table = ProjectionTable::Build(studio.rig(), studio.volume());
  EXPECT_TRUE(table.ok());
  if (!table.ok()) return run;
  const Carver carver(&*table, {});
  LabelOptions options;
  // VOXCAP_LABEL_MOTION_COMPENSATION=0 measures the labeler without it
  // (docs/labeling.md; the four-person scene then misses its targets).
  if (const char* e = std::getenv("VOXCAP_LABEL_MOTION_COMPENSATION")) {
    options.motion_compensation = std::string(e) != "0";
  }
  VolumeLabeler labeler(studio.volume(), options);
  LabelScorer scorer(studio.volume(), static_cast<int>(scene->people.size()),
                     labeler.min_person_voxels(), options.birth_frames);
  for (int f = 0; f < studio.num_frames(); ++f) {
    const FrameTruth truth = studio.Truth(f);
    for (size_t a = 0; a < truth.people.size(); ++a) {
      for (size_t b = a + 1; b < truth.people.size(); ++b) {
        run.min_pelvis_distance_m = std::min(
            run.min_pelvis_distance_m,
            (truth.people[a].points[kPelvis] - truth.people[b].points[kPelvis]).head<2>().norm());
      }
    }
    if (std::getenv("VOXCAP_TRACE") && f % 6 == 0) {
      for (const auto& p : truth.people) {
        std::printf("f %d person %d pelvis %.2f %.2f\n", f, p.id, p.points[kPelvis].x(), p.points[kPelvis].y());
      }
    }
    std::vector<cv::Mat> images(views);
    tbb::parallel_for(0, views, [&](int v) {
      cv::Mat img;
      studio.RenderView(truth, v, &img, nullptr);
      images[v] = ThroughJpeg(img, scene->jpeg_quality);
    });
    Hull hull;
    std::vector<BitMask> masks;
    EXPECT_TRUE(SegmentViewsSparse(seg_ptrs, images, &masks).ok());
    EXPECT_TRUE(carver.Carve(masks, &hull).ok());
    LabeledFrame out;
    EXPECT_TRUE(labeler.Label(hull, f, static_cast<int64_t>(f * 1e6 / scene->fps), &out).ok());
    scorer.AddFrame(hull, studio.Voxels(truth), out.voxel_track);
    for (const LabelEvent& e : out.events) {
      run.enters += e.kind == LabelEvent::kEnter;
      run.leaves += e.kind == LabelEvent::kLeave;
      run.contact_starts += e.kind == LabelEvent::kContactStart;
    }
  }
  run.score = scorer.Finish();
  std::printf("%s: %s, closest pelvis distance %.2f m, events: %d enter, %d leave, %d contact\n",
              file.c_str(), run.score.ToJson().dump().c_str(), run.min_pelvis_distance_m,
              run.enters, run.leaves, run.contact_starts);
  return run;
}

void ExpectTargets(const SceneRun& r, const char* scene) {
  const LabelScore& s = r.score;
  EXPECT_EQ(s.id_switches, 0) << scene;
  EXPECT_GE(s.accuracy, 0.98) << scene;
  if (s.contact_frames > 0) {
    EXPECT_GE(s.contact_accuracy, 0.95) << scene;
  }
  for (size_t p = 0; p < s.birth_delay.size(); ++p) {
    EXPECT_GE(s.birth_delay[p], 0) << scene << ": person " << p + 1 << " never got an id";
    EXPECT_LE(s.birth_delay[p], 3) << scene << ": person " << p + 1;
  }
  EXPECT_LE(s.longest_phantom_frames, 3) << scene;
}

TEST(LabelAccuracy, TwoPeoplePassShoulderToShoulder) {
  const SceneRun r = RunScene("label_cross_two.yaml");
  EXPECT_GT(r.score.contact_frames, 5) << "the scene must bring the two into contact";
  EXPECT_GE(r.contact_starts, 1);
  ExpectTargets(r, "cross_two");
}

TEST(LabelAccuracy, FourPeopleCross) {
  const SceneRun r = RunScene("label_cross_four.yaml");
  EXPECT_GT(r.score.contact_frames, 5);
  ExpectTargets(r, "cross_four");
}

TEST(LabelAccuracy, PeopleEnterAndLeave) {
  const SceneRun r = RunScene("label_enter_leave.yaml");
  ExpectTargets(r, "enter_leave");
  EXPECT_EQ(r.enters, 3);
  EXPECT_EQ(r.leaves, 2) << "the one who walks out and the one who vanishes";
}

TEST(LabelAccuracy, WalkingPastASeatedPerson) {
  const SceneRun r = RunScene("label_walk_past_seated.yaml");
  ExpectTargets(r, "walk_past_seated");
}

TEST(LabelAccuracy, PerfumeThreeDancers) {
  const SceneRun r = RunScene("label_perfume.yaml");
  ExpectTargets(r, "perfume");
}

}  // namespace
}  // namespace voxcap
