#include "pipeline/pose/refine.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <bit>
#include <memory>
#include <type_traits>

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include "pipeline/pose/distance_field.h"
#include "pipeline/pose/keypoint_rays.h"
#include "pipeline/pose/silhouette.h"

namespace voxcap {

BodyModel BodyModel::FromJoints(const JointPositions& j, float height_m) {
  BodyModel m;
  m.height_m = height_m;
  for (int k = 1; k < kNumJoints; ++k) m.bone_m[k] = (j[k] - j[JointParent(k)]).norm();
  return m;
}

Status RefineOptions::Check() const {
  if (max_voxels < 10 || icp_rounds < 1 || iterations < 1 || !(robust_scale_m > 0))
    return InvalidArgumentError(
        "refine: max_voxels >= 10, icp_rounds >= 1, iterations >= 1, robust_scale_m > 0");
  if (coverage_weight < 0 || support_weight < 0 || prior_weight < 0 || smooth_weight < 0 ||
      limit_weight < 0)
    return InvalidArgumentError("refine: weights must be non-negative");
  if (!(body_min_factor > 0 && body_min_factor <= 1 && body_max_factor >= 1 &&
        std::isfinite(body_max_factor)) ||
      !(body_prior_weight >= 0) || !(body_pose_prior_weight >= 0) || !(body_split_weight >= 0) || body_iterations < 1 || !(body_min_confidence >= 0 && body_min_confidence <= 1))
    return InvalidArgumentError(
        "refine: 0 < body_min_factor <= 1 <= body_max_factor, body prior weights >= 0, "
        "0 <= body_min_confidence <= 1");
  if (!(silhouette_weight >= 0) || silhouette_rays < 1 || silhouette_rays > 4096 ||
      silhouette_max_rays < 1 || silhouette_max_rays > 65536 ||
      !(silhouette_slack_voxels >= 0 && silhouette_slack_voxels <= 10))
    return InvalidArgumentError(
        "refine: silhouette_weight >= 0, 1 <= silhouette_rays <= 4096, 1 <= silhouette_max_rays <= 65536, "
        "0 <= silhouette_slack_voxels <= 10");
  if (!(keypoint_weight >= 0) || !std::isfinite(keypoint_weight) || !(keypoint_scale_m > 0) ||
      !std::isfinite(keypoint_scale_m) || !(keypoint_cap_m > 0) || !std::isfinite(keypoint_cap_m) ||
      !(keypoint_start_rms_m > 0) || !std::isfinite(keypoint_start_rms_m))
    return InvalidArgumentError(
        "refine: keypoint_weight >= 0, keypoint_scale_m, keypoint_cap_m and keypoint_start_rms_m > 0 (finite)");
  if (!(same_basin_voxels >= 0) || !(disagreement_scale_m >= 0))
    return InvalidArgumentError("refine: same_basin_voxels and disagreement_scale_m must be >= 0");
  return OkStatus();
}

namespace {

double Value(double x) { return x; }
template <typename J>
double Value(const J& x) { return x.a; }

// c * asinh(r / c): quadratic cost near 0, growing like log^2 for outliers
// (ghost voxels of the hull, a neighbour's limb).
template <typename T>
T Robust(const T& r, double c) {
  const T x = r / c;
  const T ax = x < T(0) ? -x : x;
  const T v = c * log(ax + sqrt(ax * ax + T(1)));
  return x < T(0) ? -v : v;
}

// ---- the capsule body ----

enum class Kind { kBone, kFlank, kHand, kFoot, kHead };
struct CapsuleDef {
  Kind kind;
  int a, b;        // joints (kFlank: hip, shoulder; kHand: elbow, wrist; kFoot: ankle)
  float radius;    // fraction of 1.75 m body (scaled by height / 1.75)
};

const std::vector<CapsuleDef>& Capsules() {
  static const std::vector<CapsuleDef> k = {
      {Kind::kHead, kNeck, kHeadTop, 0.095f},     {Kind::kBone, kNeck, kHead, 0.05f},
      {Kind::kBone, kPelvis, kChest, 0.125f},     {Kind::kBone, kChest, kNeck, 0.115f},
      {Kind::kBone, kLShoulder, kRShoulder, 0.065f},
      {Kind::kFlank, kLHip, kLShoulder, 0.075f},  {Kind::kFlank, kRHip, kRShoulder, 0.075f},
      {Kind::kBone, kLHip, kRHip, 0.095f},
      {Kind::kBone, kLShoulder, kLElbow, 0.048f}, {Kind::kBone, kRShoulder, kRElbow, 0.048f},
      {Kind::kBone, kLElbow, kLWrist, 0.038f},    {Kind::kBone, kRElbow, kRWrist, 0.038f},
      {Kind::kHand, kLElbow, kLWrist, 0.033f},    {Kind::kHand, kRElbow, kRWrist, 0.033f},
      {Kind::kBone, kLHip, kLKnee, 0.072f},       {Kind::kBone, kRHip, kRKnee, 0.072f},
      {Kind::kBone, kLKnee, kLAnkle, 0.052f},     {Kind::kBone, kRKnee, kRAnkle, 0.052f},
      {Kind::kFoot, kLAnkle, -1, 0.042f},         {Kind::kFoot, kRAnkle, -1, 0.042f},
  };
  return k;
}

bool IsTrunk(const CapsuleDef& c) {
  return c.kind == Kind::kFlank ||
         (c.kind == Kind::kBone && ((c.a == kPelvis && c.b == kChest) || (c.a == kChest && c.b == kNeck) ||
                                    (c.a == kLShoulder && c.b == kRShoulder) ||
                                    (c.a == kLHip && c.b == kRHip)));
}

uint32_t NeededJoints(const CapsuleDef& c) {
  uint32_t m = 0;
  auto add = [&](int j) {
    for (; j >= 0; j = JointParent(j)) m |= 1u << j;
  };
  add(c.a);
  if (c.b >= 0) add(c.b);
  if (c.kind == Kind::kFoot) {
    add(kLHip);
    add(kRHip);
  }
  return m;
}

template <typename T>
void Endpoints(const CapsuleDef& c, const T (*pos)[3], double s, T* A, T* B) {
  switch (c.kind) {
    case Kind::kBone:
      for (int k = 0; k < 3; ++k) A[k] = pos[c.a][k], B[k] = pos[c.b][k];
      break;
    case Kind::kFlank:
      for (int k = 0; k < 3; ++k) {
        A[k] = pos[c.a][k];
        B[k] = 0.35 * pos[c.a][k] + 0.65 * pos[c.b][k];
      }
      break;
    case Kind::kHand: {
      T d[3], n2 = T(1e-12);
      for (int k = 0; k < 3; ++k) d[k] = pos[c.b][k] - pos[c.a][k], n2 += d[k] * d[k];
      const T inv = 1.0 / sqrt(n2);
      for (int k = 0; k < 3; ++k) {
        A[k] = pos[c.b][k];
        B[k] = pos[c.b][k] + (0.14 * s) * d[k] * inv;
      }
      break;
    }
    case Kind::kHead: {
      // A sphere just under the head top (the studio's and most people's
      // shape): centre 0.8 radius below it, towards the neck.
      T d[3], n2 = T(1e-12);
      for (int k = 0; k < 3; ++k) d[k] = pos[c.b][k] - pos[c.a][k], n2 += d[k] * d[k];
      const T inv = 1.0 / sqrt(n2);
      for (int k = 0; k < 3; ++k) A[k] = B[k] = pos[c.b][k] - (0.8 * c.radius * s) * d[k] * inv;
      break;
    }
    case Kind::kFoot: {
      // Forward = left-hip direction x up, on the floor plane.
      const T lx = pos[kLHip][0] - pos[kRHip][0], ly = pos[kLHip][1] - pos[kRHip][1];
      const T n = sqrt(lx * lx + ly * ly + 1e-12);
      const T fx = ly / n, fy = -lx / n;
      A[0] = pos[c.a][0];
      A[1] = pos[c.a][1];
      A[2] = pos[c.a][2];
      B[0] = A[0] + (0.13 * s) * fx;
      B[1] = A[1] + (0.13 * s) * fy;
      B[2] = A[2] - 0.04 * s;
      break;
    }
  }
}

template <typename T>
T SegmentDistance(const T* A, const T* B, const double* v) {
  T ab[3], av[3], ab2 = T(1e-12), dot = T(0);
  for (int k = 0; k < 3; ++k) {
    ab[k] = B[k] - A[k];
    av[k] = v[k] - A[k];
    ab2 += ab[k] * ab[k];
    dot += ab[k] * av[k];
  }
  T t = dot / ab2;
  if (t < T(0)) t = T(0);
  if (t > T(1)) t = T(1);
  T d2 = T(1e-12);
  for (int k = 0; k < 3; ++k) {
    const T e = av[k] - t * ab[k];
    d2 += e * e;
  }
  return sqrt(d2);
}

// The surface voxels as three coordinate arrays, for the vectorised loops.
struct SurfaceArrays {
  Eigen::ArrayXd x, y, z;
  explicit SurfaceArrays(const std::vector<Eigen::Vector3d>& v) : x(v.size()), y(v.size()), z(v.size()) {
    for (size_t i = 0; i < v.size(); ++i) x[i] = v[i].x(), y[i] = v[i].y(), z[i] = v[i].z();
  }
};

// Every surface voxel's nearest capsule surface: SegmentDistance(A, B, v) -
// radius[c] over the segments `seg` (A then B), the lowest and the first
// capsule reaching it, as the scalar loop over capsules would find them (the
// same operations in the same order, vectorised over the voxels; the ICP
// assignment runs it for 500 voxels x 20 capsules twice per fit).
void NearestCapsules(const SurfaceArrays& s, const std::vector<std::array<double, 6>>& seg,
                     const std::vector<double>& radius, Eigen::ArrayXi* arg, Eigen::ArrayXd* best) {
  const Eigen::Index n = s.x.size();
  arg->setZero(n);
  best->setConstant(n, std::numeric_limits<double>::infinity());
  for (size_t c = 0; c < seg.size(); ++c) {
    const double* A = seg[c].data();
    double ab[3], ab2 = 1e-12;
    for (int k = 0; k < 3; ++k) ab[k] = A[3 + k] - A[k], ab2 += ab[k] * ab[k];
    const Eigen::ArrayXd ax = s.x - A[0], ay = s.y - A[1], az = s.z - A[2];
    const Eigen::ArrayXd t = (((ab[0] * ax + ab[1] * ay) + ab[2] * az) / ab2).max(0.0).min(1.0);
    const Eigen::ArrayXd ex = ax - t * ab[0], ey = ay - t * ab[1], ez = az - t * ab[2];
    const Eigen::ArrayXd e = (((ex * ex + 1e-12) + ey * ey) + ez * ez).sqrt() - radius[c];
    const Eigen::Array<bool, Eigen::Dynamic, 1> lower = e < *best;
    *best = lower.select(e, *best);
    *arg = lower.select(Eigen::ArrayXi::Constant(n, static_cast<int>(c)), *arg);
  }
}

// The silhouette rays as coordinate arrays (origins, directions).
struct RayArrays {
  Eigen::ArrayXd ox, oy, oz, dx, dy, dz;
  explicit RayArrays(const std::vector<SilhouetteRay>& r)
      : ox(r.size()), oy(r.size()), oz(r.size()), dx(r.size()), dy(r.size()), dz(r.size()) {
    for (size_t i = 0; i < r.size(); ++i) {
      ox[i] = r[i].origin.x(), oy[i] = r[i].origin.y(), oz[i] = r[i].origin.z();
      dx[i] = r[i].direction.x(), dy[i] = r[i].direction.y(), dz[i] = r[i].direction.z();
    }
  }
};

// Every ray's nearest capsule surface: RaySegmentDistance - radius[c], the
// lowest and the first capsule reaching it, vectorised over the rays (the
// ICP assignment of 8 views x 48 rays to 20 capsules per round).
void NearestCapsulesToRays(const RayArrays& r, const std::vector<std::array<double, 6>>& seg,
                           const std::vector<double>& radius, Eigen::ArrayXi* arg, Eigen::ArrayXd* best) {
  const Eigen::Index n = r.ox.size();
  arg->setZero(n);
  best->setConstant(n, std::numeric_limits<double>::infinity());
  for (size_t c = 0; c < seg.size(); ++c) {
    const double* A = seg[c].data();
    const double ab[3] = {A[3] - A[0], A[4] - A[1], A[5] - A[2]};
    Eigen::ArrayXd w0x = A[0] - r.ox, w0y = A[1] - r.oy, w0z = A[2] - r.oz;
    const Eigen::ArrayXd a0 = w0x * r.dx + w0y * r.dy + w0z * r.dz;
    const Eigen::ArrayXd a1 = ab[0] * r.dx + ab[1] * r.dy + ab[2] * r.dz;
    w0x -= a0 * r.dx, w0y -= a0 * r.dy, w0z -= a0 * r.dz;
    const Eigen::ArrayXd w1x = ab[0] - a1 * r.dx, w1y = ab[1] - a1 * r.dy, w1z = ab[2] - a1 * r.dz;
    const Eigen::ArrayXd w11 = w1x * w1x + w1y * w1y + w1z * w1z + 1e-12;
    const Eigen::ArrayXd s = (-(w0x * w1x + w0y * w1y + w0z * w1z) / w11).max(0.0).min(1.0);
    const Eigen::ArrayXd ex = w0x + s * w1x, ey = w0y + s * w1y, ez = w0z + s * w1z;
    const Eigen::ArrayXd e = (ex * ex + ey * ey + ez * ez + 1e-12).sqrt() - radius[c];
    const Eigen::Array<bool, Eigen::Dynamic, 1> lower = e < *best;
    *best = lower.select(e, *best);
    *arg = lower.select(Eigen::ArrayXi::Constant(n, static_cast<int>(c)), *arg);
  }
}

// SegmentDistance(A, B, v) < r without the square root, the segment's part
// done once: the inside tests of limb recombination and Explained run it
// for every voxel and option.
struct PreparedSegment {
  double a[3], ab[3], ab2;
  explicit PreparedSegment(const double* A, const double* B) : ab2(1e-12) {
    for (int k = 0; k < 3; ++k) {
      a[k] = A[k];
      ab[k] = B[k] - A[k];
      ab2 += ab[k] * ab[k];
    }
  }
  // The squared distance from v (plus 1e-12, as SegmentDistance), the
  // closest point's position t along the segment and v's offset e from it.
  double Closest(const double* v, double* t, double* e) const {
    double av[3], dot = 0;
    for (int k = 0; k < 3; ++k) {
      av[k] = v[k] - a[k];
      dot += ab[k] * av[k];
    }
    *t = std::clamp(dot / ab2, 0.0, 1.0);
    double d2 = 1e-12;
    for (int k = 0; k < 3; ++k) {
      e[k] = av[k] - *t * ab[k];
      d2 += e[k] * e[k];
    }
    return d2;
  }
  bool Within(const double* v, double r) const {
    double t, e[3];
    return Closest(v, &t, e) < r * r;
  }
};

// The bone groups whose lengths the body fit estimates (RefineOptions::
// fit_body): left and right share one length, so a limb hidden in one frame
// is measured by its mirror. Index by joint; -1 for the root.
constexpr int kBodyGroups = 8;
constexpr std::array<int, kNumJoints> kBoneGroup = {-1, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7};

// Forward kinematics of the joints in `mask` (ascending order has parents
// first) from the parameter blocks: block 0 is the root, then one unit
// direction per non-root joint of the mask, in joint order. `scale` (the
// body fit's length factors per group) may be null: the bones as they are.
template <typename T>
void Forward(uint32_t mask, const std::array<float, kNumJoints>& bone, T const* const* p,
             const T* scale, T (*pos)[3]) {
  int slot = 1;
  for (int j = 0; j < kNumJoints; ++j) {
    if (!(mask >> j & 1)) continue;
    if (j == 0) {
      for (int k = 0; k < 3; ++k) pos[0][k] = p[0][k];
      continue;
    }
    const int par = JointParent(j);
    if (scale) {
      const T len = double(bone[j]) * scale[kBoneGroup[j]];
      for (int k = 0; k < 3; ++k) pos[j][k] = pos[par][k] + len * p[slot][k];
    } else {
      for (int k = 0; k < 3; ++k) pos[j][k] = pos[par][k] + double(bone[j]) * p[slot][k];
    }
    ++slot;
  }
}

struct Problem {
  const BodyModel* model;
  const DistanceField* df;
  const RefineOptions* o;
  double scale;  // height / 1.75
  bool lengths = false;  // the last parameter block holds kBodyGroups length factors
  double prior_weight = 0;  // the pull to the fit's start (RefineOptions::prior_weight but in the body fit)
  double ray_slack = 0;     // RefineOptions::silhouette_slack_voxels, in metres
};

struct CapsuleCost {
  const Problem* pb;
  CapsuleDef def;
  uint32_t mask;
  std::vector<Eigen::Vector3d> voxels;  // assigned surface voxels
  std::vector<SilhouetteRay> rays;      // assigned silhouette rays
  static constexpr int kSupport = 3;

