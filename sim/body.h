// The studio's body model: capsules per bone, with radii scaled by the person's
// height and build, and clothing colours per body part. It is what the renderer
// draws and what the ground-truth voxels are carved from.
//
//   std::vector<Capsule> body = BuildBody(points, BodyShape{Build::kAverage, 1.75});
//   bool inside = InsideBody(body, p);
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"
#include "sim/mocap.h"

namespace voxcap {

enum class Build { kSlim, kAverage, kHeavy };
StatusOr<Build> ParseBuild(const std::string& s);
const char* BuildName(Build b);

enum BodyPart : uint8_t {
  kPartHead,
  kPartHair,
  kPartNeck,
  kPartTorso,
  kPartUpperArm,
  kPartForearm,
  kPartHand,
  kPartHips,
  kPartThigh,
  kPartShin,
  kPartFoot,
  kNumBodyParts
};

struct Capsule {
  Eigen::Vector3f a, b;  // segment end points, metres
  float radius = 0;
  BodyPart part = kPartTorso;
};

struct BodyShape {
  Build build = Build::kAverage;
  double height_m = 1.75;  // used to scale radii
};

// Colours are linear RGB in [0, 1].
struct Clothing {
  Eigen::Vector3f skin{0.80f, 0.60f, 0.48f};
  Eigen::Vector3f hair{0.15f, 0.10f, 0.07f};
  Eigen::Vector3f shirt{0.20f, 0.35f, 0.75f};
  Eigen::Vector3f pants{0.25f, 0.25f, 0.30f};
  Eigen::Vector3f shoes{0.10f, 0.10f, 0.10f};
  bool long_sleeves = false;
  Eigen::Vector3f PartColour(BodyPart part) const;
};

std::vector<Capsule> BuildBody(const BodyPoints& p, const BodyShape& shape);

// Signed depth of a point inside a capsule (radius - distance to the segment).
float CapsuleDepth(const Capsule& c, const Eigen::Vector3f& p);
// Largest depth over the body; > 0 means inside.
float BodyDepth(const std::vector<Capsule>& body, const Eigen::Vector3f& p);
inline bool InsideBody(const std::vector<Capsule>& body, const Eigen::Vector3f& p) {
  return BodyDepth(body, p) > 0;
}

// Nearest ray parameter t > 0 with |o + t d - segment| = r (d unit length), or -1.
float IntersectCapsule(const Capsule& c, const Eigen::Vector3f& o, const Eigen::Vector3f& d);
// Outward unit normal of the capsule surface at a point on it.
Eigen::Vector3f CapsuleNormal(const Capsule& c, const Eigen::Vector3f& p);

}  // namespace voxcap
