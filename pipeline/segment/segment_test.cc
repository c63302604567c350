#include "pipeline/segment/segmenter.h"

#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "io/files.h"
#include "pipeline/codec/codec.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

TEST(BitMask, RoundTripsAndCounts) {
  cv::Mat m(37, 130, CV_8UC1, cv::Scalar(0));
  std::mt19937 rng(1);
  int set = 0;
  for (int i = 0; i < 500; ++i) {
    const int x = rng() % m.cols, y = rng() % m.rows;
    set += m.at<uint8_t>(y, x) == 0;
    m.at<uint8_t>(y, x) = 255;
  }
  const BitMask b = BitMask::FromMat(m);
  EXPECT_EQ(b.Count(), set);
  EXPECT_EQ(cv::countNonZero(b.ToMat() != m), 0);
  EXPECT_EQ(b.words_per_row(), 3);
}

// Random 0/255 mask with about 1 pixel in `one_in` set.
cv::Mat RandomMask(std::mt19937& rng, int rows, int cols, int one_in) {
  cv::Mat m(rows, cols, CV_8UC1);
  for (int y = 0; y < rows; ++y)
    for (int x = 0; x < cols; ++x) m.at<uint8_t>(y, x) = (rng() % one_in == 0) ? 255 : 0;
  return m;
}

// Set pixels in the 3x3 neighbourhood of (x, y), outside the image counting 0.
int CountNeighbourhood(const cv::Mat& m, int x, int y, bool with_centre) {
  int n = 0;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const int yy = y + dy, xx = x + dx;
      if ((dx || dy || with_centre) && yy >= 0 && yy < m.rows && xx >= 0 && xx < m.cols) {
        n += m.at<uint8_t>(yy, xx) != 0;
      }
    }
  return n;
}

TEST(BitMask, MajorityFilterMatchesBruteForce) {
  std::mt19937 rng(2);
  for (int w : {63, 64, 65, 200}) {
    const cv::Mat m = RandomMask(rng, 23, w, 3);
    BitMask out;
    MajorityFilter3x3(BitMask::FromMat(m), &out);
    for (int y = 0; y < m.rows; ++y) {
      for (int x = 0; x < m.cols; ++x) {
        ASSERT_EQ(out.Get(x, y), CountNeighbourhood(m, x, y, true) >= 5) << w << " " << x << "," << y;
      }
    }
    EXPECT_LE(out.Count(), out.width() * out.height());
  }
}

// A studio scene with the issue's conditions: +-25 % lighting drift, floor
// shadows, sensor noise 3 grey levels, JPEG quality 85.
const char* kScene = R"(
name: segment_accuracy
seed: 11
fps: 30
frames: 150
background_frames: 20
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2, -2, 0], voxel_size_m: 0.03, dims: [134, 134, 70]}
people:
  - bvh: mocap/cmu/131_01.bvh
    position: [-1.0, -0.3]
    heading_deg: 10
    time_offset_s: 1.0
    height_m: 1.78
    clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}
  - bvh: mocap/cmu/002_01.bvh
    position: [1.0, 0.5]
    heading_deg: 200
    height_m: 1.66
    build: slim
    clothing: {shirt: [0.2, 0.6, 0.3], pants: [0.55, 0.5, 0.4], long_sleeves: true}
lighting: {drift: 0.25, period_s: 2.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
)";

cv::Mat ThroughJpeg(const cv::Mat& bgr, int quality) {
  StatusOr<cv::Mat> out = JpegRoundTrip(bgr, quality);
  EXPECT_TRUE(out.ok()) << out.status().ToString();
  return out.ok() ? *out : cv::Mat();
}

struct Score {
  int64_t tp = 0, fp = 0, fn = 0, shadow = 0, shadow_bg = 0;
  double F1() const { return 2.0 * tp / std::max<int64_t>(1, 2 * tp + fp + fn); }
  double ShadowBg() const { return static_cast<double>(shadow_bg) / std::max<int64_t>(1, shadow); }
};

