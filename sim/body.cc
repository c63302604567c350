#include "sim/body.h"

#include <algorithm>
#include <cmath>

namespace voxcap {

StatusOr<Build> ParseBuild(const std::string& s) {
  if (s == "slim") return Build::kSlim;
  if (s == "average") return Build::kAverage;
  if (s == "heavy") return Build::kHeavy;
  return InvalidArgumentError("build: expected slim, average or heavy, got '" + s + "'");
}

const char* BuildName(Build b) {
  switch (b) {
    case Build::kSlim: return "slim";
    case Build::kAverage: return "average";
    case Build::kHeavy: return "heavy";
  }
  return "average";
}

Eigen::Vector3f Clothing::PartColour(BodyPart part) const {
  switch (part) {
    case kPartHead:
    case kPartNeck:
    case kPartHand: return skin;
    case kPartHair: return hair;
    case kPartTorso:
    case kPartUpperArm: return shirt;
    case kPartForearm: return long_sleeves ? shirt : skin;
    case kPartHips:
    case kPartThigh:
    case kPartShin: return pants;
    case kPartFoot: return shoes;
    case kNumBodyParts: break;
  }
  return shirt;
}

std::vector<Capsule> BuildBody(const BodyPoints& p, const BodyShape& shape) {
  // Radii in metres for an average 1.75 m adult; trunk and limbs scale
  // differently with build (a heavy person's torso grows more than the wrists).
  const float s = static_cast<float>(shape.height_m / 1.75);
  float trunk = 1.0f, limb = 1.0f;
  switch (shape.build) {
    case Build::kSlim: trunk = 0.82f; limb = 0.85f; break;
    case Build::kAverage: break;
    case Build::kHeavy: trunk = 1.30f; limb = 1.18f; break;
  }
  auto v = [&](int i) { return p[i].cast<float>(); };
  std::vector<Capsule> body;
  body.reserve(24);
  auto add = [&](const Eigen::Vector3f& a, const Eigen::Vector3f& b, float r, BodyPart part) {
    body.push_back({a, b, r * s, part});
  };
  // Head: a sphere under the head top, hair as a slightly larger cap above its centre.
  const Eigen::Vector3f up_dir = (v(kHeadTop) - v(kNeck)).normalized();
  const float head_r = 0.095f;
  // The head top sits just inside the sphere, so it is inside the silhouette.
  const Eigen::Vector3f head_c = v(kHeadTop) - 0.8f * head_r * s * up_dir;
  add(head_c, head_c, head_r, kPartHead);
  add(head_c + 0.03f * s * up_dir, head_c + 0.03f * s * up_dir, 0.085f, kPartHair);
  add(v(kNeck), head_c, 0.05f, kPartNeck);
  // Trunk: a central spine, a shoulder bar, two flanks and a hip bar.
  add(v(kPelvis), v(kChest), 0.125f * trunk, kPartTorso);
  add(v(kChest), v(kNeck), 0.115f * trunk, kPartTorso);
  add(v(kLShoulder), v(kRShoulder), 0.065f * trunk, kPartTorso);
  add(v(kLHip), 0.35f * v(kLHip) + 0.65f * v(kLShoulder), 0.075f * trunk, kPartTorso);
  add(v(kRHip), 0.35f * v(kRHip) + 0.65f * v(kRShoulder), 0.075f * trunk, kPartTorso);
  add(v(kLHip), v(kRHip), 0.095f * trunk, kPartHips);
  for (int side = 0; side < 2; ++side) {
    const int sh = side ? kRShoulder : kLShoulder, el = side ? kRElbow : kLElbow;
    const int wr = side ? kRWrist : kLWrist, tip = side ? kRHandTip : kLHandTip;
    const int hip = side ? kRHip : kLHip, kn = side ? kRKnee : kLKnee;
    const int an = side ? kRAnkle : kLAnkle, toe = side ? kRToe : kLToe;
    add(v(sh), v(el), 0.048f * limb, kPartUpperArm);
    add(v(el), v(wr), 0.038f * limb, kPartForearm);
    add(v(wr), v(wr) + 0.75f * (v(tip) - v(wr)), 0.033f * limb, kPartHand);
    add(v(hip), v(kn), 0.072f * limb, kPartThigh);
    add(v(kn), v(an), 0.052f * limb, kPartShin);
    add(v(an), v(toe), 0.042f * limb, kPartFoot);
  }
  return body;
}

float CapsuleDepth(const Capsule& c, const Eigen::Vector3f& p) {
  const Eigen::Vector3f ab = c.b - c.a;
  const float len2 = ab.squaredNorm();
  const float t = len2 > 0 ? std::clamp((p - c.a).dot(ab) / len2, 0.0f, 1.0f) : 0.0f;
  return c.radius - (p - (c.a + t * ab)).norm();
}

float BodyDepth(const std::vector<Capsule>& body, const Eigen::Vector3f& p) {
  float best = -1e30f;
  for (const Capsule& c : body) best = std::max(best, CapsuleDepth(c, p));
  return best;
}

float IntersectCapsule(const Capsule& c, const Eigen::Vector3f& ro, const Eigen::Vector3f& rd) {
  // Ray against the cylinder body, then the two end spheres (closed form).
  const Eigen::Vector3f ba = c.b - c.a;
  const Eigen::Vector3f oa = ro - c.a;
  const float r = c.radius;
  const float baba = ba.dot(ba);
  float best = -1;
  auto sphere = [&](const Eigen::Vector3f& centre) {
    const Eigen::Vector3f oc = ro - centre;
    const float b = oc.dot(rd);
    const float cc = oc.dot(oc) - r * r;
    const float h = b * b - cc;
    if (h < 0) return;
    const float t = -b - std::sqrt(h);
    if (t > 0 && (best < 0 || t < best)) best = t;
  };
  if (baba > 1e-12f) {
    const float bard = ba.dot(rd);
    const float baoa = ba.dot(oa);
    const float rdoa = rd.dot(oa);
    const float oaoa = oa.dot(oa);
    const float a = baba - bard * bard;
    const float b = baba * rdoa - baoa * bard;
    const float cc = baba * oaoa - baoa * baoa - r * r * baba;
    const float h = b * b - a * cc;
    if (h >= 0 && a > 1e-12f) {
      const float t = (-b - std::sqrt(h)) / a;
      const float y = baoa + t * bard;
      if (t > 0 && y > 0 && y < baba) best = t;
    }
    // The end caps can be nearer than the side (ray along the axis).
    sphere(c.a);
    sphere(c.b);
  } else {
    sphere(c.a);
  }
  return best;
}

Eigen::Vector3f CapsuleNormal(const Capsule& c, const Eigen::Vector3f& p) {
  const Eigen::Vector3f ab = c.b - c.a;
  const float len2 = ab.squaredNorm();
  const float t = len2 > 0 ? std::clamp((p - c.a).dot(ab) / len2, 0.0f, 1.0f) : 0.0f;
  return (p - (c.a + t * ab)).normalized();
}

}  // namespace voxcap
