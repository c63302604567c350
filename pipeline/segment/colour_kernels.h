// The colour-distortion segmenter's per-pixel kernels (internal to
// voxcap_segment): the half-float model planes, the classification rule,
// its scalar and AVX2 spans (chosen once at run time) and the background
// update. Split from segmenter.cc so the model logic and the vector code
// read apart; both paths give bit-identical answers (-ffp-contract=off).
#pragma once

#include <bit>
#include <cstdint>
#include <vector>

namespace voxcap::segment_kernels {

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

struct ClassifyParams {
  float inv_g, cd_t2, cd_strong2, lo, hi, smin, hmax, bleed;
  // Clipping: a channel at or above `clip_level` where the background is
  // expected at or above `clip_expect` (gain included) says nothing, the
  // camera clipped it; such a pixel is background (0 = the rule is off).
  float clip_level, clip_expect;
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
  // Expected channel c: g E_c = g u_c / (k s_c); compared without dividing.
  const float kg = HalfToFloat(m[6][x]) * p.clip_expect * p.inv_g;
  const float level = p.clip_level > 0 ? p.clip_level : 1e9f;
  const bool clipped = (px[0] >= level && u0 >= kg * HalfToFloat(m[0][x])) |
                       (px[1] >= level && u1 >= kg * HalfToFloat(m[1][x])) |
                       (px[2] >= level && u2 >= kg * HalfToFloat(m[2][x]));
  if (clipped && an_out) *an_out = 0;  // neither shadow nor highlight: unknown, left as background
  return !clipped && ((cd2 > thr) | (ratio < p.smin) | (ratio > p.hmax));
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

// Foreground bits, and (when `amb` is not null) the bits of pixels the rule
// leaves background but calls shadow or highlight: brightness outside
// [lo, hi] with the background's chroma (the texture cue's candidates).
using SpanKernel = void (*)(const uint8_t* bgr, Planes, int n, const ClassifyParams&, uint8_t* bits,
                            uint8_t* amb);
using AlphaKernel = void (*)(const uint8_t*, Planes, int, float*);
using UpdateKernel = void (*)(const uint8_t*, const uint8_t*, int, const UpdatePlanes&,
                              const UpdateParams&);

// Chosen once at run time, so binaries stay portable to CPUs without AVX2.
SpanKernel ClassifySpan();
AlphaKernel AlphaSpan();
UpdateKernel UpdateRow();

// The slow path that also reports each pixel's class (tests, evaluation).
void ClassifyRowClasses(const uint8_t* bgr, Planes m, int n, const ClassifyParams& p,
                        uint8_t* bits, uint8_t* cls);

// The median (the upper one of an even count; 1 for none), reordering `v`.
float Median(std::vector<float>* v);
// Median of values that cluster near 1 (brightness factors).
float MedianNearOne(std::vector<float>* v);

}  // namespace voxcap::segment_kernels