class SegmentAccuracy : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    StatusOr<SceneSpec> scene = ParseScene(kScene, "segment_accuracy.yaml", ".");
    ASSERT_TRUE(scene.ok()) << scene.status().ToString();
    StatusOr<std::unique_ptr<Studio>> s = Studio::Create(*scene);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    studio_ = std::move(*s).release();
  }
  static void TearDownTestSuite() { delete studio_; }

  std::vector<cv::Mat> Backgrounds(int view) {
    std::vector<cv::Mat> out;
    for (int k = 0; k < studio_->scene().num_background_frames; ++k) {
      cv::Mat img;
      studio_->RenderBackground(k, view, &img);
      out.push_back(ThroughJpeg(img, 85));
    }
    return out;
  }

  // Scores `seg` on frames [first, last) of one view against the truth masks;
  // shadow pixels are those the people darken by > 10 % outside every mask.
  Score Run(Segmenter* seg, int view, int first, int last, float global_gain = 1.0f) {
    Score sc;
    for (int f = first; f < last; ++f) {
      const FrameTruth t = studio_->Truth(f);
      cv::Mat img, ids, empty_img, empty_ids;
      studio_->RenderView(t, view, &img, &ids);
      FrameTruth empty = t;
      empty.people.clear();
      empty.shadow.reset();
      studio_->RenderView(empty, view, &empty_img, &empty_ids);
      if (global_gain != 1.0f) img.convertTo(img, CV_8UC3, global_gain);
      BitMask mask;
      EXPECT_TRUE(seg->Segment(ThroughJpeg(img, 85), &mask, nullptr).ok());
      for (int y = 0; y < img.rows; ++y) {
        for (int x = 0; x < img.cols; ++x) {
          const bool truth = ids.at<uint8_t>(y, x) != 0, got = mask.Get(x, y);
          sc.tp += truth && got;
          sc.fp += !truth && got;
          sc.fn += truth && !got;
          if (!truth) {
            const cv::Vec3b a = img.at<cv::Vec3b>(y, x), b = empty_img.at<cv::Vec3b>(y, x);
            const int la = a[0] + a[1] + a[2], lb = b[0] + b[1] + b[2];
            if (global_gain == 1.0f && lb > 60 && la < 0.9 * lb) {
              ++sc.shadow;
              sc.shadow_bg += !got;
            }
          }
        }
      }
    }
    return sc;
  }

  static Studio* studio_;
};
Studio* SegmentAccuracy::studio_ = nullptr;

TEST_F(SegmentAccuracy, ColourDistortionMeetsF1AndShadowTargetsInEveryView) {
  for (int v = 0; v < studio_->num_views(); ++v) {
    auto seg = ColourDistortionSegmenter::FromEmptyFrames(Backgrounds(v), {});
    ASSERT_TRUE(seg.ok()) << seg.status().ToString();
    const Score ours = Run(seg->get(), v, 0, 40);
    auto mog = Mog2Segmenter::Create(Backgrounds(v), {});
    ASSERT_TRUE(mog.ok());
    const Score base = Run(mog->get(), v, 0, 40);
    std::printf("view %d: tp %lld fp %lld fn %lld\n", v, (long long)ours.tp, (long long)ours.fp, (long long)ours.fn);
    std::printf("view %d: F1 %.4f (MOG2 %.4f), shadow pixels as background %.4f (MOG2 %.4f), %lld shadow px\n",
                v, ours.F1(), base.F1(), ours.ShadowBg(), base.ShadowBg(),
                static_cast<long long>(ours.shadow));
    EXPECT_GE(ours.F1(), 0.97) << "view " << v;
    EXPECT_GE(ours.ShadowBg(), 0.95) << "view " << v;
    EXPECT_GT(ours.shadow, 1000);
  }
}

