#include "pipeline/segment/segmenter.h"

#include "pipeline/segment/colour_kernels.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <mutex>


#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>
#include <tbb/parallel_for.h>

namespace voxcap {

using namespace segment_kernels;  // NOLINT(google-build-using-namespace): this module's own kernels

Status SegmentOptions::Check() const {
  if (!(chroma_threshold > 0)) return InvalidArgumentError("chroma_threshold must be > 0");
  if (!(brightness_low < 0 && brightness_high > 0)) {
    return InvalidArgumentError("brightness_low must be < 0 < brightness_high");
  }
  if (!(shadow_min_ratio > 0 && shadow_min_ratio < 1)) {
    return InvalidArgumentError("shadow_min_ratio must be in (0, 1)");
  }
  if (!(highlight_max_ratio > 1)) return InvalidArgumentError("highlight_max_ratio must be > 1");
  if (!(min_sigma > 0)) return InvalidArgumentError("min_sigma must be > 0");
  if (!(bleed_brightness >= 0) || !(chroma_strong_factor >= 1)) {
    return InvalidArgumentError("bleed_brightness must be >= 0 and chroma_strong_factor >= 1");
  }
  if (!(learning_rate >= 0 && learning_rate < 1)) {
    return InvalidArgumentError("learning_rate must be in [0, 1)");
  }
  if (min_blob_px < 0 || max_hole_px < 0) return InvalidArgumentError("blob sizes must be >= 0");
  if (!(texture_kept > 0 && texture_kept < 1)) return InvalidArgumentError("texture_kept must be in (0, 1)");
  if (!(clip_level >= 0 && clip_level <= 255 && clip_expect >= 0 && clip_expect <= 255)) {
    return InvalidArgumentError("clip_level and clip_expect must be in [0, 255]");
  }
  return OkStatus();
}


// Per-pixel model, structure of arrays so the classification loop vectorises.
//
// Horprasert's test in whitened coordinates: with J_c = I_c s_c (s_c = 1 /
// (spread_c b), b the pixel's RMS chroma distortion) and u the unit direction
// of the whitened mean, t = u . J gives the brightness factor alpha = k t and
// the normalised chroma distortion CD / b = |J - t u|. The residual is
// formed explicitly (no |J|^2 - t^2 cancellation), which is what lets the 8
// planes the per-frame loop reads (s, u, k, 1/a) be stored as 16-bit floats:
// 16 bytes a pixel, half the memory traffic of 32-bit planes, and the
// segmentation of 8 views is bound by that traffic. Half precision moves
// CD / b by < 0.1 and alpha by < 0.05 % (thresholds: 3 and a few %).
struct ColourDistortionSegmenter::Model {
  size_t n = 0;
  std::vector<float> e[3];      // mean colour (B, G, R)
  std::vector<float> is[3];     // 1 / spread
  std::vector<float> w[3];      // alpha = w . I  (E_c / s_c^2 / sum E_k^2 / s_k^2)
  std::vector<float> inv_a;     // 1 / RMS of (alpha - 1) over training
  std::vector<float> inv_b;     // 1 / RMS of CD over training
  // Variance of the grey level (B + G + R) / 3 from the spreads: the texture
  // cue's noise figure, allocated only when the cue is on.
  std::vector<float> grey_var;
  // The packed planes, half precision: s0 s1 s2 u0 u1 u2 k inv_a.
  static constexpr int kPlanes = 8;
  std::vector<uint16_t> packed[kPlanes];
  int frame_counter = 0;
  int width = 0, height = 0;
  // Contiguous copy of the packed planes at the stride-4 sample grid, pixels
  // (2 + 4i, 2 + 4j): the sample pass that finds where people may be and the
  // gain estimate read it with unit stride instead of one cache line a pixel.
  int sw = 0, sh = 0;
  std::vector<uint16_t> sample[kPlanes];