  // The body fit also holds both ends inside the hull (the head: its top):
  // coverage only ever asks for more bone, and a bone grown past the hull's
  // end is what tells a length too long.
  // And the capsule's girth at both ends: points around the axis, at
  // kRingFraction of the radius, inside the hull too; otherwise a thick
  // capsule (the trunk's) grows along the body for free, covering more.
  static constexpr int kRing = 4;
  static constexpr double kRingFraction = 0.7;
  int NumResiduals() const {
    return static_cast<int>(voxels.size() + rays.size()) + kSupport + (pb->lengths ? 2 + 2 * kRing : 0);
  }

  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    T pos[kNumJoints][3];
    Forward(mask, pb->model->bone_m, p, pb->lengths ? p[std::popcount(mask)] : nullptr, pos);
    T A[3], B[3];
    Endpoints(def, pos, pb->scale, A, B);
    const double rad = def.radius * pb->scale * (IsTrunk(def) ? pb->model->trunk_scale : 1.0);
    const double c = pb->o->robust_scale_m;
    const double w = pb->o->coverage_weight;
    int i = 0;
    if constexpr (std::is_floating_point_v<T>) {
      for (const Eigen::Vector3d& v : voxels) {
        T e = SegmentDistance(A, B, v.data()) - rad;
        if (e < T(0)) e = T(0);
        r[i++] = w * Robust(e, c);
      }
      for (const SilhouetteRay& ray : rays) {
        double sa, e[3];
        const double a[3] = {A[0], A[1], A[2]}, b[3] = {B[0], B[1], B[2]};
        const double excess = RaySegmentDistance(ray, a, b, &sa, e) - rad - pb->ray_slack;
        r[i++] = double(pb->o->silhouette_weight) * Robust(std::max(excess, 0.0), c);
      }
    } else {
      // With derivatives: each voxel's residual depends on the parameters
      // only through the segment's ends, so it is computed in doubles with
      // its gradient in A and B (6 numbers), and the Jet is that gradient
      // applied to A's and B's derivative vectors. Autodiff of the whole
      // distance per voxel cost about half of the refinement (every Jet
      // operation carries up to 18 derivatives). The closest point
      // P = A + t (B - A) is optimal in t, so d|v - P| / dA = -(v - P) / d
      // (1 - t) and / dB = -(v - P) / d t, clamped t included.
      const double a[3] = {A[0].a, A[1].a, A[2].a}, b[3] = {B[0].a, B[1].a, B[2].a};
      const PreparedSegment seg(a, b);
      for (const Eigen::Vector3d& v : voxels) {
        double t, e[3];
        const double d = std::sqrt(seg.Closest(v.data(), &t, e));
        const double excess = d - rad;
        T out(0.0);
        if (excess > 0) {
          const double x = excess / c;
          out.a = w * c * std::asinh(x);
          const double g = w / std::sqrt(x * x + 1) / d;  // d out / d distance, over the distance
          for (int k = 0; k < 3; ++k) out.v -= (g * e[k]) * ((1 - t) * A[k].v + t * B[k].v);
        }
        r[i++] = out;
      }
      // A ray's distance from the segment, likewise: the closest points are
      // optimal on both, so d / dA = e / d (1 - s), d / dB = e / d s, with e
      // from the ray to the segment's point.
      const double ws = pb->o->silhouette_weight;
      for (const SilhouetteRay& ray : rays) {
        double sa, e[3];
        const double d = RaySegmentDistance(ray, a, b, &sa, e);
        const double excess = d - rad - pb->ray_slack;
        T out(0.0);
        if (excess > 0) {
          const double x = excess / c;
          out.a = ws * c * std::asinh(x);
          const double g = ws / std::sqrt(x * x + 1) / d;
          for (int k = 0; k < 3; ++k) out.v += (g * e[k]) * ((1 - sa) * A[k].v + sa * B[k].v);
        }
        r[i++] = out;
      }
    }
    for (int s = 0; s < kSupport; ++s) {
      const double t = (s + 0.5) / kSupport;
      T q[3];
      for (int k = 0; k < 3; ++k) q[k] = A[k] + t * (B[k] - A[k]);
      r[i++] = double(pb->o->support_weight) * Robust(pb->df->Sample(q), c);
    }
    if (pb->lengths) {
      const T* ends[2] = {A, def.kind == Kind::kHead ? pos[kHeadTop] : B};
      for (const T* q : ends) r[i++] = double(pb->o->support_weight) * Robust(pb->df->Sample(q), c);
      // The ring's directions from the current axis, held constant (the
      // ring moves with the ends).
      Eigen::Vector3d u(Value(B[0]) - Value(A[0]), Value(B[1]) - Value(A[1]), Value(B[2]) - Value(A[2]));
      if (u.norm() < 1e-9) u = Eigen::Vector3d::UnitZ();
      u.normalize();
      Eigen::Vector3d e1 = u.cross(std::abs(u.z()) < 0.9 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX());
      e1.normalize();
      const Eigen::Vector3d e2 = u.cross(e1);
      const Eigen::Vector3d dirs[kRing] = {e1, -e1, e2, -e2};
      for (const T* end : {static_cast<const T*>(A), static_cast<const T*>(B)})
        for (const Eigen::Vector3d& e : dirs) {
          T q[3];
          for (int k = 0; k < 3; ++k) q[k] = end[k] + kRingFraction * rad * e[k];
          r[i++] = double(pb->o->support_weight) * Robust(pb->df->Sample(q), c);
        }
    }
    return true;
  }
};

struct PriorCost {
  const Problem* pb;
  JointPositions init;
  const JointPositions* previous;
  double smooth;  // weight after the frame-interval scaling