TEST_F(SegmentAccuracy, SuddenLightingChangeIsCompensated) {
  // The lights drop to 30 % between two frames: below the darkest shadow the
  // model accepts, so without gain compensation the whole view floods.
  auto seg = ColourDistortionSegmenter::FromEmptyFrames(Backgrounds(2), {});
  ASSERT_TRUE(seg.ok());
  Run(seg->get(), 2, 12, 13);
  const float before = (*seg)->last_gain();
  const Score dim = Run(seg->get(), 2, 13, 17, 0.3f);
  std::printf("after a drop to 30 %%: gain %.3f -> %.3f, F1 %.4f\n", before, (*seg)->last_gain(),
              dim.F1());
  EXPECT_NEAR((*seg)->last_gain() / before, 0.3 * studio_->Gain(16 / 30.0) / studio_->Gain(12 / 30.0),
              0.03);
  EXPECT_GE(dim.F1(), 0.9);
  SegmentOptions off;
  off.compensate_gain = false;
  auto raw = ColourDistortionSegmenter::FromEmptyFrames(Backgrounds(2), off);
  ASSERT_TRUE(raw.ok());
  EXPECT_LT(Run(raw->get(), 2, 13, 17, 0.3f).F1(), 0.5) << "without compensation the view floods";
}

TEST_F(SegmentAccuracy, BackgroundFromABusyClip) {
  // No empty frames: 30 frames spread over 4 s of the walk, people moving through.
  std::vector<cv::Mat> clip;
  for (int f = 0; f < 120; f += 4) {
    cv::Mat img;
    studio_->RenderView(studio_->Truth(f), 5, &img, nullptr);
    clip.push_back(ThroughJpeg(img, 85));
  }
  auto seg = ColourDistortionSegmenter::FromBusyClip(clip, {});
  ASSERT_TRUE(seg.ok()) << seg.status().ToString();
  const Score s = Run(seg->get(), 5, 0, 40);
  std::printf("busy-clip background: F1 %.4f\n", s.F1());
  EXPECT_GE(s.F1(), 0.8);
}

// The AVX2 kernels (the fast path) and the scalar rule (the path that also
// reports classes) must agree bit for bit, and SegmentSparse must match the
// full classification wherever people are.
TEST_F(SegmentAccuracy, FastScalarAndSparsePathsAgree) {
  SegmentOptions frozen;
  frozen.learning_rate = 0;  // the same model for every call
  auto seg = ColourDistortionSegmenter::FromEmptyFrames(Backgrounds(3), frozen);
  ASSERT_TRUE(seg.ok());
  for (int f : {0, 11, 23, 37}) {
    cv::Mat img;
    studio_->RenderView(studio_->Truth(f), 3, &img, nullptr);
    img = ThroughJpeg(img, 85);
    BitMask fast, slow, sparse;
    cv::Mat classes;
    ASSERT_TRUE((*seg)->Segment(img, &fast, nullptr).ok());
    ASSERT_TRUE((*seg)->Segment(img, &slow, &classes).ok());
    ASSERT_TRUE((*seg)->SegmentSparse(img, &sparse).ok());
    EXPECT_EQ(cv::countNonZero(fast.ToMat() != slow.ToMat()), 0) << "frame " << f;
    const int missing = cv::countNonZero(fast.ToMat() & ~sparse.ToMat());
    const int extra = cv::countNonZero(sparse.ToMat() & ~fast.ToMat());
    std::printf("frame %d: %lld foreground px, sparse misses %d, adds %d\n", f,
                static_cast<long long>(fast.Count()), missing, extra);
    EXPECT_LE(missing, 0.002 * fast.Count()) << "frame " << f;
    EXPECT_LE(extra, 0.001 * fast.Count()) << "frame " << f;
  }
  // Odd sizes exercise the kernels' scalar tails: a flat model, a noisy image.
  for (const cv::Size size : {cv::Size(61, 37), cv::Size(8, 9), cv::Size(130, 3)}) {
    std::vector<cv::Mat> bgs;
    std::mt19937 rng(size.width);
    for (int k = 0; k < 4; ++k) {
      cv::Mat b(size, CV_8UC3);
      cv::randn(b, cv::Scalar(90, 110, 130), cv::Scalar(3, 3, 3));
      bgs.push_back(b);
    }
    auto small = ColourDistortionSegmenter::FromEmptyFrames(bgs, frozen);
    ASSERT_TRUE(small.ok());
    cv::Mat img(size, CV_8UC3);
    cv::randn(img, cv::Scalar(90, 110, 130), cv::Scalar(40, 40, 40));
    BitMask fast, slow, sparse;
    cv::Mat classes;
    ASSERT_TRUE((*small)->Segment(img, &fast, nullptr).ok());
    ASSERT_TRUE((*small)->Segment(img, &slow, &classes).ok());
    ASSERT_TRUE((*small)->SegmentSparse(img, &sparse).ok());
    EXPECT_EQ(cv::countNonZero(fast.ToMat() != slow.ToMat()), 0) << size;
    EXPECT_GT(fast.Count(), 0) << size;
  }
}