  // The packed planes from pixel i on.
  void Planes(size_t i, const uint16_t* out[kPlanes]) const {
    for (int c = 0; c < kPlanes; ++c) out[c] = packed[c].data() + i;
  }
  void SamplePlanes(size_t i, const uint16_t* out[kPlanes]) const {
    for (int c = 0; c < kPlanes; ++c) out[c] = sample[c].data() + i;
  }
  void CopySample(int x, int y) {
    const size_t i = static_cast<size_t>(y) * width + x;
    const size_t s = static_cast<size_t>(y / 4) * sw + x / 4;
    for (int c = 0; c < kPlanes; ++c) sample[c][s] = packed[c][i];
  }
  void BuildSamples() {
    sw = (width + 1) / 4;
    sh = (height + 1) / 4;
    for (auto& plane : sample) plane.assign(static_cast<size_t>(sw) * sh, 0);
    for (int j = 0; j < sh; ++j)
      for (int i = 0; i < sw; ++i) CopySample(2 + 4 * i, 2 + 4 * j);
  }
  // Keeps the sample copy in step after pixel (x, y) was re-packed.
  void SyncSample(int x, int y) {
    if ((x & 3) == 2 && (y & 3) == 2) CopySample(x, y);
  }

  void Resize(size_t count) {
    n = count;
    for (int c = 0; c < 3; ++c) {
      e[c].assign(n, 0);
      is[c].assign(n, 0);
      w[c].assign(n, 0);
    }
    inv_a.assign(n, 0);
    inv_b.assign(n, 0);
    for (auto& plane : packed) plane.assign(n, 0);
  }
  void Pack(size_t i) {
    float m[3], d = 0;
    for (int c = 0; c < 3; ++c) {
      m[c] = e[c][i] * is[c][i];
      d += m[c] * m[c];
    }
    const float norm = std::sqrt(std::max(d, 1e-12f));
    for (int c = 0; c < 3; ++c) {
      packed[c][i] = FloatToHalf(is[c][i] * inv_b[i]);
      packed[3 + c][i] = FloatToHalf(m[c] / norm);
    }
    packed[6][i] = FloatToHalf(std::min(1.0f / (norm * inv_b[i]), 60000.0f));
    packed[7][i] = FloatToHalf(inv_a[i]);
  }
  void UpdateWeights(size_t i) {
    float denom = 0;
    for (int c = 0; c < 3; ++c) denom += e[c][i] * e[c][i] * is[c][i] * is[c][i];
    denom = std::max(denom, 1e-6f);
    for (int c = 0; c < 3; ++c) w[c][i] = e[c][i] * is[c][i] * is[c][i] / denom;
  }
};

namespace {

Status CheckFrames(const std::vector<cv::Mat>& frames) {
  if (frames.empty()) return InvalidArgumentError("background model: no training frames");
  for (size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].type() != CV_8UC3) {
      return InvalidArgumentError("background model: frame " + std::to_string(i) +
                                  " is not 8-bit BGR");
    }
    if (frames[i].size() != frames[0].size()) {
      return InvalidArgumentError("background model: frame " + std::to_string(i) + " is " +
                                  std::to_string(frames[i].cols) + "x" +
                                  std::to_string(frames[i].rows) + ", frame 0 is " +
                                  std::to_string(frames[0].cols) + "x" +
                                  std::to_string(frames[0].rows));
    }
  }
  return OkStatus();
}

// The mask clean-up every segmenter shares: majority vote, then blob/hole removal.
void ApplyCleanUp(const SegmentOptions& o, BitMask* raw, BitMask* mask) {
  if (o.majority_filter) {
    MajorityFilter3x3(*raw, mask);
  } else if (o.speckle_filter) {
    SpeckleFilter3x3(*raw, mask);
  } else {
    *mask = std::move(*raw);
  }
  if (o.min_blob_px > 0 || o.max_hole_px > 0) CleanBlobs(mask, o.min_blob_px, o.max_hole_px);
}

}  // namespace

StatusOr<std::unique_ptr<ColourDistortionSegmenter>> ColourDistortionSegmenter::FromEmptyFrames(
    const std::vector<cv::Mat>& frames, const SegmentOptions& options) {
  return Build(frames, options, /*robust=*/false);
}

StatusOr<std::unique_ptr<ColourDistortionSegmenter>> ColourDistortionSegmenter::FromBusyClip(
    const std::vector<cv::Mat>& frames, const SegmentOptions& options) {
  if (frames.size() < 5) {
    return InvalidArgumentError("background from a busy clip needs at least 5 frames, got " +
                                std::to_string(frames.size()));
  }
  return Build(frames, options, /*robust=*/true);
}

