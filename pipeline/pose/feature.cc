#include "pipeline/pose/feature.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace voxcap {

void ComputeCylinderFeature(std::span<const Eigen::Vector3f> points, float floor_z,
                            float height_m, CylinderFeature* out) {
  out->values.fill(0);
  out->voxels = static_cast<int>(points.size());
  if (points.empty() || !(height_m > 0)) {
    out->axis.setZero();
    return;
  }
  Eigen::Vector2d sum(0, 0);
  for (const Eigen::Vector3f& p : points) sum += p.head<2>().cast<double>();
  const Eigen::Vector2f c = (sum / static_cast<double>(points.size())).cast<float>();
  out->axis = c;
  const float inv_h = kHeightBins / height_m;
  const float r0 = kRadiusEdge0 * height_m, r1 = kRadiusEdge1 * height_m;
  const float r0sq = r0 * r0, r1sq = r1 * r1;
  const float inv_angle = kAngleBins / (2 * std::numbers::pi_v<float>);
  std::array<uint32_t, kFeatureDims> count{};
  for (const Eigen::Vector3f& p : points) {
    const float dx = p.x() - c.x(), dy = p.y() - c.y();
    const int h = std::clamp(static_cast<int>((p.z() - floor_z) * inv_h), 0, kHeightBins - 1);
    const float rsq = dx * dx + dy * dy;
    const int r = rsq < r0sq ? 0 : (rsq < r1sq ? 1 : 2);
    float a = std::atan2(dy, dx);
    if (a < 0) a += 2 * std::numbers::pi_v<float>;
    const int ab = std::min(static_cast<int>(a * inv_angle), kAngleBins - 1);
    ++count[(h * kRadiusBins + r) * kAngleBins + ab];
  }
  const float inv_n = 1.0f / static_cast<float>(points.size());
  for (int i = 0; i < kFeatureDims; ++i) out->values[i] = std::sqrt(count[i] * inv_n);
}

void InvariantFeature(const float* sqrt_hist, float* out) {
  // |X_k| of the 18 angle values of each ring. Parseval: sum |x|^2 =
  // (1/N) sum_k |X_k|^2, and for real x, |X_k| = |X_{N-k}|, so k = 0 carries
  // weight 1/N and k = 1..N/2-1 weight 2/N. Dropping harmonics keeps a lower
  // bound; | |A| - |B| | <= |A - B| per coefficient makes it hold for any shift.
  static const auto kTables = [] {
    std::array<std::array<float, kAngleBins>, kHarmonics> cs{}, sn{};
    for (int k = 0; k < kHarmonics; ++k)
      for (int n = 0; n < kAngleBins; ++n) {
        const double w = 2 * std::numbers::pi * k * n / kAngleBins;
        cs[k][n] = static_cast<float>(std::cos(w));
        sn[k][n] = static_cast<float>(std::sin(w));
      }
    return std::pair(cs, sn);
  }();
  const auto& [cs, sn] = kTables;
  for (int ring = 0; ring < kRings; ++ring) {
    const float* x = sqrt_hist + ring * kAngleBins;
    for (int k = 0; k < kHarmonics; ++k) {
      float re = 0, im = 0;
      for (int n = 0; n < kAngleBins; ++n) {
        re += x[n] * cs[k][n];
        im += x[n] * sn[k][n];
      }
      const float weight = std::sqrt((k == 0 ? 1.0f : 2.0f) / kAngleBins);
      out[ring * kHarmonics + k] = weight * std::sqrt(re * re + im * im);
    }
  }
}

namespace {

template <typename B, typename Scale>
float ShiftedBcImpl(const float* a, const B* b, int shift, Scale scale) {
  shift = ((shift % kAngleBins) + kAngleBins) % kAngleBins;
  float sum = 0;
  for (int ring = 0; ring < kRings; ++ring) {
    const float* ar = a + ring * kAngleBins;
    const B* br = b + ring * kAngleBins;
    for (int k = 0; k < kAngleBins; ++k) {
      int ka = k + shift;
      if (ka >= kAngleBins) ka -= kAngleBins;
      sum += ar[ka] * static_cast<float>(br[k]);
    }
  }
  return sum * scale;
}

}  // namespace

float ShiftedBc(const float* a, const float* b, int shift) {
  return ShiftedBcImpl(a, b, shift, 1.0f);
}

float ShiftedBc(const float* a, const uint8_t* b, int shift) {
  return ShiftedBcImpl(a, b, shift, 1.0f / 255);
}

float BestShift(const float* a, const uint8_t* b, int* shift) {
  // All 18 circular correlations at once: for each ring, a doubled copy of a's
  // bins lets every shift read a contiguous window (vectorises cleanly).
  std::array<float, kAngleBins> acc{};
  float twice[2 * kAngleBins];
  for (int ring = 0; ring < kRings; ++ring) {
    const float* ar = a + ring * kAngleBins;
    std::copy(ar, ar + kAngleBins, twice);
    std::copy(ar, ar + kAngleBins, twice + kAngleBins);
    float bf[kAngleBins];
    for (int k = 0; k < kAngleBins; ++k) bf[k] = b[ring * kAngleBins + k];
    for (int s = 0; s < kAngleBins; ++s) {
      float sum = 0;
      for (int k = 0; k < kAngleBins; ++k) sum += twice[k + s] * bf[k];
      acc[s] += sum;
    }
  }
  const int best = static_cast<int>(std::max_element(acc.begin(), acc.end()) - acc.begin());
  *shift = best;
  return acc[best] / 255;
}

}  // namespace voxcap