TEST(Segment, BadInputIsAnError) {
  std::vector<cv::Mat> frames(3, cv::Mat(48, 64, CV_8UC3, cv::Scalar(100, 120, 140)));
  auto seg = ColourDistortionSegmenter::FromEmptyFrames(frames, {});
  ASSERT_TRUE(seg.ok());
  BitMask mask;
  EXPECT_EQ((*seg)->Segment(cv::Mat(48, 65, CV_8UC3), &mask, nullptr).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ((*seg)->Segment(cv::Mat(48, 64, CV_8UC1), &mask, nullptr).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ((*seg)->SegmentSparse(cv::Mat(47, 64, CV_8UC3), &mask).code(),
            StatusCode::kInvalidArgument);
  EXPECT_FALSE(ColourDistortionSegmenter::FromEmptyFrames({}, {}).ok());
  frames.push_back(cv::Mat(10, 10, CV_8UC3));
  EXPECT_NE(ColourDistortionSegmenter::FromEmptyFrames(frames, {}).status().message().find("frame 3"),
            std::string::npos);
  SegmentOptions bad;
  bad.chroma_threshold = -1;
  EXPECT_FALSE(ColourDistortionSegmenter::FromEmptyFrames({frames[0]}, bad).ok());
  EXPECT_FALSE(ColourDistortionSegmenter::FromBusyClip({frames[0]}, {}).ok());
  // A flat grey model: a red square is foreground, the same grey darker is shadow.
  cv::Mat img(48, 64, CV_8UC3, cv::Scalar(100, 120, 140));
  img(cv::Rect(10, 10, 12, 12)).setTo(cv::Scalar(20, 30, 200));
  img(cv::Rect(40, 10, 12, 12)).setTo(cv::Scalar(70, 84, 98));
  cv::Mat classes;
  ASSERT_TRUE((*seg)->Segment(img, &mask, &classes).ok());
  EXPECT_EQ(classes.at<uint8_t>(15, 15), kClassForeground);
  EXPECT_EQ(classes.at<uint8_t>(15, 45), kClassShadow);
  EXPECT_TRUE(mask.Get(15, 15));
  EXPECT_FALSE(mask.Get(45, 15));
}

// `img` segmented by a model of `empty` under `o` (the background frozen,
// so both calls see the same model), by the full path (with `classes`, if
// given) and by the sparse one.
void SegmentBothPaths(const std::vector<cv::Mat>& empty, SegmentOptions o, const cv::Mat& img, BitMask* full,
                      BitMask* sparse, cv::Mat* classes) {
  o.learning_rate = 0;
  auto seg = ColourDistortionSegmenter::FromEmptyFrames(empty, o);
  ASSERT_TRUE(seg.ok()) << seg.status().ToString();
  ASSERT_TRUE((*seg)->Segment(img, full, classes).ok());
  ASSERT_TRUE((*seg)->SegmentSparse(img, sparse).ok());
}

// The texture cue: over a textured floor a shadow keeps the texture (read as
// shadow, background in the mask), a plain body of the same darkness replaces
// it (foreground); on a floor without texture the cue abstains.
TEST(Segment, TextureCueTellsABodyFromAShadowOnATexturedFloor) {
  std::mt19937 rng(11);
  std::normal_distribution<float> noise(0.0f, 2.0f);
  auto floor_at = [](int x, int y) {  // grey tiles with a mottle, 60..140
    return 100.0f + 25.0f * std::sin(x * 0.9f) * std::cos(y * 0.7f) + ((x / 16 + y / 16) % 2 ? 15.0f : -15.0f);
  };
  auto render = [&](bool textured, cv::Mat* out) {
    out->create(64, 96, CV_8UC3);
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 96; ++x) {
        const float g = textured ? floor_at(x, y) : 100.0f;
        out->at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(g + noise(rng)),
                                             cv::saturate_cast<uint8_t>(g + noise(rng)),
                                             cv::saturate_cast<uint8_t>(g + noise(rng)));
      }
  };
  for (bool textured : {true, false}) {
    std::vector<cv::Mat> empty(12);
    for (cv::Mat& f : empty) render(textured, &f);
    cv::Mat img;
    render(textured, &img);
    // A shadow (x 8..39: the floor at 60 %) and a plain grey body (x 56..87).
    for (int y = 16; y < 48; ++y)
      for (int x = 8; x < 88; ++x) {
        if (x >= 40 && x < 56) continue;
        cv::Vec3b& p = img.at<cv::Vec3b>(y, x);
        const float g = x < 40 ? 0.6f * (textured ? floor_at(x, y) : 100.0f) : 62.0f;
        p = cv::Vec3b(cv::saturate_cast<uint8_t>(g + noise(rng)), cv::saturate_cast<uint8_t>(g + noise(rng)),
                      cv::saturate_cast<uint8_t>(g + noise(rng)));
      }
    for (bool cue : {false, true}) {
      SegmentOptions o;
      o.texture_cue = cue;
      BitMask mask, sparse;
      ASSERT_NO_FATAL_FAILURE(SegmentBothPaths(empty, o, img, &mask, &sparse, nullptr));
      int shadow_fg = 0, body_fg = 0, sparse_body = 0;
      for (int y = 20; y < 44; ++y)
        for (int x = 12; x < 84; ++x) {
          if (x < 36) shadow_fg += mask.Get(x, y);
          if (x >= 60) body_fg += mask.Get(x, y), sparse_body += sparse.Get(x, y);
        }
      const int area = 24 * 24;
      SCOPED_TRACE(std::string(textured ? "textured" : "plain") + (cue ? ", cue on" : ", cue off"));
      EXPECT_LT(shadow_fg, area / 20);  // the shadow stays background
      if (cue && textured) {
        EXPECT_GT(body_fg, area * 9 / 10);
        EXPECT_GT(sparse_body, area * 9 / 10);  // the pipeline's path too
      } else {
        EXPECT_LT(body_fg, area / 4);  // colour alone: most of the body reads as shadow
      }
    }
  }
}