  int NumResiduals() const { return 3 * kNumJoints * (previous ? 2 : 1) + 2 + 3; }

  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    T pos[kNumJoints][3];
    Forward((1u << kNumJoints) - 1, pb->model->bone_m, p, pb->lengths ? p[kNumJoints] : nullptr, pos);
    int i = 0;
    for (int j = 0; j < kNumJoints; ++j)
      for (int k = 0; k < 3; ++k) r[i++] = pb->prior_weight * (pos[j][k] - double(init[j][k]));
    if (previous)
      for (int j = 0; j < kNumJoints; ++j)
        for (int k = 0; k < 3; ++k) r[i++] = smooth * (pos[j][k] - double((*previous)[j][k]));
    // Knees flex backwards only: (thigh x shin) . left >= 0.
    T left[3];
    for (int k = 0; k < 3; ++k) left[k] = pos[kLHip][k] - pos[kRHip][k];
    for (int side = 0; side < 2; ++side) {
      const int hip = side ? kRHip : kLHip, knee = side ? kRKnee : kLKnee,
                ank = side ? kRAnkle : kLAnkle;
      T a[3], b[3];
      for (int k = 0; k < 3; ++k) a[k] = pos[knee][k] - pos[hip][k], b[k] = pos[ank][k] - pos[knee][k];
      const T cx = a[1] * b[2] - a[2] * b[1], cy = a[2] * b[0] - a[0] * b[2],
              cz = a[0] * b[1] - a[1] * b[0];
      T flex = cx * left[0] + cy * left[1] + cz * left[2];
      r[i++] = flex < T(0) ? -double(pb->o->limit_weight) * flex / (pb->scale * pb->scale * pb->scale)
                           : T(0);
    }
    // The head joint is not visible in a hull (it sits inside the head): it
    // stays on the neck - head-top line, at its bone-length fraction.
    const double f = pb->model->bone_m[kHead] / (pb->model->bone_m[kHead] + pb->model->bone_m[kHeadTop]);
    for (int k = 0; k < 3; ++k)
      r[i++] = double(pb->o->limit_weight) *
               (pos[kHead][k] - (pos[kNeck][k] + f * (pos[kHeadTop][k] - pos[kNeck][k])));
    return true;
  }
};

