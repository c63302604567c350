#include "pipeline/segment/colour_kernels.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#if defined(__x86_64__)
#include <cpuid.h>
#include <immintrin.h>
#endif

#include "pipeline/segment/segmenter.h"  // the class codes

namespace voxcap::segment_kernels {

namespace {

// Classifies n interleaved BGR pixels into packed bits: byte k of `bits`
// holds pixels 8k..8k+7 (the BitMask row layout, little-endian), a partial
// last byte has its unused high bits clear.
void ClassifySpanScalar(const uint8_t* bgr, Planes m, int n, const ClassifyParams& p,
                        uint8_t* bits, uint8_t* amb) {
  for (int x0 = 0; x0 < n; x0 += 8) {
    unsigned byte = 0, amb_byte = 0;
    const int x1 = std::min(n, x0 + 8);
    for (int x = x0; x < x1; ++x) {
      float an = 0;
      const bool fg = ClassifyOne(bgr + 3 * x, m, x, p, &an);
      byte |= static_cast<unsigned>(fg) << (x - x0);
      amb_byte |= static_cast<unsigned>(!fg && (an < p.lo || an > p.hi)) << (x - x0);
    }
    bits[x0 / 8] = static_cast<uint8_t>(byte);
    if (amb) amb[x0 / 8] = static_cast<uint8_t>(amb_byte);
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
                                     __m256* an_out, __m256 in[3]) {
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
    __m256 in[3];
    Distortions8(bgr, m, x, _mm256_set1_ps(1.0f), &t, &cd2, &ratio, &an, in);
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
                                  uint8_t* bits, uint8_t* amb) {
  const __m256 inv_g = _mm256_set1_ps(p.inv_g);
  const __m256 bleed = _mm256_set1_ps(p.bleed), nbleed = _mm256_set1_ps(-p.bleed);
  const __m256 cd_t2 = _mm256_set1_ps(p.cd_t2), cd_strong2 = _mm256_set1_ps(p.cd_strong2);
  const __m256 smin = _mm256_set1_ps(p.smin), hmax = _mm256_set1_ps(p.hmax);
  const __m256 lo = _mm256_set1_ps(p.lo), hi = _mm256_set1_ps(p.hi);
  const __m256 level = _mm256_set1_ps(p.clip_level > 0 ? p.clip_level : 1e9f);
  const __m256 expect = _mm256_set1_ps(p.clip_expect), zero = _mm256_setzero_ps();
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    __m256 t, cd2, ratio, an;
    __m256 in[3];  // the pixels' B, G, R
    Distortions8(bgr, m, x, inv_g, &t, &cd2, &ratio, &an, in);
    // Clipped channels (as ClassifyOne): image at the clip level where the
    // background, gain included, is expected near it.
    const __m256 kg = _mm256_mul_ps(_mm256_mul_ps(LoadHalves(m[6] + x), expect), inv_g);
    __m256 clipped = zero;
    for (int c = 0; c < 3; ++c) {
      const __m256 near = _mm256_cmp_ps(LoadHalves(m[3 + c] + x), _mm256_mul_ps(kg, LoadHalves(m[c] + x)), _CMP_GE_OQ);
      clipped = _mm256_or_ps(clipped, _mm256_and_ps(_mm256_cmp_ps(in[c], level, _CMP_GE_OQ), near));
    }
    an = _mm256_andnot_ps(clipped, an);  // unknown: neither shadow nor highlight
    const __m256 same = _mm256_and_ps(_mm256_cmp_ps(an, nbleed, _CMP_GT_OQ),
                                      _mm256_cmp_ps(an, bleed, _CMP_LT_OQ));
    const __m256 thr = _mm256_blendv_ps(cd_t2, cd_strong2, same);
    const __m256 fg = _mm256_andnot_ps(
        clipped, _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(cd2, thr, _CMP_GT_OQ),
                                           _mm256_cmp_ps(ratio, smin, _CMP_LT_OQ)),
                              _mm256_cmp_ps(ratio, hmax, _CMP_GT_OQ)));
    bits[x / 8] = static_cast<uint8_t>(_mm256_movemask_ps(fg));
    if (amb) {
      const __m256 outside = _mm256_or_ps(_mm256_cmp_ps(an, lo, _CMP_LT_OQ), _mm256_cmp_ps(an, hi, _CMP_GT_OQ));
      amb[x / 8] = static_cast<uint8_t>(_mm256_movemask_ps(_mm256_andnot_ps(fg, outside)));
    }
  }
  if (x < n) {
    const uint16_t* rest[8];
    for (int c = 0; c < 8; ++c) rest[c] = m[c] + x;
    ClassifySpanScalar(bgr + 3 * x, rest, n - x, p, bits + x / 8, amb ? amb + x / 8 : nullptr);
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
    __m256 in[3], mm[3];
    Distortions8(bgr, m.packed, x, inv_g, &t, &cd2, &ratio, &an, in);
    const __m256i fg_lanes = _mm256_cmpeq_epi32(
        _mm256_and_si256(_mm256_set1_epi32(static_cast<int>(fg)), bit_of_lane), bit_of_lane);
    const __m256 upd = _mm256_andnot_ps(
        _mm256_castsi256_ps(fg_lanes),
        _mm256_and_ps(_mm256_cmp_ps(an, lo, _CMP_GE_OQ), _mm256_cmp_ps(an, hi, _CMP_LE_OQ)));
    if (_mm256_movemask_ps(upd) == 0) continue;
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

}  // namespace

float Median(std::vector<float>* v) {
  if (v->empty()) return 1.0f;
  auto mid = v->begin() + v->size() / 2;
  std::nth_element(v->begin(), mid, v->end());
  return *mid;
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

}  // namespace voxcap::segment_kernels