StatusOr<std::unique_ptr<ColourDistortionSegmenter>> ColourDistortionSegmenter::Build(
    const std::vector<cv::Mat>& frames, const SegmentOptions& options, bool robust) {
  VOXCAP_RETURN_IF_ERROR(options.Check());
  VOXCAP_RETURN_IF_ERROR(CheckFrames(frames));
  std::unique_ptr<ColourDistortionSegmenter> seg(new ColourDistortionSegmenter());
  seg->options_ = options;
  seg->width_ = frames[0].cols;
  seg->height_ = frames[0].rows;
  const size_t n = static_cast<size_t>(seg->width_) * seg->height_;
  const size_t nf = frames.size();
  auto model = std::make_shared<Model>();
  model->Resize(n);
  if (options.texture_cue) model->grey_var.assign(n, 0);
  model->width = seg->width_;
  model->height = seg->height_;
  auto px = [&](size_t f, size_t i, int c) {
    return static_cast<float>(frames[f].data[frames[f].step[0] * (i / seg->width_) +
                                              3 * (i % seg->width_) + c]);
  };

  // 1. Provisional background (mean, or median for a busy clip), unit spread.
  // 2. Per-frame gain against it, so drift in the training frames is not
  //    mistaken for per-pixel variation. 3. Final mean/median and spread of the
  //    gain-corrected frames. 4. Normalisers a and b from the same frames.
  std::vector<float> gains(nf, 1.0f);
  for (int pass = 0; pass < 2; ++pass) {
    tbb::parallel_for(size_t{0}, n, size_t{4096}, [&](size_t begin) {
      const size_t end = std::min(n, begin + 4096);
      std::vector<float> vals(nf);
      for (size_t i = begin; i < end; ++i) {
        for (int c = 0; c < 3; ++c) {
          for (size_t f = 0; f < nf; ++f) vals[f] = px(f, i, c) / gains[f];
          float centre, spread;
          if (robust) {
            centre = Median(&vals);
            for (float& v : vals) v = std::abs(v - centre);
            spread = 1.4826f * Median(&vals);
          } else {
            double s = 0, s2 = 0;
            for (float v : vals) s += v, s2 += double{v} * v;
            centre = static_cast<float>(s / nf);
            spread = static_cast<float>(std::sqrt(std::max(0.0, s2 / nf - double{centre} * centre)));
          }
          model->e[c][i] = centre;
          model->is[c][i] = 1.0f / std::max(spread, options.min_sigma);
        }
        model->UpdateWeights(i);
        model->inv_b[i] = 1.0f;  // provisional, so EstimateGain can use the packed form
        model->Pack(i);
      }
    }, tbb::simple_partitioner());
    if (pass == 1 || nf == 1) break;
    model->BuildSamples();
    seg->model_ = model;
    for (size_t f = 0; f < nf; ++f) gains[f] = seg->EstimateGain(frames[f]);
  }
  // Normalisers: the typical |alpha - 1| and CD of background pixels.
  tbb::parallel_for(size_t{0}, n, size_t{4096}, [&](size_t begin) {
    const size_t end = std::min(n, begin + 4096);
    std::vector<float> da(nf), dc(nf);
    for (size_t i = begin; i < end; ++i) {
      for (size_t f = 0; f < nf; ++f) {
        float I[3];
        for (int c = 0; c < 3; ++c) I[c] = px(f, i, c) / gains[f];
        const float alpha = model->w[0][i] * I[0] + model->w[1][i] * I[1] + model->w[2][i] * I[2];
        float cd2 = 0;
        for (int c = 0; c < 3; ++c) {
          const float d = (I[c] - alpha * model->e[c][i]) * model->is[c][i];
          cd2 += d * d;
        }
        da[f] = std::abs(alpha - 1);
        dc[f] = std::sqrt(cd2);
      }
      float a, b;
      if (robust) {
        a = 1.4826f * Median(&da);
        b = 1.2f * Median(&dc);  // RMS of a Rayleigh variable is 1.2 x its median
      } else {
        double sa = 0, sb = 0;
        for (size_t f = 0; f < nf; ++f) sa += double{da[f]} * da[f], sb += double{dc[f]} * dc[f];
        a = static_cast<float>(std::sqrt(sa / nf));
        b = static_cast<float>(std::sqrt(sb / nf));
      }
      // Floors: a handful of frames underestimates the spread, and a pixel that
      // never changed (a saturated patch) must not get an infinite normaliser.
      model->inv_a[i] = 1.0f / std::max(a, 0.015f);
      model->inv_b[i] = 1.0f / std::max(b, 1.0f);
      if (options.texture_cue) {  // the cue's noise figure; no plane without it
        float gv = 0;
        for (int c = 0; c < 3; ++c) gv += 1.0f / (model->is[c][i] * model->is[c][i]);
        model->grey_var[i] = gv / 9;
      }
      model->Pack(i);
    }
  }, tbb::simple_partitioner());
  model->BuildSamples();
  seg->model_ = model;
  return seg;
}