// Hybrid mode: a keypoint ray's joint on the ray. The residual is the
// joint's offset from the ray, perpendicular to it (m); the loss (Huber,
// scaled by weight and confidence) is added with the block.
struct KeypointCost {
  const Problem* pb;
  uint32_t mask;  // the joint and its ancestors
  int joint;
  Eigen::Vector3d origin, direction;
  int NumResiduals() const { return 3; }
  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    T pos[kNumJoints][3];
    Forward(mask, pb->model->bone_m, p, pb->lengths ? p[std::popcount(mask)] : nullptr, pos);
    T v[3];
    for (int k = 0; k < 3; ++k) v[k] = pos[joint][k] - origin[k];
    const T along = v[0] * direction[0] + v[1] * direction[1] + v[2] * direction[2];
    for (int k = 0; k < 3; ++k) r[k] = v[k] - along * direction[k];
    return true;
  }
};

// A point's distance from a ray (behind the camera: from its centre).
double RayDistance(const JointRay& ray, const Eigen::Vector3d& x) {
  const Eigen::Vector3d v = x - ray.origin;
  const double along = std::max(0.0, v.dot(ray.direction));
  return (v - along * ray.direction).norm();
}

// The body fit's weak pull of each length factor towards 1 (the model's
// length), as a length in metres: the voxels decide, the prior only keeps
// a group the frame does not show where it was.
struct LengthPriorCost {
  const Problem* pb;
  // Groups 0, 1 (spine, head), 3, 4 (upper arm, forearm) and 6, 7 (thigh,
  // shin): a hull shows a chain's length but not where its middle joint is
  // (the neck inside the trunk's top, a straight limb's knee or elbow), so
  // the split is held to the model's more firmly than the chain's length.
  // Groups 2 and 5 (shoulder and hip width) end at joints inside the flesh,
  // and are held as firmly.
  static constexpr int kSplits[3][2] = {{0, 1}, {3, 4}, {6, 7}};
  int NumResiduals() const { return kBodyGroups + 3 + 2; }
  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    auto length = [&](int g) {
      int first = 1;
      while (kBoneGroup[first] != g) ++first;
      return double(pb->model->bone_m[first]);
    };
    for (int g = 0; g < kBodyGroups; ++g) r[g] = pb->o->body_prior_weight * length(g) * (p[0][g] - 1.0);
    for (int s = 0; s < 3; ++s) {
      const int a = kSplits[s][0], b = kSplits[s][1];
      r[kBodyGroups + s] = pb->o->body_split_weight * 0.5 * (length(a) + length(b)) * (p[0][a] - p[0][b]);
    }
    r[kBodyGroups + 3] = pb->o->body_split_weight * length(2) * (p[0][2] - 1.0);
    r[kBodyGroups + 4] = pb->o->body_split_weight * length(5) * (p[0][5] - 1.0);
    return true;
  }
};

template <typename Cost, int kStride>
ceres::CostFunction* MakeCostWithStride(Cost* cost, uint32_t mask, bool lengths) {
  auto* f = new ceres::DynamicAutoDiffCostFunction<Cost, kStride>(cost, ceres::TAKE_OWNERSHIP);
  for (int j = 0; j < kNumJoints; ++j)
    if (mask >> j & 1) f->AddParameterBlock(3);
  if (lengths) f->AddParameterBlock(kBodyGroups);
  f->SetNumResiduals(cost->NumResiduals());
  return f;
}

// The Jet width follows the cost's unknowns (3 per joint of the mask, and
// the body fit's length factors): an arm's capsules depend on 18 (root,
// chest, neck, shoulder, elbow, wrist), which a width of 16 evaluated twice
// over every voxel; a leg's on 12, for which 16 carried a quarter of dead
// lanes. The derivatives are the same (each lane is computed alone); only
// the number of passes changes.
template <typename Cost>
ceres::CostFunction* MakeCost(Cost* cost, uint32_t mask) {
  const bool lengths = cost->pb->lengths;
  const int unknowns = 3 * std::popcount(mask) + (lengths ? kBodyGroups : 0);
  if (unknowns <= 12) return MakeCostWithStride<Cost, 12>(cost, mask, lengths);
  if (unknowns <= 16) return MakeCostWithStride<Cost, 16>(cost, mask, lengths);
  if (unknowns <= 18) return MakeCostWithStride<Cost, 18>(cost, mask, lengths);
  if (lengths) {  // the body fit only (a few seconds per person)
    if (unknowns <= 20) return MakeCostWithStride<Cost, 20>(cost, mask, lengths);
    return MakeCostWithStride<Cost, 26>(cost, mask, lengths);
  }
  return MakeCostWithStride<Cost, 18>(cost, mask, lengths);  // the arms in one pass; the prior's 51 in three
}

std::vector<double*> Blocks(uint32_t mask, double* root, double (*dir)[3], double* lengths) {
  std::vector<double*> b;
  for (int j = 0; j < kNumJoints; ++j)
    if (mask >> j & 1) b.push_back(j == 0 ? root : dir[j]);
  if (lengths) b.push_back(lengths);
  return b;
}

// `m` with its bones scaled by the body fit's factors.
BodyModel Scaled(const BodyModel& m, const double* lengths) {
  BodyModel out = m;
  for (int j = 1; j < kNumJoints; ++j) out.bone_m[j] = static_cast<float>(m.bone_m[j] * lengths[kBoneGroup[j]]);
  return out;
}

