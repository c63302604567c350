#include "sim/mocap.h"

#include "core/stats.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

namespace voxcap {
namespace {

// Candidate BVH names per point, in priority order. Families: CMU cgspeed
// MotionBuilder (Hips/LeftUpLeg/LeftArm), CMU cgspeed 3dsMax (LeftHip/
// LeftShoulder/LeftCollar), direct AMC->BVH (lfemur/lhumerus), Daz (lThigh/
// lShldr), iClone CC (CC_Base_L_Thigh), Bandai (UpperLeg_L), Perfume
// (LeftHip/LeftShoulder). Order matters where names collide: in MotionBuilder
// files "LeftShoulder" is the clavicle and "LeftArm" the shoulder joint, so
// LeftArm is tried first. "{L}" expands to Left/Right, "{l}" to l/r, "{S}" to L/R.
struct Candidates {
  int point;
  std::vector<std::string> names;
};

const std::vector<Candidates>& Table() {
  static const std::vector<Candidates> kTable = {
      {kNeck, {"lowerneck", "Neck", "neck", "CC_Base_NeckTwist01"}},
      {kHead, {"Head", "head", "CC_Base_Head"}},
      {kChest, {"Spine1", "Chest2", "thorax", "chest", "CC_Base_Spine02", "Chest"}},
      {kLShoulder,
       {"{L}Arm", "{l}humerus", "{l}Shldr", "CC_Base_{S}_Upperarm", "UpperArm_{S}", "{L}Shoulder"}},
      {kLElbow,
       {"{L}ForeArm", "{l}radius", "{l}ForeArm", "CC_Base_{S}_Forearm", "LowerArm_{S}",
        "{L}Elbow"}},
      {kLWrist, {"{L}Hand", "{l}wrist", "{l}Hand", "CC_Base_{S}_Hand", "Hand_{S}", "{L}Wrist"}},
      {kLHip, {"{L}UpLeg", "{l}femur", "{l}Thigh", "CC_Base_{S}_Thigh", "UpperLeg_{S}", "{L}Hip"}},
      {kLKnee, {"{L}Leg", "{l}tibia", "{l}Shin", "CC_Base_{S}_Calf", "LowerLeg_{S}", "{L}Knee"}},
      {kLAnkle, {"{L}Foot", "{l}foot", "{l}Foot", "CC_Base_{S}_Foot", "Foot_{S}", "{L}Ankle"}},
      {kLToe,
       {"{L}ToeBase", "{L}Toe", "{l}toes", "CC_Base_{S}_ToeBase", "Toes_{S}", "{l}Foot_end"}},
  };
  return kTable;
}

std::string Expand(const std::string& pattern, bool left) {
  std::string s = pattern;
  auto rep = [&](const std::string& key, const std::string& val) {
    for (size_t p = s.find(key); p != std::string::npos; p = s.find(key)) s.replace(p, key.size(), val);
  };
  rep("{L}", left ? "Left" : "Right");
  rep("{l}", left ? "l" : "r");
  rep("{S}", left ? "L" : "R");
  return s;
}

int RightOf(int left_point) {
  if (left_point == kLToe) return kRToe;
  return JointMirror(left_point);
}

// The common convention (docs/skeleton.md, "How alike the families are"):
// the families agree on the pelvis (the hips' midpoint) and on the head
// joint at the skull's base (pelvis-to-head spine 0.34-0.39 of the height
// in all seven), not on where along that spine their chest and neck joints
// sit (the neck 0.12-0.13 of the height below the head in the CMU
// families, 0.04-0.06 in the others). Chest and neck go to the shares of
// the spine's length (along the family's own pelvis-chest-neck-head
// polyline, so its curve is kept) that the CMU families' medians give, and
// the head top to the CMU share of the spine beyond the head, along the
// neck-to-head direction. Shoulders are left as they are: where a family's
// shoulders are narrow its elbows hang under them, a narrower character's
// build, not a convention.
constexpr double kChestShare = 0.149 / 0.358, kNeckShare = (0.149 + 0.079) / 0.358;
constexpr double kHeadTopShare = 0.066 / 0.358;

void ApplyCommonConvention(BodyPoints* points) {
  BodyPoints& b = *points;
  const Eigen::Vector3d chain[4] = {b[kPelvis], b[kChest], b[kNeck], b[kHead]};
  double seg[3], total = 0;
  for (int k = 0; k < 3; ++k) total += seg[k] = (chain[k + 1] - chain[k]).norm();
  if (!(total > 1e-6)) return;
  auto at = [&](double share) {
    double d = share * total;
    for (int k = 0; k < 3; ++k) {
      if (d <= seg[k] || k == 2) {
        const double t = seg[k] > 1e-9 ? std::clamp(d / seg[k], 0.0, 1.0) : 0.0;
        return Eigen::Vector3d(chain[k] + t * (chain[k + 1] - chain[k]));
      }
      d -= seg[k];
    }
    return chain[3];
  };
  b[kChest] = at(kChestShare);
  b[kNeck] = at(kNeckShare);
  const Eigen::Vector3d up = b[kHead] - b[kNeck];
  if (up.norm() > 1e-6) b[kHeadTop] = b[kHead] + kHeadTopShare * total * up.normalized();
}

}  // namespace

std::string SkeletonFamily(const BvhMotion& bvh) {
  auto has = [&](const char* name) { return bvh.FindJoint(name) >= 0; };
  // Most specific first: several families share generic names (LeftHip).
  if (has("joint_Root")) return "bandai";
  if (has("CC_Base_Hip") || has("RL_BoneRoot")) return "iclone";
  if (has("lfemur")) return "cmu-amc";
  if (has("lThigh")) return "daz";
  if (has("lowerneck")) return "cmu-3dsmax";
  if (has("LeftUpLeg")) return "cmu-mb";
  if (has("LeftHip") && has("Chest2")) return "perfume";
  return "unknown";
}

Eigen::Vector3d FacingDirection(const BodyPoints& p) {
  Eigen::Vector3d left = p[kLHip] - p[kRHip];
  left.z() = 0;
  Eigen::Vector3d f = left.cross(Eigen::Vector3d::UnitZ());
  if (f.norm() < 1e-9) return Eigen::Vector3d::UnitX();
  return f.normalized();
}

BodyPoints MocapClip::Sample(double t) const {
  const double f = std::clamp(t * fps, 0.0, static_cast<double>(frames.size() - 1));
  const size_t i = static_cast<size_t>(std::floor(f));
  const size_t k = std::min(i + 1, frames.size() - 1);
  const double a = f - i;
  BodyPoints out;
  for (int j = 0; j < kNumBodyPoints; ++j) out[j] = (1 - a) * frames[i][j] + a * frames[k][j];
  return out;
}

StatusOr<MocapClip> ClipFromBvh(const BvhMotion& bvh, const std::string& name,
                                const MocapOptions& options) {
  MocapClip clip;
  clip.name = name;
  clip.fps = 1.0 / bvh.frame_time;
  if (bvh.num_frames < 1) return InvalidArgumentError(name + ": the clip has no frames");
  clip.source_joint.fill(-1);
  for (const Candidates& c : Table()) {
    const bool sided = c.point == kLToe || JointMirror(c.point) != c.point;
    for (int side = 0; side < (sided ? 2 : 1); ++side) {
      const int point = side == 0 ? c.point : RightOf(c.point);
      for (const std::string& pattern : c.names) {
        const int j = bvh.FindJoint(Expand(pattern, side == 0));
        if (j >= 0) {
          clip.source_joint[point] = j;
          break;
        }
      }
    }
  }
  for (int p : {kNeck, kHead, kLShoulder, kRShoulder, kLElbow, kRElbow, kLWrist, kRWrist, kLHip,
                kRHip, kLKnee, kRKnee, kLAnkle, kRAnkle}) {
    if (clip.source_joint[p] < 0) {
      return InvalidArgumentError(name + ": cannot map the skeleton: no joint found for '" +
                                  std::string(JointName(p)) + "' (unknown BVH naming)");
    }
  }
  if (clip.source_joint[kChest] < 0) {
    // Fall back to the spine joint nearest the neck's parent chain.
    const int parent = bvh.joints[clip.source_joint[kNeck]].parent;
    clip.source_joint[kChest] = parent >= 0 ? parent : clip.source_joint[kNeck];
  }
  // Head top: the head's end site when it has real length, else extrapolated.
  const int head_end = bvh.FindJoint(bvh.joints[clip.source_joint[kHead]].name + "_end");

  // FK for every frame in file units and axes.
  std::vector<std::vector<Eigen::Vector3d>> fk(bvh.num_frames);
  for (int f = 0; f < bvh.num_frames; ++f) bvh.ForwardKinematics(f, &fk[f]);

  // Up axis: the file axis along which the head sits above the ankles, on average.
  Eigen::Vector3d up_sum = Eigen::Vector3d::Zero();
  for (int f = 0; f < bvh.num_frames; ++f) {
    const auto& p = fk[f];
    up_sum += p[clip.source_joint[kHead]] -
              0.5 * (p[clip.source_joint[kLAnkle]] + p[clip.source_joint[kRAnkle]]);
  }
  if (options.up_axis >= 0 && options.up_axis < 3) {
    clip.up_axis = options.up_axis;
  } else {
    up_sum.cwiseAbs().maxCoeff(&clip.up_axis);
  }
  clip.up_sign = up_sum[clip.up_axis] >= 0 ? 1 : -1;
  Eigen::Vector3d e_up = Eigen::Vector3d::Zero();
  e_up[clip.up_axis] = clip.up_sign;
  Eigen::Vector3d e_b = Eigen::Vector3d::Zero();
  e_b[clip.up_axis == 0 ? 1 : 0] = 1;
  Eigen::Matrix3d z_up;  // rows: new x, new y, new z expressed in file axes
  z_up.row(0) = e_b.transpose();
  z_up.row(1) = e_up.cross(e_b).transpose();
  z_up.row(2) = e_up.transpose();

  // Units: the scale that makes the standing height most human (about 1.7 m).
  std::vector<double> heights;
  heights.reserve(bvh.num_frames);
  for (int f = 0; f < bvh.num_frames; ++f) {
    const auto& p = fk[f];
    const double top = e_up.dot(p[clip.source_joint[kHead]]);
    const double bottom = std::min(e_up.dot(p[clip.source_joint[kLAnkle]]),
                                   e_up.dot(p[clip.source_joint[kRAnkle]]));
    heights.push_back(top - bottom);
  }
  const double file_height = NearestRank(heights, 0.95);
  if (!(file_height > 0)) return InvalidArgumentError(name + ": degenerate skeleton (zero height)");
  if (options.unit_m > 0) {
    clip.unit_m = options.unit_m;
  } else {
    // metres, centimetres, CMU ASF units (1/0.45 inch), inches, millimetres
    const double kUnits[] = {1.0, 0.01, 0.0254 / 0.45, 0.0254, 0.001};
    double best = 1e9;
    for (double u : kUnits) {
      const double err = std::abs(std::log(file_height * u / 1.5));  // head joint, not top
      if (err < best) {
        best = err;
        clip.unit_m = u;
      }
    }
  }

  const Eigen::Matrix3d to_world = clip.unit_m * z_up;
  // In the CMU cgspeed skeletons the thorax joint and the neck joint coincide
  // (the neck's OFFSET is zero); the chest is then the joint below.
  for (int guard = 0; guard < 3; ++guard) {
    const int chest = clip.source_joint[kChest];
    const double d = (fk[0][chest] - fk[0][clip.source_joint[kNeck]]).norm() * clip.unit_m;
    if (d >= 0.05 || bvh.joints[chest].parent < 0) break;
    clip.source_joint[kChest] = bvh.joints[chest].parent;
  }
  clip.frames.resize(bvh.num_frames);
  for (int f = 0; f < bvh.num_frames; ++f) {
    const auto& p = fk[f];
    BodyPoints& b = clip.frames[f];
    for (int k = 0; k < kNumBodyPoints; ++k) {
      if (clip.source_joint[k] >= 0) b[k] = to_world * p[clip.source_joint[k]];
    }
    // Derived points, in metres.
    const Eigen::Vector3d neck_to_head = b[kHead] - b[kNeck];
    Eigen::Vector3d head_top;
    if (head_end >= 0 && (p[head_end] - p[clip.source_joint[kHead]]).norm() * clip.unit_m > 0.04) {
      head_top = to_world * p[head_end];
    } else {
      head_top = b[kHead] + 0.10 * neck_to_head.normalized();
    }
    b[kHeadTop] = head_top;
    // Pelvis = midpoint of the hip joints: the same anatomical point in every
    // skeleton family (their root joints sit at different heights).
    b[kPelvis] = 0.5 * (b[kLHip] + b[kRHip]);
    for (int side = 0; side < 2; ++side) {
      const int wrist = side ? kRWrist : kLWrist, elbow = side ? kRElbow : kLElbow;
      const int tip = side ? kRHandTip : kLHandTip;
      b[tip] = b[wrist] + 0.17 * (b[wrist] - b[elbow]).normalized();
      const int toe = side ? kRToe : kLToe, ankle = side ? kRAnkle : kLAnkle;
      if (clip.source_joint[toe] < 0 || (b[toe] - b[ankle]).norm() < 0.03) {
        // No toe joint: a foot pointing forward from the ankle.
        b[toe] = b[ankle] + 0.14 * FacingDirection(b) - Eigen::Vector3d(0, 0, 0.05);
      }
    }
  }
  if (options.common_convention) {
    for (BodyPoints& b : clip.frames) ApplyCommonConvention(&b);
  }
  // Floor: the lowest foot point sits on z = 0 in most frames (5th percentile, so
  // jumps and a few bad frames do not lift the floor).
  std::vector<double> lows;
  std::vector<double> tops;
  for (const BodyPoints& b : clip.frames) {
    lows.push_back(std::min({b[kLAnkle].z(), b[kRAnkle].z(), b[kLToe].z(), b[kRToe].z()}));
  }
  const double floor_z = NearestRank(lows, 0.05) - 0.02;  // toe/ankle joints sit ~2 cm above sole
  for (BodyPoints& b : clip.frames) {
    for (Eigen::Vector3d& p : b) p.z() -= floor_z;
    // Standing height from segment lengths, so posture (a stoop, a crouch, a
    // jump) does not change it: legs + spine + head, plus ~6 cm ankle-to-sole.
    auto len = [&](int a, int c) { return (b[a] - b[c]).norm(); };
    const double legs = 0.5 * (len(kLAnkle, kLKnee) + len(kLKnee, kLHip) + len(kRAnkle, kRKnee) +
                               len(kRKnee, kRHip));
    tops.push_back(legs + len(kPelvis, kChest) + len(kChest, kNeck) + len(kNeck, kHead) +
                   len(kHead, kHeadTop) + 0.06);
  }
  clip.height_m = NearestRank(tops, 0.5);
  return clip;
}

StatusOr<MocapClip> LoadMocapClip(const std::string& path, const MocapOptions& options) {
  VOXCAP_ASSIGN_OR_RETURN(BvhMotion bvh, ReadBvh(path));
  return ClipFromBvh(bvh, std::filesystem::path(path).stem().string(), options);
}

}  // namespace voxcap
