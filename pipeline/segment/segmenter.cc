#include "pipeline/segment/segmenter.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <mutex>

#if defined(__x86_64__)
#include <cpuid.h>
#include <immintrin.h>
#endif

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

namespace {

// IEEE half <-> float, round to nearest even: the same results as the F16C
// instructions the vector kernels use, so both paths read identical models.
inline float HalfToFloat(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1f, man = h & 0x3ffu;
  uint32_t bits;
  if (exp == 0) {
    if (man == 0) {
      bits = sign;
    } else {  // subnormal: normalise
      int e = -1;
      uint32_t m = man;
      do {
        ++e;
        m <<= 1;
      } while (!(m & 0x400u));
      bits = sign | ((112u - e) << 23) | ((m & 0x3ffu) << 13);
    }
  } else if (exp == 31) {
    bits = sign | 0x7f800000u | (man << 13);
  } else {
    bits = sign | ((exp + 112u) << 23) | (man << 13);
  }
  return std::bit_cast<float>(bits);
}

inline uint16_t FloatToHalf(float f) {
  const uint32_t x = std::bit_cast<uint32_t>(f);
  const uint32_t sign = (x >> 16) & 0x8000u;
  const uint32_t ax = x & 0x7fffffffu;
  if (ax >= 0x7f800000u) return static_cast<uint16_t>(sign | 0x7c00u | (ax > 0x7f800000u ? 0x200u : 0));
  if (ax >= 0x477ff000u) return static_cast<uint16_t>(sign | 0x7c00u);  // rounds to infinity
  if (ax < 0x38800000u) {  // below the smallest normal half: subnormal or zero
    if (ax < 0x33000000u) return static_cast<uint16_t>(sign);
    const uint32_t e = ax >> 23, m = (ax & 0x7fffffu) | 0x800000u;
    const uint32_t shift = 126 - e;  // 14..24
    uint32_t h = m >> shift;
    const uint32_t rem = m & ((1u << shift) - 1), half = 1u << (shift - 1);
    if (rem > half || (rem == half && (h & 1))) ++h;
    return static_cast<uint16_t>(sign | h);
  }
  uint32_t h = ((ax - 0x38000000u) >> 13);
  const uint32_t rem = ax & 0x1fffu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1))) ++h;
  return static_cast<uint16_t>(sign | h);
}

}  // namespace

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

using Planes = const uint16_t* const*;  // the 8 packed half planes, see Model

// The rule for one pixel. The vector kernel below evaluates the same
// expressions in the same order on the same (exactly converted) inputs, with
// no fused multiply-adds (the library builds with -ffp-contract=off), so both
// give bit-identical answers.
inline bool ClassifyOne(const uint8_t* px, Planes m, int x, const ClassifyParams& p,
                        float* an_out) {
  const float j0 = HalfToFloat(m[0][x]) * px[0], j1 = HalfToFloat(m[1][x]) * px[1];
  const float j2 = HalfToFloat(m[2][x]) * px[2];
  const float u0 = HalfToFloat(m[3][x]), u1 = HalfToFloat(m[4][x]), u2 = HalfToFloat(m[5][x]);
  const float t = u0 * j0 + u1 * j1 + u2 * j2;
  const float r0 = j0 - t * u0, r1 = j1 - t * u1, r2 = j2 - t * u2;
  const float cd2 = r0 * r0 + r1 * r1 + r2 * r2;
  const float ratio = HalfToFloat(m[6][x]) * t * p.inv_g;
  const float an = (ratio - 1.0f) * HalfToFloat(m[7][x]);
  const bool same = an > -p.bleed && an < p.bleed;
  const float thr = same ? p.cd_strong2 : p.cd_t2;
  if (an_out) *an_out = an;
  return (cd2 > thr) | (ratio < p.smin) | (ratio > p.hmax);
}

// Classifies n interleaved BGR pixels into packed bits: byte k of `bits`
// holds pixels 8k..8k+7 (the BitMask row layout, little-endian), a partial
// last byte has its unused high bits clear.
void ClassifySpanScalar(const uint8_t* bgr, Planes m, int n, const ClassifyParams& p,
                        uint8_t* bits) {
  for (int x0 = 0; x0 < n; x0 += 8) {
    unsigned byte = 0;
    const int x1 = std::min(n, x0 + 8);
    for (int x = x0; x < x1; ++x) {
      byte |= static_cast<unsigned>(ClassifyOne(bgr + 3 * x, m, x, p, nullptr)) << (x - x0);
    }
    bits[x0 / 8] = static_cast<uint8_t>(byte);
  }
}