void ColourDistortionSegmenter::GatherSamples(const cv::Mat& bgr, std::vector<uint8_t>* out) const {
  const Model& m = *model_;
  out->resize(3 * static_cast<size_t>(m.sw) * m.sh);
  uint8_t* d = out->data();
  for (int j = 0; j < m.sh; ++j) {
    const uint8_t* px = bgr.ptr<uint8_t>(2 + 4 * j) + 6;
    for (int i = 0; i < m.sw; ++i, px += 12, d += 3) {
      d[0] = px[0];
      d[1] = px[1];
      d[2] = px[2];
    }
  }
}

float ColourDistortionSegmenter::EstimateGain(const cv::Mat& bgr) const {
  std::vector<uint8_t> samples;
  GatherSamples(bgr, &samples);
  return EstimateGain(samples);
}

float ColourDistortionSegmenter::EstimateGain(const std::vector<uint8_t>& samples) const {
  // Median brightness factor over the samples of every other sample row: the
  // global lighting change. People and shadows cover a small share of the
  // view, so the median is the room's.
  const Model& m = *model_;
  thread_local std::vector<float> alphas;
  alphas.resize(static_cast<size_t>(m.sw) * ((m.sh + 1) / 2));
  const AlphaKernel alpha = AlphaSpan();
  for (int j = 0; j < m.sh; j += 2) {
    const size_t base = static_cast<size_t>(j) * m.sw;
    const uint16_t* planes[8];
    m.SamplePlanes(base, planes);
    alpha(samples.data() + 3 * base, planes, m.sw, &alphas[static_cast<size_t>(j / 2) * m.sw]);
  }
  const float g = MedianNearOne(&alphas);
  return std::clamp(g, 0.05f, 20.0f);
}

struct ColourDistortionSegmenter::Thresholds : ClassifyParams {};

void ColourDistortionSegmenter::SampleTiles(const std::vector<uint8_t>& samples,
                                            const Thresholds& prm,
                                            std::vector<uint8_t>* tiles) const {
  const Model& m = *model_;
  const int tx = (width_ + 7) / 8, ty = (height_ + 7) / 8;
  // The sample planes are contiguous over rows: one kernel call classifies all.
  const size_t ns = static_cast<size_t>(m.sw) * m.sh;
  thread_local std::vector<uint8_t> bits, amb;
  bits.assign((ns + 7) / 8, 0);
  const uint16_t* planes[8];
  m.SamplePlanes(0, planes);
  // With the texture cue (or for the guided carving), shadow and highlight
  // samples count too: they may become foreground, so their tiles must be
  // classified.
  const bool undecided = options_.texture_cue || options_.undecided_tiles;
  amb.assign(undecided ? bits.size() : 0, 0);
  ClassifySpan()(samples.data(), planes, static_cast<int>(ns), prm, bits.data(),
                 undecided ? amb.data() : nullptr);
  for (size_t k = 0; k < amb.size(); ++k) bits[k] |= amb[k];
  // A foreground sample says "foreground near here": it may reach up to 3
  // pixels towards each neighbouring sample, so every tile holding the sample
  // or one of its 8 neighbours is classified (only the tile edges a person
  // touches grow; a blanket one-tile ring would classify ~40 % more).
  tiles->assign(static_cast<size_t>(tx) * ty, 0);
  for (size_t k = 0; k < bits.size(); ++k) {
    for (unsigned b = bits[k]; b; b &= b - 1) {
      const size_t s = 8 * k + std::countr_zero(b);
      const int i = static_cast<int>(s % m.sw), j = static_cast<int>(s / m.sw);
      // sample (2 + 4i, 2 + 4j) lies in tile (i / 2, j / 2)
      // (a neighbour index one past the last sample covers the image's edge)
      for (int jj = std::max(0, j - 1); jj <= j + 1 && jj / 2 < ty; ++jj) {
        uint8_t* row = &(*tiles)[static_cast<size_t>(jj / 2) * tx];
        for (int ii = std::max(0, i - 1); ii <= i + 1 && ii / 2 < tx; ++ii) row[ii / 2] = 1;
      }
    }
  }
}