void Positions(const BodyModel& m, const double* root, const double (*dir)[3],
               JointPositions* out) {
  double pos[kNumJoints][3];
  for (int k = 0; k < 3; ++k) pos[0][k] = root[k];
  for (int j = 1; j < kNumJoints; ++j)
    for (int k = 0; k < 3; ++k) pos[j][k] = pos[JointParent(j)][k] + m.bone_m[j] * dir[j][k];
  for (int j = 0; j < kNumJoints; ++j)
    (*out)[j] = Eigen::Vector3f(float(pos[j][0]), float(pos[j][1]), float(pos[j][2]));
}

// Limb recombination. Voxels the trunk does not explain belong to limbs; for
// each limb, the alternative whose limb (its bone directions, hung on the
// current trunk with the person's bone lengths) covers most of them, with
// its bones inside the hull, replaces the current limb.
int RecombineLimbs(const DistanceField& df, const std::vector<Eigen::Vector3d>& surface,
                   const BodyModel& model, double scale,
                   std::span<const JointPositions> alternatives, float support_voxels,
                   const JointPositions* previous, double move_allowance_m,
                   float temporal_voxels, const double* root, double (*dir)[3]) {
  JointPositions cur;
  Positions(model, root, dir, &cur);
  double pos[kNumJoints][3];
  for (int j = 0; j < kNumJoints; ++j)
    for (int k = 0; k < 3; ++k) pos[j][k] = cur[j][k];
  const double voxel = df.voxel;
  std::vector<Eigen::Vector3d> free;  // surface voxels outside the trunk
  {
    std::vector<std::array<double, 7>> trunk;
    for (const CapsuleDef& c : Capsules()) {
      const bool limb = c.kind == Kind::kHand || c.kind == Kind::kFoot ||
                        (c.kind == Kind::kBone && (c.b == kLElbow || c.b == kRElbow ||
                                                   c.b == kLWrist || c.b == kRWrist ||
                                                   c.b == kLKnee || c.b == kRKnee ||
                                                   c.b == kLAnkle || c.b == kRAnkle));
      if (limb) continue;
      std::array<double, 7> t;
      Endpoints(c, pos, scale, t.data(), t.data() + 3);
      t[6] = c.radius * scale * (IsTrunk(c) ? model.trunk_scale : 1.0);
      trunk.push_back(t);
    }
    std::vector<std::pair<PreparedSegment, double>> prepared;
    for (const auto& t : trunk) prepared.emplace_back(PreparedSegment(t.data(), t.data() + 3), t[6] + voxel);
    for (const Eigen::Vector3d& v : surface) {
      bool inside = false;
      for (const auto& [sg, r] : prepared)
        if (sg.Within(v.data(), r)) {
          inside = true;
          break;
        }
      if (!inside) free.push_back(v);
    }
  }
  struct Limb {
    int root, mid, end;
    float r1, r2;
  };
  const Limb limbs[4] = {{kLShoulder, kLElbow, kLWrist, 0.048f, 0.038f},
                         {kRShoulder, kRElbow, kRWrist, 0.048f, 0.038f},
                         {kLHip, kLKnee, kLAnkle, 0.072f, 0.052f},
                         {kRHip, kRKnee, kRAnkle, 0.072f, 0.052f}};
  // Greedy over limbs: the limb with the best option is settled first and
  // the voxels it explains are taken out, so two limbs never both claim the
  // same foot or hand (legs passing each other). Each option's covered
  // voxels are computed once, as a bitset over the free voxels.
  if (free.size() > 256) {  // evenly thinned: the counts only rank options
    std::vector<Eigen::Vector3d> thin;
    const double step = double(free.size()) / 256;
    for (int k = 0; k < 256; ++k) thin.push_back(free[size_t(k * step)]);
    free.swap(thin);
  }
  const size_t words = (free.size() + 63) / 64;
  struct Option {
    Eigen::Vector3d d1, d2;
    std::array<uint64_t, 4> covered{};  // at most 256 free voxels (thinned above)
    double penalty = 0;  // support and temporal costs, in voxels
    bool current = false;
  };
  int replaced = 0;
  std::vector<std::vector<Option>> options(4);
  std::vector<std::pair<size_t, double>> near;  // (free voxel, squared distance to the limb's root)
  for (int k = 0; k < 4; ++k) {
    const Limb& l = limbs[k];
    const Eigen::Vector3d pr = cur[l.root].cast<double>();
    const double r1 = l.r1 * scale + 1.5 * voxel, r2 = l.r2 * scale + 1.5 * voxel;
    // No option reaches further than the straight limb: the free voxels
    // beyond are left out once per limb instead of once per option (each
    // option's own reach test below is unchanged, so is the result).
    const double longest = model.bone_m[l.mid] + model.bone_m[l.end] + 0.13 * scale + r1;
    near.clear();
    for (size_t i = 0; i < free.size(); ++i) {
      const double d2 = (free[i] - pr).squaredNorm();
      if (d2 <= longest * longest) near.emplace_back(i, d2);
    }
    Eigen::ArrayXd nx(near.size()), ny(near.size()), nz(near.size()), nd2(near.size());
    for (size_t n = 0; n < near.size(); ++n) {
      const Eigen::Vector3d& v = free[near[n].first];
      nx[n] = v.x(), ny[n] = v.y(), nz[n] = v.z(), nd2[n] = near[n].second;
    }
    auto add = [&](const Eigen::Vector3d& d1, const Eigen::Vector3d& d2, bool current) {
      Option o{d1, d2, {}, 0, current};
      const Eigen::Vector3d pm = pr + model.bone_m[l.mid] * d1;
      const Eigen::Vector3d pe = pm + model.bone_m[l.end] * d2;
      const Eigen::Vector3d tip = pe + 0.13 * scale * d2;  // hand / foot
      const double reach = (tip - pr).norm() + r1;
      const PreparedSegment upper(pr.data(), pm.data()), lower(pm.data(), tip.data());
      // PreparedSegment::Within over all near voxels at once (the same
      // operations in the same order, so the same answers; vectorised).
      const auto within = [&](const PreparedSegment& sg, double r) {
        const Eigen::ArrayXd ax = nx - sg.a[0], ay = ny - sg.a[1], az = nz - sg.a[2];
        const Eigen::ArrayXd dot = sg.ab[0] * ax + sg.ab[1] * ay + sg.ab[2] * az;
        const Eigen::ArrayXd t = (dot / sg.ab2).max(0.0).min(1.0);
        const Eigen::ArrayXd ex = ax - t * sg.ab[0], ey = ay - t * sg.ab[1], ez = az - t * sg.ab[2];
        return (((ex * ex + 1e-12) + ey * ey) + ez * ez < r * r).eval();
      };
      const Eigen::Array<bool, Eigen::Dynamic, 1> in =
          (within(upper, r1) || within(lower, r2)) && nd2 <= reach * reach;
      for (Eigen::Index n = 0; n < in.size(); ++n)
        if (in[n]) o.covered[near[n].first >> 6] |= 1ull << (near[n].first & 63);
      double unsupported = 0;
      for (int s = 1; s <= 4; ++s) {
        const double t = s / 4.0;
        const Eigen::Vector3d a = pr + t * (pm - pr), b = pm + t * (tip - pm);
        unsupported += df.Sample(a.data()) / voxel + df.Sample(b.data()) / voxel;
      }
      // Limbs do not teleport: moving the elbow and wrist (knee and ankle)
      // further than the allowance since the previous frame costs coverage.
      double jump = 0;
      if (previous) {
        const double moved = (pm - (*previous)[l.mid].cast<double>()).norm() +
                             (pe - (*previous)[l.end].cast<double>()).norm();
        jump = std::max(0.0, moved - move_allowance_m) / voxel;
      }
      o.penalty = support_voxels * unsupported + temporal_voxels * jump;
      options[k].push_back(std::move(o));
    };
    add(Eigen::Vector3d(dir[l.mid][0], dir[l.mid][1], dir[l.mid][2]),
        Eigen::Vector3d(dir[l.end][0], dir[l.end][1], dir[l.end][2]), true);
    for (const JointPositions& alt : alternatives) {
      Eigen::Vector3d d1 = (alt[l.mid] - alt[l.root]).cast<double>();
      Eigen::Vector3d d2 = (alt[l.end] - alt[l.mid]).cast<double>();
      if (d1.norm() < 1e-6 || d2.norm() < 1e-6) continue;
      add(d1.normalized(), d2.normalized(), false);
    }
  }
  std::vector<uint64_t> taken(words, 0);
  bool done[4] = {false, false, false, false};
  for (int round = 0; round < 4; ++round) {
    int pick = -1;
    const Option* chosen = nullptr;
    double best = -1e300;
    for (int k = 0; k < 4; ++k) {
      if (done[k]) continue;
      for (const Option& o : options[k]) {
        int n = 0;
        for (size_t w = 0; w < words; ++w) n += std::popcount(o.covered[w] & ~taken[w]);
        const double sc = n - o.penalty;
        // Ties keep the current limb (it is first in the list).
        if (sc > best + 1e-9) best = sc, pick = k, chosen = &o;
      }
    }
    const Limb& l = limbs[pick];
    done[pick] = true;
    if (!chosen->current) {
      for (int k = 0; k < 3; ++k) dir[l.mid][k] = chosen->d1[k], dir[l.end][k] = chosen->d2[k];
      ++replaced;
    }
    for (size_t w = 0; w < words; ++w) taken[w] |= chosen->covered[w];
  }
  return replaced;
}

