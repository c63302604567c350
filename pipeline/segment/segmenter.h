// Background segmentation: per-camera background models that turn a colour
// image into a bit-packed foreground mask.
//
// The default model is the brightness / chroma distortion model of
// Horprasert et al. as used in Feldmann et al.: per pixel a mean colour E and
// spread s are learned; a new colour I is split into a brightness factor
// alpha (I ~ alpha E) and a chroma distortion CD = |(I - alpha E) / s|, both
// normalised by the pixel's own variation over the training frames, so a
// shadow (darker, same chroma) is told apart from a person (other chroma).
// A global gain is estimated every frame and divided out, so lighting drift
// or a sudden lighting change does not turn a view into foreground.
// OpenCV's MOG2 sits behind the same interface as an option and a baseline.
//
//   auto seg = ColourDistortionSegmenter::FromEmptyFrames(backgrounds, {});
//   BitMask mask;
//   Status s = (*seg)->Segment(image, &mask, nullptr);
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/segment/bitmask.h"
#include "pipeline/segment/morphology.h"
#include "core/status.h"

namespace voxcap {

struct SegmentOptions {
  // Normalised thresholds, in units of the pixel's own RMS variation.
  float chroma_threshold = 3.0f;     // CD above: foreground
  float brightness_low = -5.0f;      // darker than this: shadow (or foreground, below)
  float brightness_high = 5.0f;      // brighter than this: highlight (or foreground)
  // Absolute brightness limits of shadows and highlights (ratio to background).
  float shadow_min_ratio = 0.5f;     // darker than this: foreground even with same chroma
  float highlight_max_ratio = 1.5f;  // brighter than this: foreground
  // JPEG's 4:2:0 chroma subsampling smears a person's colour one or two pixels
  // onto the background beside them, where brightness is unchanged. A pixel
  // whose brightness is within this many RMS of the background's needs a
  // chroma distortion `chroma_strong_factor` times the threshold (0 = off).
  float bleed_brightness = 3.0f;
  float chroma_strong_factor = 2.5f;
  float min_sigma = 2.5f;            // grey levels: floor on the learned spread
  float learning_rate = 0.02f;       // background pixels follow slow changes (0 = frozen)
  bool compensate_gain = true;       // estimate and remove a global gain per frame
  // Clipping: a pixel with a channel at or above `clip_level` where the
  // background (gain included) is expected at or above `clip_expect` is left
  // as background: the camera clipped it, so its colour says nothing (a white
  // wall under a brighter light clips green and blue before red, which read
  // as a change of colour). 0 turns the rule off.
  float clip_level = 250.0f;
  float clip_expect = 235.0f;
  // Texture cue: a pixel near the foreground (within a few pixels of a
  // foreground, shadow or highlight pixel) is foreground when the floor's
  // fine texture vanished around it (8x8 pixels): a shadow scales the
  // texture, a body in front covers it. The test: the image keeps less than
  // `texture_kept` of the background's texture energy, relative to the
  // brightness and net of noise (docs/segmentation.md).
  bool texture_cue = false;  // off by default: docs/segmentation.md has what it costs
  float texture_kept = 0.25f;
  // Sparse path: the tiles of shadow and highlight samples are classified
  // too, not only those of foreground samples, so last_undecided() covers
  // them (the texture cue always does this; the pipeline's guided carving
  // sets it).
  bool undecided_tiles = false;
  // Speckle clean-up (bit-parallel): a foreground pixel with fewer than 2 of
  // its 8 neighbours foreground is dropped, a background pixel with 6 or more
  // is filled. Unlike a majority vote it keeps 1-pixel-wide limbs, which the
  // hull needs (majority: hull recall 0.9935 with 8 cameras; this: see docs).
  bool speckle_filter = true;
  bool majority_filter = false;      // 3x3 majority vote instead (erodes thin parts)
  int min_blob_px = 0;               // >0: remove foreground blobs smaller than this
  int max_hole_px = 0;               // >0: fill background holes smaller than this
  Status Check() const;
};

enum PixelClass : uint8_t { kClassBackground = 0, kClassShadow = 1, kClassHighlight = 2, kClassForeground = 3 };

class Segmenter {
 public:
  virtual ~Segmenter() = default;
  // `classes` (optional): one PixelClass per pixel, before mask clean-up.
  virtual Status Segment(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes) = 0;
  virtual std::string name() const = 0;
};

class ColourDistortionSegmenter : public Segmenter {
 public:
  // From frames of the empty scene (any number >= 1; 10+ recommended).
  static StatusOr<std::unique_ptr<ColourDistortionSegmenter>> FromEmptyFrames(
      const std::vector<cv::Mat>& frames, const SegmentOptions& options);
  // When no empty frames exist: a clip in which people move; the per-pixel
  // temporal median is the background and spreads are robust (MAD) estimates.
  static StatusOr<std::unique_ptr<ColourDistortionSegmenter>> FromBusyClip(
      const std::vector<cv::Mat>& frames, const SegmentOptions& options);