Status ColourDistortionSegmenter::Segment(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes) {
  return Run(bgr, mask, classes, /*sparse=*/false);
}

Status ColourDistortionSegmenter::SegmentSparse(const cv::Mat& bgr, BitMask* mask) {
  return Run(bgr, mask, nullptr, /*sparse=*/true);
}

Status ColourDistortionSegmenter::Run(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes,
                                      bool sparse) {
  if (bgr.type() != CV_8UC3) return InvalidArgumentError("segment: image is not 8-bit BGR");
  if (bgr.cols != width_ || bgr.rows != height_) {
    return InvalidArgumentError("segment: image is " + std::to_string(bgr.cols) + "x" +
                                std::to_string(bgr.rows) + ", the background model is " +
                                std::to_string(width_) + "x" + std::to_string(height_));
  }
  Model& m = *model_;
  thread_local std::vector<uint8_t> samples;
  GatherSamples(bgr, &samples);
  gain_ = options_.compensate_gain ? EstimateGain(samples) : 1.0f;
  const float cd_t2 = options_.chroma_threshold * options_.chroma_threshold;
  Thresholds prm;
  prm.inv_g = 1.0f / gain_;
  prm.cd_t2 = cd_t2;
  prm.cd_strong2 = cd_t2 * options_.chroma_strong_factor * options_.chroma_strong_factor;
  prm.lo = options_.brightness_low;
  prm.hi = options_.brightness_high;
  prm.smin = options_.shadow_min_ratio;
  prm.hmax = options_.highlight_max_ratio;
  prm.bleed = options_.bleed_brightness;
  prm.clip_level = options_.clip_level;
  prm.clip_expect = options_.clip_expect;
  // Slow adaptation of pixels that are plain background (not shadow, not
  // person). Each frame updates every 32nd row, in turn, with up to 32x the
  // rate: re-packing a pixel costs a square root and divisions, so updating
  // every pixel every frame would cost as much as classifying it.
  constexpr int kStride = 32;
  const bool adapt = options_.learning_rate > 0;
  const int phase = adapt ? m.frame_counter++ % kStride : -1;

  std::vector<uint8_t> tiles;
  if (sparse) SampleTiles(samples, prm, &tiles);
  const int tx = (width_ + 7) / 8;
  BitMask raw(width_, height_);
  BitMask& amb_mask = undecided_;  // shadow and highlight pixels: the quality figure, the cue's input
  amb_mask.Reset(width_, height_);
  if (classes) classes->create(height_, width_, CV_8UC1);
  const SpanKernel classify = ClassifySpan();
  for (int y = 0; y < height_; ++y) {
    const uint8_t* px = bgr.ptr<uint8_t>(y);
    uint8_t* bits = reinterpret_cast<uint8_t*>(raw.Row(y));
    uint8_t* amb = reinterpret_cast<uint8_t*>(amb_mask.Row(y));
    const uint16_t* planes[8];
    m.Planes(static_cast<size_t>(y) * width_, planes);
    if (classes) {
      uint8_t* cls = classes->ptr<uint8_t>(y);
      ClassifyRowClasses(px, planes, width_, prm, bits, cls);
      for (int x = 0; x < width_; ++x) {
        if (cls[x] == kClassShadow || cls[x] == kClassHighlight) amb[x >> 3] |= uint8_t(1u << (x & 7));
      }
    } else if (!sparse || y % kStride == phase) {
      classify(px, planes, width_, prm, bits, amb);  // rows the update reads are classified whole
    } else {
      const uint8_t* tile_row = &tiles[static_cast<size_t>(y / 8) * tx];
      for (int a = 0; a < tx;) {
        if (!tile_row[a]) {
          ++a;
          continue;
        }
        int b = a;
        while (b < tx && tile_row[b]) ++b;
        const int x0 = 8 * a, x1 = std::min(width_, 8 * b);
        const uint16_t* span[8];
        for (int c = 0; c < 8; ++c) span[c] = planes[c] + x0;
        classify(px + 3 * x0, span, x1 - x0, prm, bits + a, amb + a);
        a = b;
      }
    }
  }
  ambiguous_ = static_cast<double>(amb_mask.Count()) / (static_cast<double>(width_) * height_);
  if (options_.texture_cue) ApplyTextureCue(bgr, amb_mask, &raw, classes);

  if (adapt) {
    const UpdateParams up{std::min(0.5f, kStride * options_.learning_rate), prm.inv_g, prm.lo,
                          prm.hi};
    const UpdateKernel update = UpdateRow();
    for (int y = phase; y < height_; y += kStride) {
      const size_t i = static_cast<size_t>(y) * width_;
      UpdatePlanes pl{{&m.e[0][i], &m.e[1][i], &m.e[2][i]},
                      {&m.is[0][i], &m.is[1][i], &m.is[2][i]},
                      &m.inv_b[i],
                      {},
                      {&m.packed[3][i], &m.packed[4][i], &m.packed[5][i]},
                      &m.packed[6][i]};
      m.Planes(i, pl.packed);
      update(bgr.ptr<uint8_t>(y), reinterpret_cast<const uint8_t*>(raw.Row(y)), width_, pl, up);
      if ((y & 3) == 2) {
        for (int x = 2; x < width_; x += 4) m.SyncSample(x, y);
      }
    }
  }

  ApplyCleanUp(options_, &raw, mask);
  return OkStatus();
}

