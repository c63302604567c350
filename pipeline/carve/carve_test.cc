#include "pipeline/carve/carver.h"

#include <gtest/gtest.h>

#include "pipeline/codec/codec.h"
#include "pipeline/segment/morphology.h"
#include "pipeline/segment/segmenter.h"
#include "io/files.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

std::string Scene(int cameras, int width, int height, double voxel) {
  return "name: carve_test\nseed: 4\nfps: 30\nframes: 30\nbackground_frames: 15\n"
         "rig:\n  ring: {cameras: " + std::to_string(cameras) + ", radius_m: 4.2, height_m: 2.6, "
         "target: [0, 0, 0.9], width: " + std::to_string(width) + ", height: " +
         std::to_string(height) + ", hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0]}\n"
         "volume: {min_corner: [-2, -2, 0], voxel_size_m: " + std::to_string(voxel) +
         ", max_corner: [2, 2, 2.1]}\n"
         "people:\n"
         "  - {bvh: mocap/cmu/131_01.bvh, position: [-0.8, -0.2], time_offset_s: 1.0, height_m: 1.78,\n"
         "     clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}}\n"
         "  - {bvh: mocap/cmu/002_01.bvh, position: [0.9, 0.5], heading_deg: 200, height_m: 1.66,\n"
         "     build: slim, clothing: {shirt: [0.2, 0.6, 0.3], pants: [0.55, 0.5, 0.4]}}\n"
         "lighting: {drift: 0.25, period_s: 2.0}\nshadows: {strength: 0.45}\nnoise_sigma: 3\n"
         "jpeg_quality: 85\n";
}

std::unique_ptr<Studio> MakeStudio(int cameras, int width, int height, double voxel) {
  StatusOr<SceneSpec> scene = ParseScene(Scene(cameras, width, height, voxel), "carve.yaml", ".");
  EXPECT_TRUE(scene.ok()) << scene.status().ToString();
  StatusOr<std::unique_ptr<Studio>> s = Studio::Create(*scene);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return std::move(*s);
}

std::vector<BitMask> TruthMasks(const Studio& s, const FrameTruth& t) {
  std::vector<BitMask> masks;
  for (int v = 0; v < s.num_views(); ++v) {
    cv::Mat img, ids;
    s.RenderView(t, v, &img, &ids);
    masks.push_back(BitMask::FromMat(ids));
  }
  return masks;
}

TEST(Carve, TableCarvingEqualsTheNaiveLoop) {
  auto studio = MakeStudio(4, 320, 240, 0.04);
  StatusOr<ProjectionTable> table = ProjectionTable::Build(studio->rig(), studio->volume());
  ASSERT_TRUE(table.ok()) << table.status().ToString();
  for (int f : {0, 17}) {
    const std::vector<BitMask> masks = TruthMasks(*studio, studio->Truth(f));
    for (int m : {0, 1}) {
      CarveOptions opt;
      opt.max_background_votes = m;
      Hull naive, fast, flat;
      ASSERT_TRUE(CarveNaive(studio->rig(), studio->volume(), masks, opt, &naive).ok());
      ASSERT_TRUE(Carver(&*table, opt).Carve(masks, &fast).ok());
      opt.coarse_to_fine = false;
      ASSERT_TRUE(Carver(&*table, opt).Carve(masks, &flat).ok());
      EXPECT_EQ(fast.voxels, naive.voxels) << "coarse-to-fine must not change the hull, m=" << m;
      EXPECT_EQ(flat.voxels, naive.voxels);
      EXPECT_GT(naive.voxels.size(), 1000u);
      EXPECT_LT(fast.surface.size(), fast.voxels.size());
      EXPECT_GT(fast.surface.size(), fast.voxels.size() / 5);
    }
  }
}

// Recall (truth voxels kept) and precision of the hull carved from the
// studio's exact masks, for 4, 6 and 8 cameras.
TEST(Carve, HullFromExactMasksKeepsEveryBodyVoxel) {
  for (int cams : {4, 6, 8}) {
    auto studio = MakeStudio(cams, 640, 480, 0.03);
    StatusOr<ProjectionTable> table = ProjectionTable::Build(studio->rig(), studio->volume());
    ASSERT_TRUE(table.ok());
    int64_t kept = 0, truth_total = 0, hull_total = 0;
    for (int f = 0; f < 30; f += 6) {
      const FrameTruth t = studio->Truth(f);
      Hull hull;
      ASSERT_TRUE(Carver(&*table, {}).Carve(TruthMasks(*studio, t), &hull).ok());
      const VoxelTruth vt = studio->Voxels(t);
      for (const auto& list : vt.per_person) {
        for (uint32_t v : list) kept += hull.Get(v);
        truth_total += static_cast<int64_t>(list.size());
      }
      hull_total += static_cast<int64_t>(hull.voxels.size());
    }
    const double recall = static_cast<double>(kept) / truth_total;
    const double precision = static_cast<double>(kept) / hull_total;
    std::printf("%d cameras, exact masks: hull recall %.4f precision %.4f (table %.0f MB, built in %.0f ms)\n",
                cams, recall, precision, table->MemoryBytes() / 1e6, table->build_ms());
    EXPECT_GE(recall, 0.995) << cams << " cameras";
    EXPECT_GT(precision, 0.3);
  }
}