// How well a pose explains the voxels, in voxels: the surface voxels within
// 1.5 voxels of some capsule, less the support penalty of its bones (the
// distance of points along them outside the hull), as limb recombination
// weighs them.
// With keypoint rays, less each ray's distance from its joint in voxels
// (capped), times its confidence and RefineOptions::keypoint_weight.
double Explained(const DistanceField& df, const std::vector<Eigen::Vector3d>& surface, const BodyModel& model,
                 double scale, float support_voxels, const double* root, const double (*dir)[3],
                 std::span<const JointRay> keypoints = {}, const RefineOptions* o = nullptr) {
  JointPositions cur;
  Positions(model, root, dir, &cur);
  double pos[kNumJoints][3];
  for (int j = 0; j < kNumJoints; ++j)
    for (int k = 0; k < 3; ++k) pos[j][k] = cur[j][k];
  const std::vector<CapsuleDef>& caps = Capsules();
  std::vector<std::array<double, 7>> seg(caps.size());
  const double voxel = df.voxel;
  double unsupported = 0;
  for (size_t c = 0; c < caps.size(); ++c) {
    Endpoints(caps[c], pos, scale, seg[c].data(), seg[c].data() + 3);
    seg[c][6] = caps[c].radius * scale * (IsTrunk(caps[c]) ? model.trunk_scale : 1.0) + 1.5 * voxel;
    for (int s = 1; s <= 3; ++s) {
      const double t = s / 4.0;
      double q[3];
      for (int k = 0; k < 3; ++k) q[k] = seg[c][k] + t * (seg[c][3 + k] - seg[c][k]);
      unsupported += df.Sample(q) / voxel;
    }
  }
  std::vector<std::pair<PreparedSegment, double>> prepared;
  for (const auto& sg : seg) prepared.emplace_back(PreparedSegment(sg.data(), sg.data() + 3), sg[6]);
  int covered = 0;
  for (const Eigen::Vector3d& v : surface) {
    for (const auto& [sg, r] : prepared) {
      if (sg.Within(v.data(), r)) {
        ++covered;
        break;
      }
    }
  }
  double off = 0;
  if (o != nullptr && o->keypoint_weight > 0)
    for (const JointRay& ray : keypoints)
      off += ray.confidence * std::min(RayDistance(ray, cur[ray.joint].cast<double>()), double(o->keypoint_cap_m));
  return covered - support_voxels * unsupported - (o ? o->keypoint_weight : 0.0) * off / voxel;
}

// The fit's unknowns for a start pose: root position, unit bone directions.
void StartFrom(const JointPositions& start, double* root, double (*dir)[3]) {
  for (int k = 0; k < 3; ++k) root[k] = start[0][k];
  for (int j = 1; j < kNumJoints; ++j) {
    Eigen::Vector3d d = (start[j] - start[JointParent(j)]).cast<double>();
    if (d.norm() < 1e-6) d = Eigen::Vector3d::UnitZ();
    d.normalize();
    for (int k = 0; k < 3; ++k) dir[j][k] = d[k];
  }
}

// Hybrid mode's start: `from` with every joint the rays place (RayPoints)
// moved to the rays' confidence-weighted least-squares point (bones kept
// at the model's lengths: each joint goes along the direction from its
// placed parent towards its point). False when no joint was seen twice.
bool KeypointStart(const BodyModel& model, const JointPositions& from, std::span<const JointRay> keypoints,
                   double max_rms_m, JointPositions* out) {
  std::array<bool, kNumJoints> seen{};
  std::array<Eigen::Vector3d, kNumJoints> point;
  if (RayPoints(keypoints, max_rms_m, &point, &seen) == 0) return false;
  JointPositions pos = from;
  // The root between the hips when both are seen (the model's pelvis is
  // their midpoint's neighbour; the offset is kept from `from`).
  if (seen[kLHip] && seen[kRHip]) {
    const Eigen::Vector3f mid = (0.5 * (point[kLHip] + point[kRHip])).cast<float>();
    pos[kPelvis] = mid + (from[kPelvis] - 0.5f * (from[kLHip] + from[kRHip]));
  }
  for (int j = 1; j < kNumJoints; ++j) {
    const int par = JointParent(j);
    Eigen::Vector3f d = from[j] - from[par];
    if (seen[j]) d = point[j].cast<float>() - pos[par];
    if (d.norm() < 1e-6f) d = Eigen::Vector3f::UnitZ();
    pos[j] = pos[par] + model.bone_m[j] * d.normalized();
  }
  *out = pos;
  return true;
}

}  // namespace

