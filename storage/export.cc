#include "storage/export.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "core/joints.h"
#include "core/text.h"

namespace voxcap {

StatusOr<ExportFormat> ParseExportFormat(std::string_view name) {
  if (name == "csv") return ExportFormat::kCsv;
  if (name == "jsonl") return ExportFormat::kJsonLines;
  if (name == "trc") return ExportFormat::kTrc;
  if (name == "bvh") return ExportFormat::kBvh;
  return InvalidArgumentError("format: " + (name.empty() ? std::string("not set") : Printable(name)) +
                              " (expected csv, jsonl, trc or bvh)");
}

namespace {

constexpr int kPage = 2000;        // poses read from the store at a time
constexpr size_t kChunk = 64 << 10;

// Buffers output and hands it to the sink in chunks.
class Chunker {
 public:
  explicit Chunker(const std::function<bool(const std::string&)>& sink) : sink_(sink) {}
  bool Add(const std::string& s) {
    buf_ += s;
    return buf_.size() < kChunk || Emit();
  }
  bool Emit() {
    if (buf_.empty()) return true;
    const bool ok = sink_(buf_);
    buf_.clear();
    return ok;
  }

 private:
  const std::function<bool(const std::string&)>& sink_;
  std::string buf_;
};

Status Cancelled() { return Status(StatusCode::kCancelled, "export: the receiver stopped"); }

// Every pose of one track, page by page.
template <typename F>
Status ForEachPose(Store& store, int64_t session, int track, F f) {
  int64_t after = -1;
  while (true) {
    VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> page,
                            store.Poses(session, track, INT64_MIN, INT64_MAX, after, kPage));
    for (const StoredPose& p : page) {
      if (!f(p)) return Cancelled();
    }
    if (static_cast<int>(page.size()) < kPage) return OkStatus();
    after = page.back().frame;
  }
}

std::string Fmt(const char* format, double v) {
  char b[48];
  std::snprintf(b, sizeof b, format, v);
  return b;
}

Status WriteCsv(Store& store, int64_t session, const std::vector<int>& tracks, Chunker& out) {
  std::string header = "frame,timestamp_us,track";
  for (int j = 0; j < kNumJoints; ++j) {
    for (const char* axis : {"x", "y", "z"}) header += "," + std::string(JointName(j)) + "_" + axis;
  }
  for (int j = 0; j < kNumJoints; ++j) header += "," + std::string(JointName(j)) + "_confidence";
  if (!out.Add(header + "\n")) return Cancelled();
  for (int t : tracks) {
    VOXCAP_RETURN_IF_ERROR(ForEachPose(store, session, t, [&](const StoredPose& p) {
      std::string row = std::to_string(p.frame) + "," + std::to_string(p.timestamp_us) + "," +
                        std::to_string(t);
      for (float v : p.pose.joints) row += "," + Fmt("%.4f", v);
      for (float v : p.pose.confidence) row += "," + Fmt("%.3f", v);
      return out.Add(row + "\n");
    }));
  }
  return OkStatus();
}

Status WriteJsonLines(Store& store, int64_t session, const std::vector<int>& tracks, Chunker& out) {
  for (int t : tracks) {
    VOXCAP_RETURN_IF_ERROR(ForEachPose(store, session, t, [&](const StoredPose& p) {
      nlohmann::json joints = nlohmann::json::array();
      for (size_t j = 0; j + 2 < p.pose.joints.size(); j += 3) {
        joints.push_back({p.pose.joints[j], p.pose.joints[j + 1], p.pose.joints[j + 2]});
      }
      nlohmann::json line = {{"frame", p.frame},
                             {"timestamp_us", p.timestamp_us},
                             {"track", t},
                             {"joints", joints},
                             {"confidence", p.pose.confidence},
                             {"centroid", p.pose.centroid},
                             {"voxels", p.pose.voxels}};
      return out.Add(line.dump() + "\n");
    }));
  }
  return OkStatus();
}

// Poses of one track in memory (TRC and BVH need the frame count and rate
// in their headers before the first frame).
StatusOr<std::vector<StoredPose>> AllPoses(Store& store, int64_t session, int track) {
  std::vector<StoredPose> all;
  VOXCAP_RETURN_IF_ERROR(ForEachPose(store, session, track, [&](const StoredPose& p) {
    if (static_cast<int>(p.pose.joints.size()) == 3 * kNumJoints) all.push_back(p);
    return true;
  }));
  if (all.empty()) {
    return NotFoundError("session " + std::to_string(session) + " has no poses of track " +
                         std::to_string(track));
  }
  return all;
}

// Frames per second from the median capture interval (30 when unknown).
double FrameRate(const std::vector<StoredPose>& poses) {
  std::vector<double> dt;
  for (size_t i = 1; i < poses.size(); ++i) {
    const int64_t df = poses[i].frame - poses[i - 1].frame;
    if (df > 0) dt.push_back(double(poses[i].timestamp_us - poses[i - 1].timestamp_us) / df);
  }
  if (dt.empty()) return 30;
  std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
  const double us = dt[dt.size() / 2];
  return us > 0 ? 1e6 / us : 30;
}

Status WriteTrc(Store& store, int64_t session, int track, Chunker& out) {
  VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> poses, AllPoses(store, session, track));
  const double rate = FrameRate(poses);
  const std::string n = std::to_string(poses.size());
  std::string h = "PathFileType\t4\t(X/Y/Z)\tsession-" + std::to_string(session) + "-track-" +
                  std::to_string(track) + ".trc\n";
  h += "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n";
  h += Fmt("%.2f", rate) + "\t" + Fmt("%.2f", rate) + "\t" + n + "\t" + std::to_string(kNumJoints) +
       "\tmm\t" + Fmt("%.2f", rate) + "\t1\t" + n + "\n";
  h += "Frame#\tTime";
  for (int j = 0; j < kNumJoints; ++j) h += "\t" + std::string(JointName(j)) + "\t\t";
  h += "\n\t";
  for (int j = 1; j <= kNumJoints; ++j) {
    const std::string k = std::to_string(j);
    h += "\tX" + k + "\tY" + k + "\tZ" + k;
  }
  h += "\n\n";
  if (!out.Add(h)) return Cancelled();
  const int64_t t0 = poses.front().timestamp_us;
  for (size_t i = 0; i < poses.size(); ++i) {
    std::string row = std::to_string(i + 1) + "\t" + Fmt("%.5f", (poses[i].timestamp_us - t0) / 1e6);
    for (float v : poses[i].pose.joints) row += "\t" + Fmt("%.2f", v * 1000.0);
    if (!out.Add(row + "\n")) return Cancelled();
  }
  return OkStatus();
}