TEST(Carve, OneMissedSilhouetteIsToleratedWithKOfN) {
  auto studio = MakeStudio(6, 320, 240, 0.04);
  StatusOr<ProjectionTable> table = ProjectionTable::Build(studio->rig(), studio->volume());
  ASSERT_TRUE(table.ok());
  const FrameTruth t = studio->Truth(5);
  std::vector<BitMask> masks = TruthMasks(*studio, t);
  Hull all;
  ASSERT_TRUE(Carver(&*table, {}).Carve(masks, &all).ok());
  masks[2] = BitMask(masks[2].width(), masks[2].height());  // camera 2 saw nobody
  Hull strict, tolerant;
  ASSERT_TRUE(Carver(&*table, {}).Carve(masks, &strict).ok());
  CarveOptions k_of_n;
  k_of_n.max_background_votes = 1;
  ASSERT_TRUE(Carver(&*table, k_of_n).Carve(masks, &tolerant).ok());
  EXPECT_LT(strict.voxels.size(), all.voxels.size() / 10) << "m = 0: one empty view carves people away";
  int64_t kept = 0;
  for (uint32_t v : all.voxels) kept += tolerant.Get(v);
  EXPECT_EQ(kept, static_cast<int64_t>(all.voxels.size())) << "m = 1 keeps every voxel";
}