  Status Segment(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes) override;
  std::string name() const override { return "colour_distortion"; }
  float last_gain() const { return gain_; }
  // Of the last frame's pixels, the share read as shadow or highlight (in
  // the sparse path only pixels near a foreground sample are classified).
  double last_ambiguous_fraction() const { return ambiguous_; }
  // The last frame's shadow and highlight pixels (the background's chroma,
  // darker or brighter: what the colour model cannot decide), before the
  // clean-up; in the sparse path only in the tiles it classified.
  const BitMask& last_undecided() const { return undecided_; }

  // The same rule (and model update), but only where people may be: the
  // view is first classified on a stride-4 sample grid, and only the 8x8
  // tiles within one tile of a foreground sample are classified in full; the
  // rest of the mask is background. Equal to Segment() wherever the
  // foreground is at least 4 pixels across; the carver's fast path.
  Status SegmentSparse(const cv::Mat& bgr, BitMask* mask);
  cv::Mat MeanImage() const;  // the current background (BGR, 8 bit)

 private:
  struct Model;
  ColourDistortionSegmenter() = default;
  static StatusOr<std::unique_ptr<ColourDistortionSegmenter>> Build(
      const std::vector<cv::Mat>& frames, const SegmentOptions& options, bool robust);
  // The stride-4 sample grid's pixels, interleaved BGR, row after row.
  void GatherSamples(const cv::Mat& bgr, std::vector<uint8_t>* out) const;
  float EstimateGain(const cv::Mat& bgr) const;
  float EstimateGain(const std::vector<uint8_t>& samples) const;

  struct Thresholds;
  Status Run(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes, bool sparse);
  // Which 8x8 tiles to classify: those within one tile of a foreground sample.
  void SampleTiles(const std::vector<uint8_t>& samples, const Thresholds& thresholds,
                   std::vector<uint8_t>* tiles) const;
  // The texture cue: candidates (`amb`, not yet foreground) in 4x4 blocks
  // whose ratio to the background is not smooth become foreground.
  void ApplyTextureCue(const cv::Mat& bgr, const BitMask& amb, BitMask* raw, cv::Mat* classes) const;

  SegmentOptions options_;
  int width_ = 0, height_ = 0;
  std::shared_ptr<Model> model_;
  float gain_ = 1.0f;
  double ambiguous_ = 0;
  BitMask undecided_;
};

// OpenCV's MOG2 (detectShadows on; shadows count as background), trained on the
// given frames first. A baseline: it has no per-frame gain compensation.
class Mog2Segmenter : public Segmenter {
 public:
  static StatusOr<std::unique_ptr<Mog2Segmenter>> Create(const std::vector<cv::Mat>& training,
                                                         const SegmentOptions& options,
                                                         double var_threshold = 16.0);
  ~Mog2Segmenter() override;
  Status Segment(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes) override;
  std::string name() const override { return "mog2"; }

 private:
  struct Impl;
  Mog2Segmenter() = default;
  std::unique_ptr<Impl> impl_;
  SegmentOptions options_;
};

// Segments view v of `images` with segmenters[v], views in parallel; the
// failure of the lowest-numbered view is returned, prefixed "view v".
Status SegmentViews(const std::vector<Segmenter*>& segmenters, const std::vector<cv::Mat>& images,
                    std::vector<BitMask>* masks);
// The same with ColourDistortionSegmenter::SegmentSparse (the pipeline's path).
Status SegmentViewsSparse(const std::vector<ColourDistortionSegmenter*>& segmenters,
                          const std::vector<cv::Mat>& images, std::vector<BitMask>* masks);

}  // namespace voxcap