// ---------------------------------------------------------------- BVH
//
// BVH stores a fixed skeleton (offsets) and per-frame joint rotations, in
// centimetres with Y up; voxcap's world is metres with Z up, so a point
// (x, y, z) is written as 100 * (x, z, -y). Each of our bones gets its own
// rotation, so every joint is reproduced exactly (up to the fixed bone
// lengths: the track's median). Where one joint has several children (the
// pelvis: chest and hips; the neck: head and shoulders) each child bone hangs
// from a zero-length joint of its own ("pelvis_chest", ...), because one
// rotation cannot aim three bones whose angles change. Rotations are the
// shortest arc from the rest direction, written as Z X Y Euler angles.

Eigen::Vector3d ToBvh(const float* p) { return 100.0 * Eigen::Vector3d(p[0], p[2], -p[1]); }

struct BvhNode {
  std::string name;
  int parent = -1;       // node index
  int joint = -1;        // the voxcap joint at this node (-1 for a bone's own node)
  int bone_child = -1;   // the voxcap joint whose bone this node's rotation aims
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // from the parent node, rest pose
};

// Rest direction of the bone ending at `j` (person facing +Z, up +Y, left +X).
Eigen::Vector3d RestDirection(int j) {
  switch (j) {
    case kChest: case kNeck: case kHead: case kHeadTop: return {0, 1, 0};
    case kLShoulder: case kLElbow: case kLWrist: case kLHip: return {1, 0, 0};
    case kRShoulder: case kRElbow: case kRWrist: case kRHip: return {-1, 0, 0};
    default: return {0, -1, 0};  // knees, ankles
  }
}