// Cross-view abstention: one camera loses a person's forearm and hand (a
// skin-coloured hand against a floor of its colour does this); the other
// seven still see them. The strict hull carves them away; with abstention
// that camera abstains over them and the forearm comes back, without the
// hull growing elsewhere.
TEST(Carve, ACameraThatLostALimbAbstainsThere) {
  auto studio = MakeStudio(8, 320, 240, 0.04);
  StatusOr<ProjectionTable> table = ProjectionTable::Build(studio->rig(), studio->volume());
  ASSERT_TRUE(table.ok());
  const Volume& vol = studio->volume();
  int frames = 0;  // in which the limb came back
  for (int f : {4, 12, 20, 28}) {
    const FrameTruth t = studio->Truth(f);
    ASSERT_FALSE(t.people.empty());
    const PersonTruth& person = t.people[0];
    const VoxelTruth vt = studio->Voxels(t);
    // The limb: the person's true voxels within 0.15 m of the forearm's
    // far half (wrist to hand tip).
    const Eigen::Vector3d a = person.points[kRWrist], b = person.points[kRHandTip];
    std::vector<uint32_t> limb;
    for (uint32_t v : vt.per_person[0]) {
      const Eigen::Vector3d p = vol.Center(vol.Coord(v));
      const double u = std::clamp((p - a).dot(b - a) / std::max(1e-9, (b - a).squaredNorm()), 0.0, 1.0);
      if ((p - (a + u * (b - a))).norm() < 0.15) limb.push_back(v);
    }
    ASSERT_GT(limb.size(), 10u);
    std::vector<BitMask> masks = TruthMasks(*studio, t);
    Hull all;
    ASSERT_TRUE(Carver(&*table, {}).Carve(masks, &all).ok());
    // The camera that sees most of the limb loses it: its pixels (and a
    // pixel around) go to background in that view.
    int cam = -1;
    size_t best = 0;
    for (int c = 0; c < table->num_cameras(); ++c) {
      size_t n = 0;
      for (uint32_t v : limb) {
        const Eigen::Vector3i q = vol.Coord(v);
        n += table->entries(c)[table->Slot(q.x(), q.y(), q.z())] != ProjectionTable::kOutside;
      }
      if (n > best) best = n, cam = c;
    }
    ASSERT_GE(cam, 0);
    BitMask lost(masks[cam].width(), masks[cam].height()), grown;
    for (uint32_t v : limb) {
      const Eigen::Vector3i q = vol.Coord(v);
      const uint32_t e = table->entries(cam)[table->Slot(q.x(), q.y(), q.z())];
      if (e != ProjectionTable::kOutside) lost.Row(0)[e >> 6] |= uint64_t{1} << (e & 63);
    }
    for (int k = 0; k < 3; ++k) Dilate3x3(lost, &grown), std::swap(lost, grown);
    for (int y = 0; y < lost.height(); ++y) {
      for (int k = 0; k < lost.words_per_row(); ++k) masks[cam].Row(y)[k] &= ~lost.Row(y)[k];
    }
    Hull strict, abstained;
    ASSERT_TRUE(Carver(&*table, {}).Carve(masks, &strict).ok());
    CarveOptions opt;
    opt.abstain.enabled = true;
    int64_t admitted = 0;
    ASSERT_TRUE(Carver(&*table, opt).Carve(masks, &abstained, &admitted).ok());
    int64_t strict_kept = 0, kept = 0, in_all = 0;
    for (uint32_t v : limb) strict_kept += strict.Get(v), kept += abstained.Get(v), in_all += all.Get(v);
    int64_t outside_all = 0;
    for (uint32_t v : abstained.voxels) outside_all += !all.Get(v);
    std::printf("frame %d, camera %d loses %zu limb voxels: strict hull keeps %lld, abstention %lld (of %lld the "
                "whole masks keep); %lld admitted, %lld outside the whole masks' hull\n",
                f, cam, limb.size(), static_cast<long long>(strict_kept), static_cast<long long>(kept),
                static_cast<long long>(in_all), static_cast<long long>(admitted),
                static_cast<long long>(outside_all));
    ASSERT_LE(strict_kept, in_all / 2) << "the lost pixels must take the limb from the strict hull";
    // A hand held against the body in the other views is explained by the
    // body there: nothing says it is missing, and it stays lost (docs/carving.md).
    frames += kept >= in_all * 8 / 10;
    // What it admits beyond the whole masks' hull (phantom): a tenth at most.
    EXPECT_LE(outside_all * 10, std::max<int64_t>(admitted, 10)) << "frame " << f;
    // The strict hull is the same where nobody lost anything.
    int64_t lost_elsewhere = 0;
    for (uint32_t v : strict.voxels) lost_elsewhere += !abstained.Get(v);
    EXPECT_EQ(lost_elsewhere, 0);
    // A hull over max_hull_voxels (a flooded frame) abstains nowhere.
    if (admitted > 0) {
      CarveOptions capped = opt;
      capped.abstain.max_hull_voxels = static_cast<int64_t>(strict.voxels.size()) - 1;
      Hull h;
      int64_t n = -1;
      ASSERT_TRUE(Carver(&*table, capped).Carve(masks, &h, &n).ok());
      EXPECT_EQ(n, 0);
      EXPECT_EQ(h.voxels, strict.voxels);
    }
  }
  EXPECT_GE(frames, 3) << "the limb must come back in 3 of the 4 frames";
}

TEST(Carve, AbstentionOptionsAreChecked) {
  CarveOptions bad;
  bad.abstain.min_needed_share = 2;
  EXPECT_FALSE(bad.Check().ok());
  bad = {};
  bad.abstain.min_unexplained_views = 9;
  EXPECT_FALSE(bad.Check().ok());
  bad = {};
  bad.abstain.max_hull_voxels = 0;
  EXPECT_FALSE(bad.Check().ok());
  bad = {};
  bad.abstain.enabled = true;
  bad.max_background_votes = 1;  // k-of-n already tolerates the camera
  EXPECT_FALSE(bad.Check().ok());
}

TEST(Carve, CamerasThatDoNotSeeAVoxelAbstain) {
  // A volume reaching far outside every camera's view: those voxels have no
  // votes and stay empty, even with all-foreground masks.
  auto studio = MakeStudio(4, 160, 120, 0.1);
  Volume wide = studio->volume();
  wide.min_corner = {-8, -8, 0};
  wide.dims = {160, 160, 20};
  StatusOr<ProjectionTable> table = ProjectionTable::Build(studio->rig(), wide);
  ASSERT_TRUE(table.ok());
  std::vector<BitMask> full;
  for (int v = 0; v < 4; ++v) {
    cv::Mat ones(120, 160, CV_8UC1, cv::Scalar(255));
    full.push_back(BitMask::FromMat(ones));
  }
  Hull hull;
  ASSERT_TRUE(Carver(&*table, {}).Carve(full, &hull).ok());
  EXPECT_FALSE(hull.Get(wide.Index(0, 0, 0)));        // (-8, -8): behind or outside every view
  EXPECT_TRUE(hull.Get(wide.Index(80, 80, 5)));       // the centre of the room
  CarveOptions one;
  one.min_views = 1;
  Hull loose;
  ASSERT_TRUE(Carver(&*table, one).Carve(full, &loose).ok());
  EXPECT_GE(loose.voxels.size(), hull.voxels.size());
}

