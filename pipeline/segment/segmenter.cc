#include "pipeline/segment/segmenter.h"

#include <algorithm>
#include <cmath>
#include <atomic>
#include <mutex>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>
#include <tbb/parallel_for.h>

namespace voxcap {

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
  return OkStatus();
}

// Per-pixel model, structure of arrays so the classification loop vectorises.
struct ColourDistortionSegmenter::Model {
  size_t n = 0;
  std::vector<float> e[3];      // mean colour (B, G, R)
  std::vector<float> is[3];     // 1 / spread
  std::vector<float> w[3];      // alpha = w . I  (E_c / s_c^2 / sum E_k^2 / s_k^2)
  std::vector<float> inv_a;     // 1 / RMS of (alpha - 1) over training
  std::vector<float> inv_b;     // 1 / RMS of CD over training
  // Packed form the per-frame loop reads (8 floats per pixel instead of 11):
  // with t = v . I,  alpha = k t  and  CD^2 / b^2 = q . I^2 - t^2.
  std::vector<float> q[3], v[3], k;
  int frame_counter = 0;

  void Resize(size_t count) {
    n = count;
    for (int c = 0; c < 3; ++c) {
      e[c].assign(n, 0);
      is[c].assign(n, 0);
      w[c].assign(n, 0);
    }
    inv_a.assign(n, 0);
    inv_b.assign(n, 0);
    for (int c = 0; c < 3; ++c) {
      q[c].assign(n, 0);
      v[c].assign(n, 0);
    }
    k.assign(n, 0);
  }
  // (I - alpha E)^T S (I - alpha E) = I^T S I - (E^T S I)^2 / (E^T S E), S = diag(1/s^2).
  void Pack(size_t i) {
    float d = 0;
    for (int c = 0; c < 3; ++c) d += e[c][i] * e[c][i] * is[c][i] * is[c][i];
    d = std::max(d, 1e-6f);
    const float sd = std::sqrt(d), b = inv_b[i];
    for (int c = 0; c < 3; ++c) {
      q[c][i] = b * b * is[c][i] * is[c][i];
      v[c][i] = b * is[c][i] * is[c][i] * e[c][i] / sd;
    }
    k[i] = 1.0f / (b * sd);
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

float Median(std::vector<float>* v) {
  if (v->empty()) return 1.0f;
  auto mid = v->begin() + v->size() / 2;
  std::nth_element(v->begin(), mid, v->end());
  return *mid;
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

struct ClassifyParams {
  float inv_g, cd_t2, cd_strong2, lo, hi, smin, hmax, bleed;
};

// The per-pixel hot loop, hand-written rather than a chain of cv:: calls: one
// pass with every quantity in registers, branch-free so it vectorises; built
// for AVX2 and for baseline x86-64, chosen at run time (binaries stay portable).
template <bool kClasses>
inline void ClassifyRowImpl(const uint8_t* __restrict b, const uint8_t* __restrict g,
                            const uint8_t* __restrict r, const float* const* model, int n,
                            const ClassifyParams& p, uint8_t* __restrict fg_out,
                            uint8_t* __restrict cls) {
  const float* __restrict q0 = model[0];
  const float* __restrict q1 = model[1];
  const float* __restrict q2 = model[2];
  const float* __restrict v0 = model[3];
  const float* __restrict v1 = model[4];
  const float* __restrict v2 = model[5];
  const float* __restrict kk = model[6];
  const float* __restrict ia = model[7];
  for (int x = 0; x < n; ++x) {
    const float i0 = b[x], i1 = g[x], i2 = r[x];
    const float t = v0[x] * i0 + v1[x] * i1 + v2[x] * i2;
    const float cd2 = q0[x] * i0 * i0 + q1[x] * i1 * i1 + q2[x] * i2 * i2 - t * t;
    const float ratio = kk[x] * t * p.inv_g;
    const float an = (ratio - 1.0f) * ia[x];
    const bool same = an > -p.bleed && an < p.bleed;
    const float thr = same ? p.cd_strong2 : p.cd_t2;
    const bool fg = (cd2 > thr) | (ratio < p.smin) | (ratio > p.hmax);
    fg_out[x] = fg;
    if constexpr (kClasses) {
      cls[x] = fg ? kClassForeground
                  : (an < p.lo ? kClassShadow : (an > p.hi ? kClassHighlight : kClassBackground));
    }
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
__attribute__((target_clones("avx2", "default")))
#endif
void ClassifyRowFast(const uint8_t* b, const uint8_t* g, const uint8_t* r, const float* const* model,
                     int n, const ClassifyParams& p, uint8_t* fg_out) {
  ClassifyRowImpl<false>(b, g, r, model, n, p, fg_out, nullptr);
}

void ClassifyRow(const uint8_t* b, const uint8_t* g, const uint8_t* r, const float* const* model,
                 int n, const ClassifyParams& p, uint8_t* fg_out, uint8_t* cls) {
  if (cls) {
    ClassifyRowImpl<true>(b, g, r, model, n, p, fg_out, cls);
  } else {
    ClassifyRowFast(b, g, r, model, n, p, fg_out);
  }
}

// 0/1 bytes -> bits, 64 pixels per word.
void PackRow(const uint8_t* fg, int n, uint64_t* bits) {
  const int words = (n + 63) / 64;
  for (int k = 0; k < words; ++k) {
    uint64_t w = 0;
    const int x0 = k * 64, x1 = std::min(n, x0 + 64);
    for (int x = x0; x < x1; ++x) w |= static_cast<uint64_t>(fg[x]) << (x - x0);
    bits[k] = w;
  }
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
      model->Pack(i);
    }
  }, tbb::simple_partitioner());
  seg->model_ = model;
  return seg;
}

float ColourDistortionSegmenter::EstimateGain(const cv::Mat& bgr) const {
  // Median brightness factor over a sparse grid: the global lighting change.
  // People and shadows cover a small share of the view, so the median is the room's.
  const Model& m = *model_;
  std::vector<float> alphas;
  alphas.reserve(static_cast<size_t>(width_ / 8 + 1) * (height_ / 8 + 1));
  for (int y = 4; y < height_; y += 8) {
    const uint8_t* row = bgr.ptr<uint8_t>(y);
    for (int x = 4; x < width_; x += 8) {
      const size_t i = static_cast<size_t>(y) * width_ + x;
      const float t = m.v[0][i] * row[3 * x] + m.v[1][i] * row[3 * x + 1] + m.v[2][i] * row[3 * x + 2];
      alphas.push_back(m.k[i] * t);
    }
  }
  const float g = Median(&alphas);
  return std::clamp(g, 0.05f, 20.0f);
}

Status ColourDistortionSegmenter::Segment(const cv::Mat& bgr, BitMask* mask, cv::Mat* classes) {
  if (bgr.type() != CV_8UC3) return InvalidArgumentError("segment: image is not 8-bit BGR");
  if (bgr.cols != width_ || bgr.rows != height_) {
    return InvalidArgumentError("segment: image is " + std::to_string(bgr.cols) + "x" +
                                std::to_string(bgr.rows) + ", the background model is " +
                                std::to_string(width_) + "x" + std::to_string(height_));
  }
  Model& m = *model_;
  gain_ = options_.compensate_gain ? EstimateGain(bgr) : 1.0f;
  const float inv_g = 1.0f / gain_;
  const float cd_t2 = options_.chroma_threshold * options_.chroma_threshold;
  const float lo = options_.brightness_low, hi = options_.brightness_high;
  const float smin = options_.shadow_min_ratio, hmax = options_.highlight_max_ratio;
  const float bleed = options_.bleed_brightness;
  const float cd_strong2 = cd_t2 * options_.chroma_strong_factor * options_.chroma_strong_factor;

  BitMask raw(width_, height_);
  if (classes) classes->create(height_, width_, CV_8UC1);
  ClassifyParams prm{inv_g, cd_t2, cd_strong2, lo, hi, smin, hmax, bleed};
  thread_local std::vector<uint8_t> planes, fg_row;
  planes.resize(3 * static_cast<size_t>(width_));
  fg_row.resize(static_cast<size_t>(width_) + 64);
  for (int y = 0; y < height_; ++y) {
    const uint8_t* p = bgr.ptr<uint8_t>(y);
    uint8_t* pb = planes.data();
    uint8_t* pg = pb + width_;
    uint8_t* pr = pg + width_;
    for (int x = 0; x < width_; ++x) {
      pb[x] = p[3 * x];
      pg[x] = p[3 * x + 1];
      pr[x] = p[3 * x + 2];
    }
    const size_t base = static_cast<size_t>(y) * width_;
    const float* model[8] = {&m.q[0][base], &m.q[1][base], &m.q[2][base], &m.v[0][base],
                             &m.v[1][base], &m.v[2][base], &m.k[base], &m.inv_a[base]};
    ClassifyRow(pb, pg, pr, model, width_, prm, fg_row.data(),
                classes ? classes->ptr<uint8_t>(y) : nullptr);
    PackRow(fg_row.data(), width_, raw.Row(y));
  }

  // Slow adaptation of pixels that are plain background (not shadow, not
  // person). Each frame updates every 32nd row, in turn, with up to 32x the
  // rate: re-packing a pixel costs a square root and divisions, so updating
  // every pixel every frame would cost as much as classifying it.
  if (options_.learning_rate > 0) {
    constexpr int kStride = 32;
    const int phase = m.frame_counter++ % kStride;
    const float rho = std::min(0.5f, kStride * options_.learning_rate);
    for (int y = phase; y < height_; y += kStride) {
      const uint8_t* p = bgr.ptr<uint8_t>(y);
      const uint64_t* bits = raw.Row(y);
      for (int x = 0; x < width_; ++x) {
        if ((bits[x >> 6] >> (x & 63)) & 1) continue;
        const size_t i = static_cast<size_t>(y) * width_ + x;
        const float t = m.v[0][i] * p[3 * x] + m.v[1][i] * p[3 * x + 1] + m.v[2][i] * p[3 * x + 2];
        const float an = (m.k[i] * t * inv_g - 1.0f) * m.inv_a[i];
        if (an < lo || an > hi) continue;
        for (int c = 0; c < 3; ++c) m.e[c][i] += rho * (p[3 * x + c] * inv_g - m.e[c][i]);
        m.Pack(i);
      }
    }
  }

  ApplyCleanUp(options_, &raw, mask);
  return OkStatus();
}

bool ColourDistortionSegmenter::ClassifyPixel(int x, int y) const {
  const Model& m = *model_;
  const size_t i = static_cast<size_t>(y) * width_ + x;
  const uint8_t* p = lazy_image_->ptr<uint8_t>(y) + 3 * x;
  const float i0 = p[0], i1 = p[1], i2 = p[2];
  const float t = m.v[0][i] * i0 + m.v[1][i] * i1 + m.v[2][i] * i2;
  const float cd2 = m.q[0][i] * i0 * i0 + m.q[1][i] * i1 * i1 + m.q[2][i] * i2 * i2 - t * t;
  const float ratio = m.k[i] * t / gain_;
  const float an = (ratio - 1.0f) * m.inv_a[i];
  const float cd_t2 = options_.chroma_threshold * options_.chroma_threshold;
  const float strong = cd_t2 * options_.chroma_strong_factor * options_.chroma_strong_factor;
  const bool same = an > -options_.bleed_brightness && an < options_.bleed_brightness;
  return cd2 > (same ? strong : cd_t2) || ratio < options_.shadow_min_ratio ||
         ratio > options_.highlight_max_ratio;
}

Status ColourDistortionSegmenter::BeginLazy(const cv::Mat& bgr) {
  if (bgr.type() != CV_8UC3 || bgr.cols != width_ || bgr.rows != height_) {
    return InvalidArgumentError("segment: image does not match the background model");
  }
  lazy_image_ = &bgr;
  gain_ = options_.compensate_gain ? EstimateGain(bgr) : 1.0f;
  lazy_done_.Reset(width_, height_);
  lazy_fg_.Reset(width_, height_);
  lazy_done3_.Reset(width_, height_);
  lazy_fg3_.Reset(width_, height_);
  // Stride-4 samples: 4 per 8x8 tile; a tile with a foreground sample, and its
  // 8 neighbours, may hold foreground.
  const int tx = tiles_x(), ty = tiles_y();
  std::vector<uint8_t> hit(static_cast<size_t>(tx) * ty, 0);
  for (int y = 2; y < height_; y += 4) {
    for (int x = 2; x < width_; x += 4) {
      if (Foreground(x, y)) hit[(y / 8) * tx + x / 8] = 1;
    }
  }
  coarse_tiles_.assign(hit.size(), 0);
  for (int j = 0; j < ty; ++j) {
    for (int i = 0; i < tx; ++i) {
      if (!hit[j * tx + i]) continue;
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int a = i + di, b = j + dj;
          if (a >= 0 && b >= 0 && a < tx && b < ty) coarse_tiles_[b * tx + a] = 1;
        }
    }
  }
  return OkStatus();
}

bool ColourDistortionSegmenter::Foreground(int x, int y) {
  uint64_t* done = lazy_done_.Row(y) + (x >> 6);
  uint64_t* fg = lazy_fg_.Row(y) + (x >> 6);
  const uint64_t bit = uint64_t{1} << (x & 63);
  if (std::atomic_ref<uint64_t>(*done).load(std::memory_order_acquire) & bit) {
    return std::atomic_ref<uint64_t>(*fg).load(std::memory_order_relaxed) & bit;
  }
  const bool f = ClassifyPixel(x, y);
  if (f) std::atomic_ref<uint64_t>(*fg).fetch_or(bit, std::memory_order_relaxed);
  std::atomic_ref<uint64_t>(*done).fetch_or(bit, std::memory_order_release);
  return f;
}

namespace {

// Memo lookup: 1 = foreground, 0 = background, -1 = not yet known.
inline int MemoGet(const BitMask& done, const BitMask& fg, uint32_t word, uint64_t bit) {
  uint64_t* d = const_cast<uint64_t*>(done.Row(0)) + word;
  if (!(std::atomic_ref<uint64_t>(*d).load(std::memory_order_acquire) & bit)) return -1;
  uint64_t* f = const_cast<uint64_t*>(fg.Row(0)) + word;
  return (std::atomic_ref<uint64_t>(*f).load(std::memory_order_relaxed) & bit) ? 1 : 0;
}

inline void MemoSet(BitMask& done, BitMask& fg, uint32_t word, uint64_t bit, bool value) {
  if (value) std::atomic_ref<uint64_t>(fg.Row(0)[word]).fetch_or(bit, std::memory_order_relaxed);
  std::atomic_ref<uint64_t>(done.Row(0)[word]).fetch_or(bit, std::memory_order_release);
}

}  // namespace

bool ColourDistortionSegmenter::ForegroundAt(uint32_t entry) {
  const uint32_t word = entry >> 6;
  const uint64_t bit = uint64_t{1} << (entry & 63);
  const int known = MemoGet(lazy_done_, lazy_fg_, word, bit);
  if (known >= 0) return known;
  const uint32_t wpr = static_cast<uint32_t>(lazy_done_.words_per_row());
  const int y = static_cast<int>(word / wpr);
  const int x = static_cast<int>((word - y * wpr) * 64 + (entry & 63));
  const bool f = ClassifyPixel(x, y);
  MemoSet(lazy_done_, lazy_fg_, word, bit, f);
  return f;
}

bool ColourDistortionSegmenter::DilatedForegroundAt(uint32_t entry) {
  const uint32_t word = entry >> 6;
  const uint64_t bit = uint64_t{1} << (entry & 63);
  const int known = MemoGet(lazy_done3_, lazy_fg3_, word, bit);
  if (known >= 0) return known;
  const uint32_t wpr = static_cast<uint32_t>(lazy_done_.words_per_row());
  const int y = static_cast<int>(word / wpr);
  const int x = static_cast<int>((word - y * wpr) * 64 + (entry & 63));
  bool f = Foreground(x, y);
  for (int dy = -1; dy <= 1 && !f; ++dy) {
    for (int dx = -1; dx <= 1 && !f; ++dx) {
      const int xx = x + dx, yy = y + dy;
      if ((dx || dy) && xx >= 0 && yy >= 0 && xx < width_ && yy < height_) f = Foreground(xx, yy);
    }
  }
  MemoSet(lazy_done3_, lazy_fg3_, word, bit, f);
  return f;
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

// ------------------------------- clean-up ---------------------------------

namespace {

// Adds one bit-plane into a 4-bit bit-sliced counter (counts up to 15).
inline void AddBit(uint64_t b, uint64_t& c0, uint64_t& c1, uint64_t& c2, uint64_t& c3) {
  const uint64_t k0 = c0 & b;
  c0 ^= b;
  const uint64_t k1 = c1 & k0;
  c1 ^= k0;
  const uint64_t k2 = c2 & k1;
  c2 ^= k1;
  c3 |= k2;
}

}  // namespace

namespace {

// Counts, for 64 pixels at a time, how many of the 3x3 neighbourhood (centre
// included or not) are set, as a 4-bit bit-sliced counter, and lets `rule`
// turn (centre, counter bits) into the output word.
template <typename Rule>
void Neighbourhood3x3(const BitMask& in, bool count_centre, Rule rule, BitMask* out) {
  const int w = in.width(), h = in.height(), nw = in.words_per_row();
  out->Reset(w, h);
  const uint64_t last_mask = (w % 64) ? ((uint64_t{1} << (w % 64)) - 1) : ~uint64_t{0};
  for (int y = 0; y < h; ++y) {
    const uint64_t* rows[3] = {y > 0 ? in.Row(y - 1) : nullptr, in.Row(y),
                               y + 1 < h ? in.Row(y + 1) : nullptr};
    uint64_t* dst = out->Row(y);
    for (int k = 0; k < nw; ++k) {
      uint64_t c0 = 0, c1 = 0, c2 = 0, c3 = 0;
      for (int r = 0; r < 3; ++r) {
        if (!rows[r]) continue;
        const uint64_t mid = rows[r][k];
        const uint64_t prev = k > 0 ? rows[r][k - 1] : 0;
        const uint64_t next = k + 1 < nw ? rows[r][k + 1] : 0;
        if (r != 1 || count_centre) AddBit(mid, c0, c1, c2, c3);
        AddBit((mid << 1) | (prev >> 63), c0, c1, c2, c3);  // neighbour at x-1
        AddBit((mid >> 1) | (next << 63), c0, c1, c2, c3);  // neighbour at x+1
      }
      uint64_t v = rule(rows[1][k], c0, c1, c2, c3);
      if (k == nw - 1) v &= last_mask;
      dst[k] = v;
    }
  }
}

}  // namespace

void MajorityFilter3x3(const BitMask& in, BitMask* out) {
  // count >= 5 of 9  <=>  c3 | (c2 & (c1 | c0))
  Neighbourhood3x3(in, true, [](uint64_t, uint64_t c0, uint64_t c1, uint64_t c2,
                                uint64_t c3) { return c3 | (c2 & (c1 | c0)); }, out);
}

void SpeckleFilter3x3(const BitMask& in, BitMask* out) {
  // Keep set pixels with >= 2 of 8 neighbours set, set clear ones with >= 6.
  Neighbourhood3x3(in, false, [](uint64_t centre, uint64_t, uint64_t c1, uint64_t c2,
                                 uint64_t c3) {
    const uint64_t ge2 = c1 | c2 | c3, ge6 = c3 | (c2 & c1);
    return (centre & ge2) | (~centre & ge6);
  }, out);
}


void Dilate3x3(const BitMask& in, BitMask* out) {
  const int w = in.width(), h = in.height(), nw = in.words_per_row();
  out->Reset(w, h);
  const uint64_t last_mask = (w % 64) ? ((uint64_t{1} << (w % 64)) - 1) : ~uint64_t{0};
  std::vector<uint64_t> horiz(static_cast<size_t>(nw) * h);
  for (int y = 0; y < h; ++y) {
    const uint64_t* r = in.Row(y);
    for (int k = 0; k < nw; ++k) {
      const uint64_t prev = k > 0 ? r[k - 1] : 0, next = k + 1 < nw ? r[k + 1] : 0;
      horiz[static_cast<size_t>(y) * nw + k] =
          r[k] | (r[k] << 1) | (prev >> 63) | (r[k] >> 1) | (next << 63);
    }
  }
  for (int y = 0; y < h; ++y) {
    uint64_t* dst = out->Row(y);
    for (int k = 0; k < nw; ++k) {
      uint64_t v = horiz[static_cast<size_t>(y) * nw + k];
      if (y > 0) v |= horiz[static_cast<size_t>(y - 1) * nw + k];
      if (y + 1 < h) v |= horiz[static_cast<size_t>(y + 1) * nw + k];
      if (k == nw - 1) v &= last_mask;
      dst[k] = v;
    }
  }
}

void CleanBlobs(BitMask* mask, int min_blob, int max_hole) {
  cv::Mat m = mask->ToMat();
  cv::Mat labels, stats, centroids;
  if (min_blob > 0) {
    const int n = cv::connectedComponentsWithStats(m, labels, stats, centroids, 8, CV_32S);
    for (int y = 0; y < m.rows; ++y) {
      const int* l = labels.ptr<int>(y);
      uint8_t* r = m.ptr<uint8_t>(y);
      for (int x = 0; x < m.cols; ++x) {
        if (l[x] > 0 && l[x] < n && stats.at<int>(l[x], cv::CC_STAT_AREA) < min_blob) r[x] = 0;
      }
    }
  }
  if (max_hole > 0) {
    cv::Mat inv = m == 0;
    const int n = cv::connectedComponentsWithStats(inv, labels, stats, centroids, 4, CV_32S);
    for (int y = 0; y < m.rows; ++y) {
      const int* l = labels.ptr<int>(y);
      uint8_t* r = m.ptr<uint8_t>(y);
      for (int x = 0; x < m.cols; ++x) {
        if (l[x] > 0 && l[x] < n && stats.at<int>(l[x], cv::CC_STAT_AREA) < max_hole) r[x] = 255;
      }
    }
  }
  *mask = BitMask::FromMat(m);
}

Status SegmentViews(const std::vector<Segmenter*>& segmenters, const std::vector<cv::Mat>& images,
                    std::vector<BitMask>* masks) {
  if (segmenters.size() != images.size()) {
    return InvalidArgumentError("segment: " + std::to_string(images.size()) + " images for " +
                                std::to_string(segmenters.size()) + " cameras");
  }
  masks->resize(images.size());
  std::mutex mu;
  Status first;
  tbb::parallel_for(size_t{0}, images.size(), [&](size_t v) {
    Status s = segmenters[v]->Segment(images[v], &(*masks)[v], nullptr);
    if (!s.ok()) {
      std::lock_guard<std::mutex> lock(mu);
      if (first.ok()) first = s.WithPrefix("view " + std::to_string(v));
    }
  });
  return first;
}

}  // namespace voxcap