// Brightness factors alpha = k t of n pixels (the gain estimate's input).
void AlphaSpanScalar(const uint8_t* bgr, Planes m, int n, float* out) {
  for (int x = 0; x < n; ++x) {
    const uint8_t* px = bgr + 3 * x;
    const float j0 = HalfToFloat(m[0][x]) * px[0], j1 = HalfToFloat(m[1][x]) * px[1];
    const float j2 = HalfToFloat(m[2][x]) * px[2];
    const float t = HalfToFloat(m[3][x]) * j0 + HalfToFloat(m[4][x]) * j1 + HalfToFloat(m[5][x]) * j2;
    out[x] = HalfToFloat(m[6][x]) * t;
  }
}

// Median of values that cluster near 1 (brightness factors): a histogram over
// [0, 4) finds the median's bin, nth_element within that bin the exact value.
// Three times cheaper than nth_element over all of them.
float MedianNearOne(std::vector<float>* v) {
  if (v->empty()) return 1.0f;
  constexpr int kBins = 4096;
  constexpr float kScale = kBins / 4.0f;
  thread_local std::vector<uint32_t> hist;  // per frame and view: no allocation
  hist.assign(kBins + 1, 0);
  for (float a : *v) {
    const float c = std::clamp(a * kScale, 0.0f, static_cast<float>(kBins));
    ++hist[static_cast<int>(c)];
  }
  const size_t rank = v->size() / 2;
  size_t below = 0;
  int bin = 0;
  while (below + hist[bin] <= rank) below += hist[bin++];
  if (bin == kBins) return Median(v);  // the median is above 4: rare, do it the slow way
  std::vector<float> in_bin;
  in_bin.reserve(hist[bin]);
  for (float a : *v) {
    if (static_cast<int>(std::clamp(a * kScale, 0.0f, static_cast<float>(kBins))) == bin) {
      in_bin.push_back(a);
    }
  }
  auto mid = in_bin.begin() + (rank - below);
  std::nth_element(in_bin.begin(), mid, in_bin.end());
  return *mid;
}

// The background update of one row: pixels that are background (not in
// `fg_bits`, brightness within [lo, hi]) move their mean a step rho towards
// the gain-corrected colour, and their packed u and k are recomputed (s and
// 1/a depend on the spreads only). Same formulas as Model::Pack.
struct UpdatePlanes {
  float* e[3];
  const float* is[3];
  const float* inv_b;
  const uint16_t* packed[8];
  uint16_t* u[3];
  uint16_t* k;
};

struct UpdateParams {
  float rho, inv_g, lo, hi;
};