TEST(Carve, BadInputIsAnError) {
  auto studio = MakeStudio(4, 160, 120, 0.1);
  StatusOr<ProjectionTable> table = ProjectionTable::Build(studio->rig(), studio->volume());
  ASSERT_TRUE(table.ok());
  Hull hull;
  std::vector<BitMask> three(3, BitMask(160, 120));
  EXPECT_EQ(Carver(&*table, {}).Carve(three, &hull).code(), StatusCode::kInvalidArgument);
  std::vector<BitMask> wrong(4, BitMask(161, 120));
  const Status s = Carver(&*table, {}).Carve(wrong, &hull);
  EXPECT_NE(s.message().find("161x120"), std::string::npos) << s.ToString();
  CarveOptions bad;
  bad.min_views = 0;
  EXPECT_FALSE(Carver(&*table, bad).Carve(std::vector<BitMask>(4, BitMask(160, 120)), &hull).ok());
}

}  // namespace
}  // namespace voxcap

namespace voxcap {
namespace {

// The accuracy check: hulls from our own segmentation of the studio
// images (drift, shadows, noise, JPEG 85), for 4, 6 and 8 cameras.
TEST(Carve, HullFromSegmentedImagesKeepsTheBody) {
  for (int cams : {4, 6, 8}) {
    auto studio = MakeStudio(cams, 640, 480, 0.03);
    StatusOr<ProjectionTable> table = ProjectionTable::Build(studio->rig(), studio->volume());
    ASSERT_TRUE(table.ok());
    std::vector<std::unique_ptr<Segmenter>> segs;
    auto through_jpeg = [](const cv::Mat& img) { return *JpegRoundTrip(img, 85); };
    for (int v = 0; v < cams; ++v) {
      std::vector<cv::Mat> bgs;
      for (int k = 0; k < studio->scene().num_background_frames; ++k) {
        cv::Mat img;
        studio->RenderBackground(k, v, &img);
        bgs.push_back(through_jpeg(img));
      }
      auto s = ColourDistortionSegmenter::FromEmptyFrames(bgs, {});
      ASSERT_TRUE(s.ok());
      segs.push_back(std::move(*s));
    }
    int64_t kept = 0, truth_total = 0, hull_total = 0, sparse_kept = 0, sparse_total = 0;
    std::vector<ColourDistortionSegmenter*> sparse;
    for (auto& s : segs) sparse.push_back(static_cast<ColourDistortionSegmenter*>(s.get()));
    for (int f = 0; f < 30; f += 3) {
      const FrameTruth t = studio->Truth(f);
      std::vector<BitMask> masks(cams);
      std::vector<cv::Mat> images(cams);
      for (int v = 0; v < cams; ++v) {
        cv::Mat img;
        studio->RenderView(t, v, &img, nullptr);
        images[v] = through_jpeg(img);
        ASSERT_TRUE(segs[v]->Segment(images[v], &masks[v], nullptr).ok());
      }
      Hull hull, sparse_hull;
      ASSERT_TRUE(Carver(&*table, {}).Carve(masks, &hull).ok());
      std::vector<BitMask> sparse_masks;
      ASSERT_TRUE(SegmentViewsSparse(sparse, images, &sparse_masks).ok());
      ASSERT_TRUE(Carver(&*table, {}).Carve(sparse_masks, &sparse_hull).ok());
      const VoxelTruth vt = studio->Voxels(t);
      for (const auto& list : vt.per_person) {
        for (uint32_t v : list) kept += hull.Get(v), sparse_kept += sparse_hull.Get(v);
        truth_total += static_cast<int64_t>(list.size());
      }
      hull_total += static_cast<int64_t>(hull.voxels.size());
      sparse_total += static_cast<int64_t>(sparse_hull.voxels.size());
    }
    const double recall = static_cast<double>(kept) / truth_total;
    const double precision = static_cast<double>(kept) / hull_total;
    const double sparse_recall = static_cast<double>(sparse_kept) / truth_total;
    std::printf("%d cameras, segmented images: hull recall %.4f precision %.4f; sparse segmentation "
                "recall %.4f precision %.4f\n", cams, recall, precision, sparse_recall,
                static_cast<double>(sparse_kept) / sparse_total);
    EXPECT_GE(recall, 0.995) << cams << " cameras";
    EXPECT_GE(sparse_recall, 0.995) << cams << " cameras, sparse";
  }
}

}  // namespace
}  // namespace voxcap