// A pale wall under a 25 % brighter light: green and blue clip at 255 while
// red still scales, which reads as a change of colour unless clipping is
// known. A dark body in front of the same wall is still foreground.
TEST(Segment, ClippedChannelsAreNotAChangeOfColour) {
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.0f, 1.5f);
  auto wall = [&](float gain, cv::Mat* out) {
    out->create(32, 64, CV_8UC3);
    for (int y = 0; y < 32; ++y)
      for (int x = 0; x < 64; ++x) {
        // B, G, R: a pale cyan wall above, a grey floor (which sets the gain) below.
        const float wall_bgr[3] = {235, 240, 150}, floor_bgr[3] = {100, 105, 110};
        const float* base = y < 16 ? wall_bgr : floor_bgr;
        cv::Vec3b& p = out->at<cv::Vec3b>(y, x);
        for (int c = 0; c < 3; ++c) p[c] = cv::saturate_cast<uint8_t>(gain * base[c] + noise(rng));
      }
  };
  std::vector<cv::Mat> empty(10);
  for (cv::Mat& f : empty) wall(1.0f, &f);
  cv::Mat img;
  wall(1.25f, &img);
  img(cv::Rect(40, 2, 16, 28)).setTo(cv::Scalar(40, 50, 60));  // a dark body, over wall and floor
  for (float level : {0.0f, 250.0f}) {
    SegmentOptions o;
    o.clip_level = level;
    BitMask mask, sparse;
    cv::Mat classes;
    ASSERT_NO_FATAL_FAILURE(SegmentBothPaths(empty, o, img, &mask, &sparse, &classes));
    int wall_fg = 0, sparse_wall_fg = 0;
    for (int y = 2; y < 14; ++y)
      for (int x = 4; x < 32; ++x) wall_fg += mask.Get(x, y), sparse_wall_fg += sparse.Get(x, y);
    SCOPED_TRACE(level);
    EXPECT_TRUE(mask.Get(48, 8));  // the body in front of the wall
    EXPECT_TRUE(sparse.Get(48, 8));
    EXPECT_TRUE(mask.Get(48, 24));
    if (level > 0) {
      EXPECT_EQ(wall_fg, 0);
      EXPECT_EQ(sparse_wall_fg, 0);
      EXPECT_EQ(classes.at<uint8_t>(8, 16), kClassBackground);
    } else {
      EXPECT_GT(wall_fg, 12 * 28 / 2);  // without the rule the wall floods
    }
  }
}