void UpdateRowScalar(const uint8_t* bgr, const uint8_t* fg_bits, int n, const UpdatePlanes& m,
                     const UpdateParams& p) {
  ClassifyParams cp{};
  cp.inv_g = p.inv_g;
  for (int x = 0; x < n; ++x) {
    if ((fg_bits[x >> 3] >> (x & 7)) & 1) continue;
    const uint8_t* px = bgr + 3 * x;
    float an = 0;
    ClassifyOne(px, m.packed, x, cp, &an);
    if (an < p.lo || an > p.hi) continue;
    float mm[3], d = 0;
    for (int c = 0; c < 3; ++c) {
      m.e[c][x] += p.rho * (px[c] * p.inv_g - m.e[c][x]);
      mm[c] = m.e[c][x] * m.is[c][x];
      d += mm[c] * mm[c];
    }
    const float norm = std::sqrt(std::max(d, 1e-12f));
    for (int c = 0; c < 3; ++c) m.u[c][x] = FloatToHalf(mm[c] / norm);
    *(m.k + x) = FloatToHalf(std::min(1.0f / (norm * m.inv_b[x]), 60000.0f));
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
#define VOXCAP_AVX2 __attribute__((target("avx2,f16c")))

VOXCAP_AVX2 inline __m256 BytesToFloats(__m128i v) {
  return _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(v));
}
VOXCAP_AVX2 inline __m256 LoadHalves(const uint16_t* p) {
  return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
}
VOXCAP_AVX2 inline void StoreHalves(uint16_t* p, __m256 v) {
  _mm_storeu_si128(reinterpret_cast<__m128i*>(p), _mm256_cvtps_ph(v, _MM_FROUND_TO_NEAREST_INT));
}

// B, G and R of 8 interleaved pixels (24 bytes, read as 16 + 8) as floats.
VOXCAP_AVX2 inline void LoadBgr8(const uint8_t* s, __m256 out[3]) {
  const __m128i lo = _mm_loadu_si128(reinterpret_cast<const __m128i*>(s));
  const __m128i hi = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(s + 16));
  const __m128i b_lo = _mm_setr_epi8(0, 3, 6, 9, 12, 15, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
  const __m128i b_hi = _mm_setr_epi8(-1, -1, -1, -1, -1, -1, 2, 5, -1, -1, -1, -1, -1, -1, -1, -1);
  const __m128i g_lo = _mm_setr_epi8(1, 4, 7, 10, 13, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
  const __m128i g_hi = _mm_setr_epi8(-1, -1, -1, -1, -1, 0, 3, 6, -1, -1, -1, -1, -1, -1, -1, -1);
  const __m128i r_lo = _mm_setr_epi8(2, 5, 8, 11, 14, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
  const __m128i r_hi = _mm_setr_epi8(-1, -1, -1, -1, -1, 1, 4, 7, -1, -1, -1, -1, -1, -1, -1, -1);
  out[0] = BytesToFloats(_mm_or_si128(_mm_shuffle_epi8(lo, b_lo), _mm_shuffle_epi8(hi, b_hi)));
  out[1] = BytesToFloats(_mm_or_si128(_mm_shuffle_epi8(lo, g_lo), _mm_shuffle_epi8(hi, g_hi)));
  out[2] = BytesToFloats(_mm_or_si128(_mm_shuffle_epi8(lo, r_lo), _mm_shuffle_epi8(hi, r_hi)));
}

// t, the chroma distortion^2 and the normalised brightness of 8 pixels (as ClassifyOne).
VOXCAP_AVX2 inline void Distortions8(const uint8_t* bgr, Planes m, int x, __m256 inv_g,
                                     __m256* t_out, __m256* cd2_out, __m256* ratio_out,
                                     __m256* an_out) {
  __m256 in[3];
  LoadBgr8(bgr + 3 * x, in);
  const __m256 j0 = _mm256_mul_ps(LoadHalves(m[0] + x), in[0]);
  const __m256 j1 = _mm256_mul_ps(LoadHalves(m[1] + x), in[1]);
  const __m256 j2 = _mm256_mul_ps(LoadHalves(m[2] + x), in[2]);
  const __m256 u0 = LoadHalves(m[3] + x), u1 = LoadHalves(m[4] + x), u2 = LoadHalves(m[5] + x);
  const __m256 t = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(u0, j0), _mm256_mul_ps(u1, j1)),
                                 _mm256_mul_ps(u2, j2));
  const __m256 r0 = _mm256_sub_ps(j0, _mm256_mul_ps(t, u0));
  const __m256 r1 = _mm256_sub_ps(j1, _mm256_mul_ps(t, u1));
  const __m256 r2 = _mm256_sub_ps(j2, _mm256_mul_ps(t, u2));
  *cd2_out = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(r0, r0), _mm256_mul_ps(r1, r1)),
                           _mm256_mul_ps(r2, r2));
  const __m256 ratio = _mm256_mul_ps(_mm256_mul_ps(LoadHalves(m[6] + x), t), inv_g);
  *ratio_out = ratio;
  *an_out = _mm256_mul_ps(_mm256_sub_ps(ratio, _mm256_set1_ps(1.0f)), LoadHalves(m[7] + x));
  *t_out = t;
}

VOXCAP_AVX2 void AlphaSpanAvx2(const uint8_t* bgr, Planes m, int n, float* out) {
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    __m256 t, cd2, ratio, an;
    Distortions8(bgr, m, x, _mm256_set1_ps(1.0f), &t, &cd2, &ratio, &an);
    _mm256_storeu_ps(out + x, ratio);
  }
  if (x < n) {
    const uint16_t* rest[8];
    for (int c = 0; c < 8; ++c) rest[c] = m[c] + x;
    AlphaSpanScalar(bgr + 3 * x, rest, n - x, out + x);
  }
}