std::vector<BvhNode> BvhSkeleton(const std::array<double, kNumJoints>& bone_cm) {
  std::vector<std::vector<int>> children(kNumJoints);
  for (int j = 1; j < kNumJoints; ++j) children[JointParent(j)].push_back(j);
  std::vector<BvhNode> nodes;
  std::vector<int> node_of(kNumJoints, -1);
  // Depth first from the pelvis, parents before children.
  std::function<void(int, int)> add = [&](int j, int parent_node) {
    BvhNode n;
    n.name = std::string(JointName(j));
    n.parent = parent_node;
    n.joint = j;
    if (j != kPelvis) n.offset = RestDirection(j) * bone_cm[j];
    // A joint that is the parent of several bones gets no bone of its own;
    // with one child its rotation aims that child's bone.
    if (children[j].size() == 1) n.bone_child = children[j][0];
    nodes.push_back(n);
    const int me = static_cast<int>(nodes.size()) - 1;
    node_of[j] = me;
    for (int c : children[j]) {
      int parent_of_child = me;
      if (children[j].size() > 1) {
        BvhNode b;
        b.name = n.name + "_" + std::string(JointName(c));
        b.parent = me;
        b.bone_child = c;
        nodes.push_back(b);
        parent_of_child = static_cast<int>(nodes.size()) - 1;
      }
      add(c, parent_of_child);
    }
  };
  add(kPelvis, -1);
  return nodes;
}

std::string Vec(const Eigen::Vector3d& v) {
  return Fmt("%.4f", v.x()) + " " + Fmt("%.4f", v.y()) + " " + Fmt("%.4f", v.z());
}

Status WriteBvh(Store& store, int64_t session, int track, Chunker& out) {
  VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> poses, AllPoses(store, session, track));
  // Bone lengths: the median over the track.
  std::array<double, kNumJoints> bone_cm{};
  for (int j = 1; j < kNumJoints; ++j) {
    std::vector<double> len;
    for (const StoredPose& p : poses) {
      const float* a = &p.pose.joints[3 * JointParent(j)];
      const float* b = &p.pose.joints[3 * j];
      len.push_back((ToBvh(b) - ToBvh(a)).norm());
    }
    std::nth_element(len.begin(), len.begin() + len.size() / 2, len.end());
    bone_cm[j] = len[len.size() / 2];
  }
  const std::vector<BvhNode> nodes = BvhSkeleton(bone_cm);
  std::vector<std::vector<int>> kids(nodes.size());
  for (size_t i = 1; i < nodes.size(); ++i) kids[nodes[i].parent].push_back(static_cast<int>(i));

  std::string h = "HIERARCHY\n";
  std::function<void(int, int)> write = [&](int i, int depth) {
    const std::string ind(2 * depth, ' ');
    const BvhNode& n = nodes[i];
    h += ind + (n.parent < 0 ? "ROOT " : "JOINT ") + n.name + "\n" + ind + "{\n";
    h += ind + "  OFFSET " + Vec(n.offset) + "\n";
    h += ind + (n.parent < 0 ? "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
                             : "  CHANNELS 3 Zrotation Xrotation Yrotation\n");
    if (kids[i].empty()) {
      // A leaf (head top, wrists, ankles): a short end site along its bone.
      h += ind + "  End Site\n" + ind + "  {\n" + ind + "    OFFSET " +
           Vec(RestDirection(n.joint) * 5.0) + "\n" + ind + "  }\n";
    }
    for (int c : kids[i]) write(c, depth + 1);
    h += ind + "}\n";
  };
  write(0, 0);
  h += "MOTION\nFrames: " + std::to_string(poses.size()) + "\nFrame Time: " +
       Fmt("%.6f", 1.0 / FrameRate(poses)) + "\n";
  if (!out.Add(h)) return Cancelled();

  std::vector<Eigen::Matrix3d> global(nodes.size());
  for (const StoredPose& p : poses) {
    const float* J = p.pose.joints.data();
    std::string row = Vec(ToBvh(J + 3 * kPelvis));
    for (size_t i = 0; i < nodes.size(); ++i) {
      const BvhNode& n = nodes[i];
      const Eigen::Matrix3d parent =
          n.parent < 0 ? Eigen::Matrix3d::Identity() : global[n.parent];
      Eigen::Matrix3d g = parent;  // no bone of its own: follows its parent
      if (n.bone_child >= 0) {
        const int c = n.bone_child;
        const Eigen::Vector3d cur = ToBvh(J + 3 * c) - ToBvh(J + 3 * JointParent(c));
        if (cur.norm() > 1e-6) {
          g = Eigen::Quaterniond::FromTwoVectors(RestDirection(c), cur.normalized()).toRotationMatrix();
        }
      } else if (n.parent < 0) {
        // The root (pelvis) has several bones: turn it to face the way the
        // hips do, so the exported skeleton has a meaningful heading.
        const Eigen::Vector3d left = ToBvh(J + 3 * kLHip) - ToBvh(J + 3 * kRHip);
        const Eigen::Vector3d l(left.x(), 0, left.z());
        if (l.norm() > 1e-6) {
          g = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d(1, 0, 0), l.normalized()).toRotationMatrix();
        }
      }
      global[i] = g;
      const Eigen::Matrix3d local = parent.transpose() * g;
      const Eigen::Vector3d zxy = local.eulerAngles(2, 0, 1) * (180.0 / M_PI);
      row += " " + Vec(zxy);
    }
    if (!out.Add(row + "\n")) return Cancelled();
  }
  return OkStatus();
}

}  // namespace