TEST(BitMask, DilationMatchesBruteForce) {
  std::mt19937 rng(5);
  for (int w : {63, 64, 65, 130}) {
    const cv::Mat m = RandomMask(rng, 19, w, 9);
    BitMask out;
    Dilate3x3(BitMask::FromMat(m), &out);
    cv::Mat ref;
    cv::dilate(m, ref, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, 0);
    EXPECT_EQ(cv::countNonZero(out.ToMat() != ref), 0) << w;
  }
}

TEST(BitMask, ErosionMatchesBruteForce) {
  std::mt19937 rng(6);
  for (int w : {63, 64, 65, 130}) {
    const cv::Mat m = 255 - RandomMask(rng, 19, w, 9);  // mostly set: erosion keeps something
    BitMask out;
    Erode3x3(BitMask::FromMat(m), &out);
    cv::Mat ref;  // outside the image is background
    cv::erode(m, ref, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, 0);
    EXPECT_GT(cv::countNonZero(ref), 0) << w;
    EXPECT_EQ(cv::countNonZero(out.ToMat() != ref), 0) << w;
  }
}

TEST(BitMask, SpeckleFilterMatchesBruteForce) {
  std::mt19937 rng(7);
  for (int w : {63, 64, 65, 130, 200, 300}) {
    const cv::Mat m = RandomMask(rng, 21, w, w < 200 ? 2 : 40);  // sparse: the empty-word path
    BitMask out;
    SpeckleFilter3x3(BitMask::FromMat(m), &out);
    for (int y = 0; y < m.rows; ++y) {
      for (int x = 0; x < m.cols; ++x) {
        const int n = CountNeighbourhood(m, x, y, false);
        const bool c = m.at<uint8_t>(y, x) != 0;
        ASSERT_EQ(out.Get(x, y), c ? n >= 2 : n >= 6) << w << " " << x << "," << y;
      }
    }
  }
}
}  // namespace
}  // namespace voxcap
