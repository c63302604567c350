// The cylindrical histogram feature (Shimosaka et al. §4): a person's voxels voted
// into 18 angle x 8 height x 3 radius bins about the vertical axis through
// their centroid, normalised to sum 1 and stored square-rooted, so that the
// inner product of two features is their Bhattacharyya coefficient and
// ||a - b||^2 = 2 - 2 BC (so an L2 index ranks by BC).
//
// Normalisation: heights are divided by the person's standing height (bins
// span floor .. standing height; higher voxels go to the top bin), radii by the
// same height (bin edges at 0.09 H and 0.22 H: trunk core, trunk edge and limbs
// close to the body, limbs held away), and the voxel count by the sum.
//
// Layout: index = ring * 18 + angle bin, ring = height bin * 3 + radius bin.
// Angle bin 0 starts at world +x and bins run counter-clockwise about +z, so
// turning the person by +20 degrees moves every value one angle bin up.
//
//   CylinderFeature f;
//   ComputeCylinderFeature(points, /*floor_z=*/0, /*height_m=*/1.75f, &f);
//   int shift; float bc = BestShift(f.values.data(), entry, &shift);
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include <Eigen/Core>

namespace voxcap {

inline constexpr int kAngleBins = 18;
inline constexpr int kHeightBins = 8;
inline constexpr int kRadiusBins = 3;
inline constexpr int kRings = kHeightBins * kRadiusBins;
inline constexpr int kFeatureDims = kRings * kAngleBins;  // 432
// Rotation-invariant summary: per ring, the magnitudes of the first
// kHarmonics angular Fourier coefficients (k = 0 .. kHarmonics-1).
inline constexpr int kHarmonics = 6;
inline constexpr int kInvariantDims = kRings * kHarmonics;  // 144
inline constexpr float kRadiusEdge0 = 0.09f, kRadiusEdge1 = 0.22f;  // fractions of height

struct CylinderFeature {
  std::array<float, kFeatureDims> values{};  // sqrt of the normalised histogram
  Eigen::Vector2f axis{0, 0};                // centroid on the floor plane (m)
  int voxels = 0;
};

// `points` are voxel centres in metres (world, z up). An empty input gives an
// all-zero feature.
void ComputeCylinderFeature(std::span<const Eigen::Vector3f> points, float floor_z,
                            float height_m, CylinderFeature* out);

// The rotation-invariant summary of a feature (kInvariantDims floats). Scaled
// so that its L2 distance never exceeds the L2 distance between the two
// features at their best common rotation (Parseval), i.e. it is a lower bound.
void InvariantFeature(const float* sqrt_hist, float* out);

// Bhattacharyya coefficient of `a` against `b` turned by `shift` angle bins
// (b's bin k compared with a's bin k + shift).
float ShiftedBc(const float* a, const float* b, int shift);
// b given as bytes (value = byte / 255).
float ShiftedBc(const float* a, const uint8_t* b, int shift);
// The best shift of `b` against `a` and its coefficient. The shift is how far
// `a`'s person is turned (in angle bins, counter-clockwise) from `b`'s.
float BestShift(const float* a, const uint8_t* b, int* shift);

}  // namespace voxcap