StatusOr<ExportInfo> DescribeExport(int64_t session, int track, ExportFormat format) {
  std::string base = "session-" + std::to_string(session);
  if (track > 0) base += "-track-" + std::to_string(track);
  if (track < 0) return InvalidArgumentError("export: track must be >= 0");
  switch (format) {
    case ExportFormat::kCsv: return ExportInfo{"text/csv", base + ".csv"};
    case ExportFormat::kJsonLines: return ExportInfo{"application/x-ndjson", base + ".jsonl"};
    case ExportFormat::kTrc:
    case ExportFormat::kBvh:
      if (track == 0) {
        return InvalidArgumentError(std::string("export: ") +
                                    (format == ExportFormat::kTrc ? "TRC" : "BVH") +
                                    " holds one person; give a track");
      }
      return format == ExportFormat::kTrc ? ExportInfo{"text/plain", base + ".trc"}
                                          : ExportInfo{"text/plain", base + ".bvh"};
  }
  return InvalidArgumentError("export: unknown format");
}

Status WriteExport(Store& store, int64_t session, int track, ExportFormat format,
                   const std::function<bool(const std::string&)>& sink) {
  VOXCAP_RETURN_IF_ERROR(DescribeExport(session, track, format).status());
  VOXCAP_RETURN_IF_ERROR(store.GetSession(session).status());
  Chunker out(sink);
  std::vector<int> tracks;
  if (track > 0) {
    tracks.push_back(track);
  } else {
    VOXCAP_ASSIGN_OR_RETURN(std::vector<TrackRecord> all, store.Tracks(session));
    for (const TrackRecord& t : all) tracks.push_back(t.track);
  }
  Status s;
  switch (format) {
    case ExportFormat::kCsv: s = WriteCsv(store, session, tracks, out); break;
    case ExportFormat::kJsonLines: s = WriteJsonLines(store, session, tracks, out); break;
    case ExportFormat::kTrc: s = WriteTrc(store, session, track, out); break;
    case ExportFormat::kBvh: s = WriteBvh(store, session, track, out); break;
  }
  VOXCAP_RETURN_IF_ERROR(s);
  return out.Emit() ? OkStatus() : Cancelled();
}

}  // namespace voxcap