Status PoseRefiner::Refine(std::span<const Eigen::Vector3f> voxels, float voxel_size_m,
                           const BodyModel& model, const JointPositions& init,
                           std::span<const JointPositions> alternatives,
                           const JointPositions* previous, float dt_s, RefineResult* out,
                           const JointPositions* predicted, std::span<const Camera> cameras,
                           std::span<const JointRay> keypoints) const {
  VOXCAP_RETURN_IF_ERROR(o_.Check());
  for (const JointRay& ray : keypoints)
    if (ray.joint < 0 || ray.joint >= kNumJoints || !ray.origin.allFinite() || !ray.direction.allFinite() ||
        std::abs(ray.direction.norm() - 1) > 1e-6 || !(ray.confidence >= 0 && ray.confidence <= 1))
      return InvalidArgumentError("refine: a keypoint ray needs a joint, a finite origin, a unit direction "
                                  "and a confidence in [0, 1]");
  if (voxels.empty()) return InvalidArgumentError("refine: no voxels");
  if (!(voxel_size_m > 0)) return InvalidArgumentError("refine: voxel size must be positive");
  for (int j = 1; j < kNumJoints; ++j)
    if (!(model.bone_m[j] > 0)) return InvalidArgumentError("refine: bone lengths must be set");
  static thread_local DistanceField field;
  BuildField(voxels, voxel_size_m, 0.09f, &field);
  const DistanceField& df = field;

  // Surface voxels (an empty 6-neighbour), evenly subsampled; the
  // silhouette rays from all of them.
  std::vector<Eigen::Vector3d> surface;
  std::vector<SilhouetteRay> rays;
  {
    const int nx = df.nx, ny = df.ny;
    const size_t sx = 1, sy = nx, sz = size_t(nx) * ny;
    for (size_t i = 0; i < df.occ.size(); ++i) {
      if (!df.occ[i]) continue;
      if (df.occ[i - sx] && df.occ[i + sx] && df.occ[i - sy] && df.occ[i + sy] &&
          df.occ[i - sz] && df.occ[i + sz])
        continue;  // the margin keeps the neighbours in range
      const int x = static_cast<int>(i % nx), y = static_cast<int>(i / nx % ny),
                z = static_cast<int>(i / sz);
      surface.push_back((df.origin + voxel_size_m * Eigen::Vector3f(x, y, z)).cast<double>());
    }
    if (o_.silhouette_weight > 0 && !cameras.empty()) {
      const int per_view = std::max(
          1, std::min(o_.silhouette_rays, o_.silhouette_max_rays / static_cast<int>(cameras.size())));
      SilhouetteRays(surface, voxel_size_m, cameras, per_view, &rays);
    }
    if (static_cast<int>(surface.size()) > o_.max_voxels) {
      std::vector<Eigen::Vector3d> sub;
      sub.reserve(o_.max_voxels);
      const double step = double(surface.size()) / o_.max_voxels;
      for (int k = 0; k < o_.max_voxels; ++k) sub.push_back(surface[size_t(k * step)]);
      surface.swap(sub);
    }
  }

  Problem pb{&model, &df, &o_, model.height_m / 1.75};
  pb.ray_slack = o_.silhouette_slack_voxels * voxel_size_m;
  double root[3];
  double dir[kNumJoints][3] = {};
  // Hybrid mode: the start the keypoints make, where it explains the voxels
  // and the keypoints better than the decoded pose (a motion the codebook
  // does not hold decodes to a pose whose fit stays in the wrong basin).
  JointPositions keypoint_start;
  const JointPositions* start = &init;
  StartFrom(init, root, dir);
  if (o_.keypoint_weight > 0 && KeypointStart(model, init, keypoints, o_.keypoint_start_rms_m, &keypoint_start)) {
    double kroot[3], kdir[kNumJoints][3] = {};
    StartFrom(keypoint_start, kroot, kdir);
    if (Explained(df, surface, model, pb.scale, o_.recombine_support_voxels, kroot, kdir, keypoints, &o_) >
        Explained(df, surface, model, pb.scale, o_.recombine_support_voxels, root, dir, keypoints, &o_)) {
      start = &keypoint_start;
      std::copy(kroot, kroot + 3, root);
      std::copy(&kdir[0][0], &kdir[0][0] + 3 * kNumJoints, &dir[0][0]);
    }
  }
  const std::vector<CapsuleDef>& caps = Capsules();
  out->limbs_replaced = 0;
  out->started_from_prediction = false;
  // Limb moves are measured from the previous frame, or, on a track's first
  // frame, from the decoded pose with a wider allowance (no history yet, and
  // a fresh track's voxels may still carry phantom volume).
  auto recombine = [&](double* r, double (*d)[3]) {
    if (!o_.recombine_limbs || alternatives.empty()) return 0;
    return RecombineLimbs(df, surface, model, pb.scale, alternatives, o_.recombine_support_voxels,
                          previous ? previous : &init,
                          previous ? o_.limb_speed_m_s * std::max(dt_s, 1.0f / 120) : o_.first_frame_allowance_m,
                          o_.recombine_temporal_voxels, r, d);
  };
  out->limbs_replaced = recombine(root, dir);
  // A second start: the predicted pose (RefineOptions::track_hypothesis).
  bool second = o_.track_hypothesis && predicted;
  double proot[3];
  double pdir[kNumJoints][3] = {};
  int preplaced = 0;
  if (second) {
    StartFrom(*predicted, proot, pdir);
    preplaced = recombine(proot, pdir);
  }
  std::vector<uint32_t> masks(caps.size());
  for (size_t c = 0; c < caps.size(); ++c) masks[c] = NeededJoints(caps[c]);
  const SurfaceArrays arrays(surface);
  const RayArrays ray_arrays(rays);
  std::vector<double> radius(caps.size());
  for (size_t c = 0; c < caps.size(); ++c)
    radius[c] = caps[c].radius * pb.scale * (IsTrunk(caps[c]) ? model.trunk_scale : 1.0);
  const double smooth =
      o_.smooth_weight * std::min(1.0, (1.0 / 30) / std::max(1e-3f, dt_s));

  out->iterations = 0;
  // The ICP fit of (root, dir), its prior holding to `from`; with `lengths`
  // (the body fit), the bone groups' length factors too, and no smoothness
  // (the previous frame's bones are the model's).
  auto fit = [&](double* root, double (*dir)[3], const JointPositions& from, double* lengths) {
    Problem q = pb;
    q.lengths = lengths != nullptr;
    // The body fit starts from the frame's fit: the voxels, not the pull to
    // where the bones ended, decide where the longer or shorter bones go.
    q.prior_weight = lengths ? o_.body_pose_prior_weight : o_.prior_weight;
    const JointPositions* prev = lengths ? nullptr : previous;
    for (int round = 0; round < o_.icp_rounds; ++round) {
      // Assign every surface voxel to the capsule whose surface is nearest.
      JointPositions cur;
      Positions(lengths ? Scaled(model, lengths) : model, root, dir, &cur);
      double pos[kNumJoints][3];
      for (int j = 0; j < kNumJoints; ++j)
        for (int k = 0; k < 3; ++k) pos[j][k] = cur[j][k];
      std::vector<std::array<double, 6>> seg(caps.size());
      for (size_t c = 0; c < caps.size(); ++c)
        Endpoints(caps[c], pos, pb.scale, seg[c].data(), seg[c].data() + 3);
      std::vector<std::vector<Eigen::Vector3d>> assigned(caps.size());
      Eigen::ArrayXi arg;
      Eigen::ArrayXd best;
      NearestCapsules(arrays, seg, radius, &arg, &best);
      for (size_t i = 0; i < surface.size(); ++i) assigned[static_cast<size_t>(arg[i])].push_back(surface[i]);
      // And every silhouette ray to the capsule it passes nearest (beyond
      // the capsule's surface).
      std::vector<std::vector<SilhouetteRay>> ray_assigned(caps.size());
      if (!rays.empty()) {
        NearestCapsulesToRays(ray_arrays, seg, radius, &arg, &best);
        for (size_t i = 0; i < rays.size(); ++i) ray_assigned[static_cast<size_t>(arg[i])].push_back(rays[i]);
      }

      ceres::Problem problem;
      auto* sphere = new ceres::SphereManifold<3>();
      problem.AddParameterBlock(root, 3);
      for (int j = 1; j < kNumJoints; ++j) problem.AddParameterBlock(dir[j], 3, sphere);
      for (size_t c = 0; c < caps.size(); ++c) {
        auto* cost = new CapsuleCost{&q, caps[c], masks[c], std::move(assigned[c]), std::move(ray_assigned[c])};
        problem.AddResidualBlock(MakeCost(cost, masks[c]), nullptr, Blocks(masks[c], root, dir, lengths));
      }
      const uint32_t all = (1u << kNumJoints) - 1;
      auto* prior = new PriorCost{&q, from, prev, smooth};
      problem.AddResidualBlock(MakeCost(prior, all), nullptr, Blocks(all, root, dir, lengths));
      if (o_.keypoint_weight > 0)
        for (const JointRay& ray : keypoints) {
          if (!(ray.confidence > 0)) continue;
          uint32_t mask = 0;
          for (int j = ray.joint; j >= 0; j = JointParent(j)) mask |= 1u << j;
          auto* loss = new ceres::ScaledLoss(new ceres::HuberLoss(o_.keypoint_scale_m),
                                             double(o_.keypoint_weight) * o_.keypoint_weight * ray.confidence,
                                             ceres::TAKE_OWNERSHIP);
          problem.AddResidualBlock(MakeCost(new KeypointCost{&q, mask, ray.joint, ray.origin, ray.direction}, mask),
                                   loss, Blocks(mask, root, dir, lengths));
        }
      if (lengths) {
        problem.AddResidualBlock(MakeCost(new LengthPriorCost{&q}, 0), nullptr, Blocks(0, root, dir, lengths));
        for (int g = 0; g < kBodyGroups; ++g) {
          problem.SetParameterLowerBound(lengths, g, o_.body_min_factor);
          problem.SetParameterUpperBound(lengths, g, o_.body_max_factor);
        }
      }

      ceres::Solver::Options so;
      so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
      so.max_num_iterations = lengths ? o_.body_iterations : o_.iterations;
      so.function_tolerance = o_.function_tolerance;
      so.num_threads = 1;
      so.logging_type = ceres::SILENT;
      so.minimizer_progress_to_stdout = false;
      ceres::Solver::Summary summary;
      ceres::Solve(so, &problem, &summary);
      if (round == 0) out->initial_cost = summary.initial_cost;
      out->final_cost = summary.final_cost;
      out->iterations += static_cast<int>(summary.iterations.size());
      // Ceres owns the manifold through the problem (one instance, shared).
    }
  };
  fit(root, dir, *start, nullptr);
  JointPositions pstart;
  if (second) {
    // A fit that ended where the prediction starts is in the prediction's
    // basin already: the second fit would end there too.
    Positions(model, proot, pdir, &pstart);
    JointPositions fitted;
    Positions(model, root, dir, &fitted);
    float farthest = 0;
    for (int j = 0; j < kNumJoints; ++j) farthest = std::max(farthest, (fitted[j] - pstart[j]).norm());
    second = farthest > o_.same_basin_voxels * voxel_size_m;
  }
  // Where the two fits disagree, the joint is uncertain (see confidence).
  std::array<float, kNumJoints> disagreement{};
  if (second) {
    const int iterations = out->iterations;
    const double initial = out->initial_cost, final_cost = out->final_cost;
    fit(proot, pdir, pstart, nullptr);
    out->iterations += iterations;
    JointPositions a, b;
    Positions(model, root, dir, &a);
    Positions(model, proot, pdir, &b);
    for (int j = 0; j < kNumJoints; ++j) disagreement[j] = (a[j] - b[j]).norm();
    // The fit that explains the voxels better (data terms only: the
    // smoothness term would favour the prediction by construction).
    if (Explained(df, surface, model, pb.scale, o_.recombine_support_voxels, proot, pdir, keypoints, &o_) >
        Explained(df, surface, model, pb.scale, o_.recombine_support_voxels, root, dir, keypoints, &o_)) {
      std::copy(proot, proot + 3, root);
      std::copy(&pdir[0][0], &pdir[0][0] + 3 * kNumJoints, &dir[0][0]);
      out->limbs_replaced = preplaced;
      out->started_from_prediction = true;
    } else {
      out->initial_cost = initial;
      out->final_cost = final_cost;
    }
  }
  Positions(model, root, dir, &out->joints);
  {
    // Trunk thickness: surface voxels whose nearest capsule is the trunk's.
    double pos[kNumJoints][3];
    for (int j = 0; j < kNumJoints; ++j)
      for (int k = 0; k < 3; ++k) pos[j][k] = out->joints[j][k];
    std::vector<float> excess;
    std::vector<std::array<double, 6>> seg(caps.size());
    for (size_t c = 0; c < caps.size(); ++c)
      Endpoints(caps[c], pos, pb.scale, seg[c].data(), seg[c].data() + 3);
    Eigen::ArrayXi arg;
    Eigen::ArrayXd best;
    NearestCapsules(arrays, seg, radius, &arg, &best);
    for (Eigen::Index i = 0; i < arg.size(); ++i)
      if (IsTrunk(caps[static_cast<size_t>(arg[i])])) excess.push_back(static_cast<float>(best[i]));
    out->trunk_excess_m = 0;
    if (!excess.empty()) {
      std::nth_element(excess.begin(), excess.begin() + excess.size() / 2, excess.end());
      out->trunk_excess_m = excess[excess.size() / 2];
    }
  }

  // Confidence: how much of each joint's bone (to its parent; the pelvis uses
  // the spine) lies inside the hull.
  for (int j = 0; j < kNumJoints; ++j) {
    const int a = j == 0 ? kPelvis : JointParent(j), b = j == 0 ? kChest : j;
    constexpr int kSamples = 6;
    int inside = 0;
    for (int s = 0; s <= kSamples; ++s) {
      const Eigen::Vector3f q = out->joints[a] + (out->joints[b] - out->joints[a]) * (float(s) / kSamples);
      const double qd[3] = {q.x(), q.y(), q.z()};
      if (df.Sample(qd) <= 1.0 * voxel_size_m) ++inside;
    }
    out->confidence[j] = static_cast<float>(inside) / (kSamples + 1);
    // Two fits from different starts that place the joint apart: which of
    // them is right is not known well.
    if (o_.disagreement_scale_m > 0) {
      const float x = disagreement[j] / o_.disagreement_scale_m;
      out->confidence[j] *= std::exp(-x * x);
    }
  }
  // Hybrid mode: a joint that two or more views' keypoints place (each ray
  // within twice keypoint_scale_m of it) is as confident as they are,
  // whatever the hull shows of its bone.
  if (o_.keypoint_weight > 0 && !keypoints.empty()) {
    std::array<int, kNumJoints> agree{};
    std::array<float, kNumJoints> sum{};
    for (const JointRay& ray : keypoints)
      if (RayDistance(ray, out->joints[ray.joint].cast<double>()) <= 2.0 * o_.keypoint_scale_m) {
        ++agree[ray.joint];
        sum[ray.joint] += ray.confidence;
      }
    for (int j = 0; j < kNumJoints; ++j)
      if (agree[j] >= 2) out->confidence[j] = std::max(out->confidence[j], sum[j] / agree[j]);
  }

  // The body fit (RefineOptions::fit_body): from the kept fit, the bone
  // groups' lengths free, on a frame where every joint is confidently placed.
  out->body_fitted = false;
  if (o_.fit_body &&
      *std::min_element(out->confidence.begin(), out->confidence.end()) >= o_.body_min_confidence) {
    double lengths[kBodyGroups];
    std::fill(lengths, lengths + kBodyGroups, 1.0);
    const double initial = out->initial_cost, final_cost = out->final_cost;
    const JointPositions from = out->joints;
    fit(root, dir, from, lengths);
    out->initial_cost = initial;
    out->final_cost = final_cost;
    out->body_bone_m = Scaled(model, lengths).bone_m;
    out->body_fitted = true;
  }
  return OkStatus();
}

}  // namespace voxcap