// Hand-written AVX2 rather than left to the auto-vectoriser: gcc 12 turned the
// scalar rule into branchy scalar code (the ternary and the bool ORs), at
// ~5 ns a pixel. Here 8 pixels go through at once, straight from the
// interleaved decoder output, and come out as one mask byte.
VOXCAP_AVX2 void ClassifySpanAvx2(const uint8_t* bgr, Planes m, int n, const ClassifyParams& p,
                                  uint8_t* bits) {
  const __m256 inv_g = _mm256_set1_ps(p.inv_g);
  const __m256 bleed = _mm256_set1_ps(p.bleed), nbleed = _mm256_set1_ps(-p.bleed);
  const __m256 cd_t2 = _mm256_set1_ps(p.cd_t2), cd_strong2 = _mm256_set1_ps(p.cd_strong2);
  const __m256 smin = _mm256_set1_ps(p.smin), hmax = _mm256_set1_ps(p.hmax);
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    __m256 t, cd2, ratio, an;
    Distortions8(bgr, m, x, inv_g, &t, &cd2, &ratio, &an);
    const __m256 same = _mm256_and_ps(_mm256_cmp_ps(an, nbleed, _CMP_GT_OQ),
                                      _mm256_cmp_ps(an, bleed, _CMP_LT_OQ));
    const __m256 thr = _mm256_blendv_ps(cd_t2, cd_strong2, same);
    const __m256 fg = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(cd2, thr, _CMP_GT_OQ),
                                                _mm256_cmp_ps(ratio, smin, _CMP_LT_OQ)),
                                   _mm256_cmp_ps(ratio, hmax, _CMP_GT_OQ));
    bits[x / 8] = static_cast<uint8_t>(_mm256_movemask_ps(fg));
  }
  if (x < n) {
    const uint16_t* rest[8];
    for (int c = 0; c < 8; ++c) rest[c] = m[c] + x;
    ClassifySpanScalar(bgr + 3 * x, rest, n - x, p, bits + x / 8);
  }
}

// The update, 8 pixels at a time, masked: scalar it cost more than
// classifying the whole frame (a square root and divisions a pixel).
VOXCAP_AVX2 void UpdateRowAvx2(const uint8_t* bgr, const uint8_t* fg_bits, int n,
                               const UpdatePlanes& m, const UpdateParams& p) {
  const __m256 rho = _mm256_set1_ps(p.rho), inv_g = _mm256_set1_ps(p.inv_g);
  const __m256 lo = _mm256_set1_ps(p.lo), hi = _mm256_set1_ps(p.hi);
  const __m256 one = _mm256_set1_ps(1.0f), tiny = _mm256_set1_ps(1e-12f);
  const __m256 kmax = _mm256_set1_ps(60000.0f);
  const __m256i bit_of_lane = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    const unsigned fg = fg_bits[x / 8];
    if (fg == 0xff) continue;
    __m256 t, cd2, ratio, an;
    Distortions8(bgr, m.packed, x, inv_g, &t, &cd2, &ratio, &an);
    const __m256i fg_lanes = _mm256_cmpeq_epi32(
        _mm256_and_si256(_mm256_set1_epi32(static_cast<int>(fg)), bit_of_lane), bit_of_lane);
    const __m256 upd = _mm256_andnot_ps(
        _mm256_castsi256_ps(fg_lanes),
        _mm256_and_ps(_mm256_cmp_ps(an, lo, _CMP_GE_OQ), _mm256_cmp_ps(an, hi, _CMP_LE_OQ)));
    if (_mm256_movemask_ps(upd) == 0) continue;
    __m256 in[3], mm[3];
    LoadBgr8(bgr + 3 * x, in);
    __m256 d = _mm256_setzero_ps();
    for (int c = 0; c < 3; ++c) {
      __m256 e = _mm256_loadu_ps(m.e[c] + x);
      const __m256 step = _mm256_mul_ps(rho, _mm256_sub_ps(_mm256_mul_ps(in[c], inv_g), e));
      e = _mm256_blendv_ps(e, _mm256_add_ps(e, step), upd);
      _mm256_storeu_ps(m.e[c] + x, e);
      mm[c] = _mm256_mul_ps(e, _mm256_loadu_ps(m.is[c] + x));
      d = _mm256_add_ps(d, _mm256_mul_ps(mm[c], mm[c]));
    }
    const __m256 norm = _mm256_sqrt_ps(_mm256_max_ps(d, tiny));
    for (int c = 0; c < 3; ++c) {
      const __m256 old = LoadHalves(m.u[c] + x);
      StoreHalves(m.u[c] + x, _mm256_blendv_ps(old, _mm256_div_ps(mm[c], norm), upd));
    }
    const __m256 k = _mm256_min_ps(
        _mm256_div_ps(one, _mm256_mul_ps(norm, _mm256_loadu_ps(m.inv_b + x))), kmax);
    StoreHalves(m.k + x, _mm256_blendv_ps(LoadHalves(m.k + x), k, upd));
  }
  if (x < n) {
    UpdatePlanes rest = m;
    for (int c = 0; c < 3; ++c) rest.e[c] += x, rest.is[c] += x, rest.u[c] += x;
    for (auto& plane : rest.packed) plane += x;
    rest.inv_b += x, rest.k += x;
    UpdateRowScalar(bgr + 3 * x, fg_bits + x / 8, n - x, rest, p);
  }
}
#endif