namespace {

// An orthonormal basis of the quadratics (1, x, y, x^2, xy, y^2) over the
// 8x8 window, row-major: what a quadratic explains of a window's values is
// the sum of squares of their 6 projections (Gram-Schmidt, once).
struct QuadraticBasis {
  static constexpr int kN = 64, kK = 6;
  float b[kK][kN];
  QuadraticBasis() {
    double v[kK][kN];
    for (int i = 0; i < kN; ++i) {
      const double x = (i % 8 - 3.5) / 3.5, y = (i / 8 - 3.5) / 3.5;
      const double f[kK] = {1, x, y, x * x, x * y, y * y};
      for (int k = 0; k < kK; ++k) v[k][i] = f[k];
    }
    for (int k = 0; k < kK; ++k) {
      for (int j = 0; j < k; ++j) {
        double d = 0;
        for (int i = 0; i < kN; ++i) d += v[k][i] * v[j][i];
        for (int i = 0; i < kN; ++i) v[k][i] -= d * v[j][i];
      }
      double norm = 0;
      for (int i = 0; i < kN; ++i) norm += v[k][i] * v[k][i];
      norm = std::sqrt(norm);
      for (int i = 0; i < kN; ++i) v[k][i] /= norm;
    }
    for (int k = 0; k < kK; ++k)
      for (int i = 0; i < kN; ++i) b[k][i] = static_cast<float>(v[k][i]);
  }
  // Sum of squares of `y` left after the quadratic fit, and the mean. Eight
  // partial sums per product (one per lane): the library builds without
  // reassociation (-ffp-contract=off, no fast-math), and a single running
  // sum would keep the compiler from vectorising.
  void Residual(const float* y, double* residual, double* mean) const {
    float sq[8] = {}, sm[8] = {}, dk[kK][8] = {};
    for (int i = 0; i < kN; i += 8) {
      for (int l = 0; l < 8; ++l) {
        const float v = y[i + l];
        sq[l] += v * v;
        sm[l] += v;
        for (int k = 0; k < kK; ++k) dk[k][l] += b[k][i + l] * v;
      }
    }
    double total = 0, sum = 0, explained = 0;
    for (int l = 0; l < 8; ++l) total += sq[l], sum += sm[l];
    for (int k = 0; k < kK; ++k) {
      double d = 0;
      for (int l = 0; l < 8; ++l) d += dk[k][l];
      explained += d * d;
    }
    *residual = total - explained;
    *mean = sum / kN;
  }
};

}  // namespace