bool HasAvx2() {
#if defined(__x86_64__) && defined(__GNUC__)
  // F16C from CPUID leaf 1 (ECX bit 29): clang 14's __builtin_cpu_supports
  // does not know "f16c".
  static const bool yes = [] {
    unsigned a = 0, b = 0, c = 0, d = 0;
    return __builtin_cpu_supports("avx2") && __get_cpuid(1, &a, &b, &c, &d) && (c & (1u << 29)) != 0;
  }();
  return yes;
#else
  return false;
#endif
}

using SpanKernel = void (*)(const uint8_t*, Planes, int, const ClassifyParams&, uint8_t*);
using AlphaKernel = void (*)(const uint8_t*, Planes, int, float*);
using UpdateKernel = void (*)(const uint8_t*, const uint8_t*, int, const UpdatePlanes&,
                              const UpdateParams&);

// Chosen once at run time, so binaries stay portable to CPUs without AVX2.
SpanKernel ClassifySpan() {
#if defined(__x86_64__) && defined(__GNUC__)
  if (HasAvx2()) return &ClassifySpanAvx2;
#endif
  return &ClassifySpanScalar;
}

AlphaKernel AlphaSpan() {
#if defined(__x86_64__) && defined(__GNUC__)
  if (HasAvx2()) return &AlphaSpanAvx2;
#endif
  return &AlphaSpanScalar;
}

UpdateKernel UpdateRow() {
#if defined(__x86_64__) && defined(__GNUC__)
  if (HasAvx2()) return &UpdateRowAvx2;
#endif
  return &UpdateRowScalar;
}

// The slow path that also reports each pixel's class (tests, evaluation).
void ClassifyRowClasses(const uint8_t* bgr, Planes m, int n, const ClassifyParams& p,
                        uint8_t* bits, uint8_t* cls) {
  for (int x0 = 0; x0 < n; x0 += 8) {
    unsigned byte = 0;
    for (int x = x0; x < std::min(n, x0 + 8); ++x) {
      float an = 0;
      const bool fg = ClassifyOne(bgr + 3 * x, m, x, p, &an);
      byte |= static_cast<unsigned>(fg) << (x - x0);
      cls[x] = fg ? kClassForeground
                  : (an < p.lo ? kClassShadow : (an > p.hi ? kClassHighlight : kClassBackground));
    }
    bits[x0 / 8] = static_cast<uint8_t>(byte);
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
  thread_local std::vector<uint8_t> bits;
  bits.assign((ns + 7) / 8, 0);
  const uint16_t* planes[8];
  m.SamplePlanes(0, planes);
  ClassifySpan()(samples.data(), planes, static_cast<int>(ns), prm, bits.data());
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
  if (classes) classes->create(height_, width_, CV_8UC1);
  const SpanKernel classify = ClassifySpan();
  for (int y = 0; y < height_; ++y) {
    const uint8_t* px = bgr.ptr<uint8_t>(y);
    uint8_t* bits = reinterpret_cast<uint8_t*>(raw.Row(y));
    const uint16_t* planes[8];
    m.Planes(static_cast<size_t>(y) * width_, planes);
    if (classes) {
      ClassifyRowClasses(px, planes, width_, prm, bits, classes->ptr<uint8_t>(y));
    } else if (!sparse || y % kStride == phase) {
      classify(px, planes, width_, prm, bits);  // rows the update reads are classified whole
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
        classify(px + 3 * x0, span, x1 - x0, prm, bits + a);
        a = b;
      }
    }
  }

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
  const bool empty_is_empty = rule(0, 0, 0, 0, 0) == 0;
  for (int y = 0; y < h; ++y) {
    const uint64_t* rows[3] = {y > 0 ? in.Row(y - 1) : nullptr, in.Row(y),
                               y + 1 < h ? in.Row(y + 1) : nullptr};
    uint64_t* dst = out->Row(y);
    for (int k = 0; k < nw; ++k) {
      uint64_t any = 0;
      for (int r = 0; r < 3; ++r) {
        if (!rows[r]) continue;
        any |= rows[r][k] | (k > 0 ? rows[r][k - 1] >> 63 : 0) | (k + 1 < nw ? rows[r][k + 1] << 63 : 0);
      }
      if (!any && empty_is_empty) {  // masks are mostly empty: skip the counting
        dst[k] = 0;
        continue;
      }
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