void ColourDistortionSegmenter::ApplyTextureCue(const cv::Mat& bgr, const BitMask& amb, BitMask* raw,
                                                cv::Mat* classes) const {
  // Per 4x4 block near the foreground (its 8x8 window holds a foreground or
  // a shadow/highlight pixel), over the window centred on it: the fine
  // texture of the image and of the background mean (grey levels), each what
  // is left after a quadratic fit over the window, relative to the
  // brightness. A shadow scales the floor, texture and all, so the relative
  // texture stays (and a shadow's own sharp edge only adds to it); plain
  // background keeps it too; a body in front covers it, whatever its
  // brightness (parts of it that read as the room by colour included). Only
  // the loss is evidence: the block's pixels that are not yet foreground
  // become foreground when the image keeps less than `texture_kept` of the
  // background's relative texture energy, net of the noise the pixels'
  // learned spreads explain. Where the background has no texture to speak
  // of (under twice the noise) the cue abstains. Blocks whose window leaves
  // the image are skipped (2 px border).
  static const QuadraticBasis basis;
  const Model& m = *model_;
  constexpr int kB = 4, kHalf = 2, kW = kB + 2 * kHalf;  // block, margin, window
  constexpr double kMinTexture = 2.0;
  const double kept = options_.texture_kept;
  const int wpr = amb.words_per_row();
  thread_local BitMask add;
  add.Reset(width_, height_);
  float img[64], bg[64];
  auto marks = [&](int y, int w) { return amb.Row(y)[w] | raw->Row(y)[w]; };
  for (int y0 = kHalf; y0 + kB + kHalf <= height_; y0 += kB) {
    for (int w = 0; w < wpr; ++w) {
      // Blocks with a pixel not yet foreground whose window (the block's
      // rows +-2, its columns +-2) holds foreground or candidates.
      uint64_t here = 0, left = 0, right = 0, open = 0;
      for (int r = -kHalf; r < kB + kHalf; ++r) {
        here |= marks(y0 + r, w);
        if (w > 0) left |= marks(y0 + r, w - 1);
        if (w + 1 < wpr) right |= marks(y0 + r, w + 1);
      }
      const uint64_t near = here | (here << 1) | (here << 2) | (here >> 1) | (here >> 2) | (left >> 62) |
                            (right << 62);
      for (int r = 0; r < kB; ++r) open |= ~raw->Row(y0 + r)[w];
      uint64_t todo = 0;
      for (int nib = 0; nib < 16; ++nib) {
        const uint64_t nibble = uint64_t{0xf} << (kB * nib);
        if ((near & nibble) && (open & nibble)) todo |= nibble;
      }
      while (todo) {
        const int nib = std::countr_zero(todo) / kB;
        const uint64_t nibble = uint64_t{0xf} << (kB * nib);
        todo &= ~nibble;
        const int x0 = 64 * w + kB * nib;
        if (x0 < kHalf || x0 + kB + kHalf > width_) continue;
        float noise_lanes[8] = {};
        for (int dy = 0; dy < kW; ++dy) {
          const int y = y0 - kHalf + dy;
          const uint8_t* px = bgr.ptr<uint8_t>(y) + 3 * (x0 - kHalf);
          const size_t i0 = static_cast<size_t>(y) * width_ + (x0 - kHalf);
          const float *e0 = &m.e[0][i0], *e1 = &m.e[1][i0], *e2 = &m.e[2][i0], *gv = &m.grey_var[i0];
          for (int dx = 0; dx < kW; ++dx) {
            img[8 * dy + dx] = static_cast<float>(px[3 * dx] + px[3 * dx + 1] + px[3 * dx + 2]) * (1.0f / 3);
            bg[8 * dy + dx] = (e0[dx] + e1[dx] + e2[dx]) * (1.0f / 3);
            noise_lanes[dx] += gv[dx];
          }
        }
        double noise = 0;
        for (float v : noise_lanes) noise += v;
        double tex_e, me, tex_i, mi;
        basis.Residual(bg, &tex_e, &me);
        if (!(tex_e > kMinTexture * kMinTexture * noise) || !(me > 1)) continue;  // no texture: abstain
        basis.Residual(img, &tex_i, &mi);
        tex_i -= noise;
        if (!(mi > 1) || !(tex_i / (mi * mi) < kept * tex_e / (me * me))) continue;
        for (int r = 0; r < kB; ++r) add.Row(y0 + r)[w] |= ~raw->Row(y0 + r)[w] & nibble;
      }
    }
  }
  for (int y = 0; y < height_; ++y) {
    uint64_t* row = raw->Row(y);
    const uint64_t* a = add.Row(y);
    for (int w = 0; w < wpr; ++w) {
      row[w] |= a[w];
      for (uint64_t b = classes ? a[w] : 0; b; b &= b - 1) {
        classes->at<uint8_t>(y, 64 * w + std::countr_zero(b)) = kClassForeground;
      }
    }
  }
}

cv::Mat ColourDistortionSegmenter::MeanImage() const {
  cv::Mat out(height_, width_, CV_8UC3);
  for (int y = 0; y < height_; ++y) {
    uint8_t* row = out.ptr<uint8_t>(y);
    for (int x = 0; x < width_; ++x) {
      const size_t i = static_cast<size_t>(y) * width_ + x;
      for (int c = 0; c < 3; ++c) {
        row[3 * x + c] = static_cast<uint8_t>(std::clamp(model_->e[c][i] + 0.5f, 0.0f, 255.0f));
      }
    }
  }
  return out;
}

// ---------------------------------- MOG2 ----------------------------------

struct Mog2Segmenter::Impl {
  cv::Ptr<cv::BackgroundSubtractorMOG2> mog;
  int width = 0, height = 0;
};

Mog2Segmenter::~Mog2Segmenter() = default;

StatusOr<std::unique_ptr<Mog2Segmenter>> Mog2Segmenter::Create(const std::vector<cv::Mat>& training,
                                                               const SegmentOptions& options,
                                                               double var_threshold) {
  VOXCAP_RETURN_IF_ERROR(options.Check());
  VOXCAP_RETURN_IF_ERROR(CheckFrames(training));
  std::unique_ptr<Mog2Segmenter> seg(new Mog2Segmenter());
  seg->options_ = options;
  seg->impl_ = std::make_unique<Impl>();
  seg->impl_->mog = cv::createBackgroundSubtractorMOG2(500, var_threshold, /*detectShadows=*/true);
  seg->impl_->width = training[0].cols;
  seg->impl_->height = training[0].rows;
  cv::Mat fg;
  for (const cv::Mat& f : training) seg->impl_->mog->apply(f, fg, -1);
  return seg;
}

Status Mog2Segmenter::Segment(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes) {
  if (bgr.type() != CV_8UC3 || bgr.cols != impl_->width || bgr.rows != impl_->height) {
    return InvalidArgumentError("segment: image does not match the MOG2 model");
  }
  cv::Mat fg;
  impl_->mog->apply(bgr, fg, -1);
  if (classes) {
    classes->create(fg.size(), CV_8UC1);
    for (int y = 0; y < fg.rows; ++y) {
      const uint8_t* s = fg.ptr<uint8_t>(y);
      uint8_t* d = classes->ptr<uint8_t>(y);
      for (int x = 0; x < fg.cols; ++x) {
        d[x] = s[x] == 255 ? kClassForeground : (s[x] == 127 ? kClassShadow : kClassBackground);
      }
    }
  }
  cv::Mat fg_only = fg == 255;
  BitMask raw = BitMask::FromMat(fg_only);
  ApplyCleanUp(options_, &raw, mask);
  return OkStatus();
}


namespace {

// Runs `segment(v)` for every view in parallel; the lowest failing view's
// error, prefixed with its number (the same answer whatever the schedule).
template <typename Fn>
Status ForEachView(size_t views, Fn&& segment) {
  std::vector<Status> st(views);
  tbb::parallel_for(size_t{0}, views, [&](size_t v) { st[v] = segment(v); });
  for (size_t v = 0; v < views; ++v) {
    if (!st[v].ok()) return st[v].WithPrefix("view " + std::to_string(v));
  }
  return OkStatus();
}

Status CheckViewCount(size_t segmenters, size_t images) {
  if (segmenters == images) return OkStatus();
  return InvalidArgumentError("segment: " + std::to_string(images) + " images for " +
                              std::to_string(segmenters) + " cameras");
}

}  // namespace

Status SegmentViews(const std::vector<Segmenter*>& segmenters, const std::vector<cv::Mat>& images,
                    std::vector<BitMask>* masks) {
  VOXCAP_RETURN_IF_ERROR(CheckViewCount(segmenters.size(), images.size()));
  masks->resize(images.size());
  return ForEachView(images.size(), [&](size_t v) {
    return segmenters[v]->Segment(images[v], &(*masks)[v], nullptr);
  });
}

Status SegmentViewsSparse(const std::vector<ColourDistortionSegmenter*>& segmenters,
                          const std::vector<cv::Mat>& images, std::vector<BitMask>* masks) {
  VOXCAP_RETURN_IF_ERROR(CheckViewCount(segmenters.size(), images.size()));
  masks->resize(images.size());
  return ForEachView(images.size(), [&](size_t v) {
    return segmenters[v]->SegmentSparse(images[v], &(*masks)[v]);
  });
}

}  // namespace voxcap
