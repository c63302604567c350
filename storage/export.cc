#include "storage/export.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <memory>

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

constexpr int kPage = 2000;  // poses read from the store (or rows written) per step
constexpr size_t kChunk = 64 << 10;

std::string Fmt(const char* format, double v) {
  char b[48];
  std::snprintf(b, sizeof b, format, v);
  return b;
}

std::string CsvHeader() {
  std::string header = "frame,timestamp_us,track";
  for (int j = 0; j < kNumJoints; ++j) {
    for (const char* axis : {"x", "y", "z"}) header += "," + std::string(JointName(j)) + "_" + axis;
  }
  for (int j = 0; j < kNumJoints; ++j) header += "," + std::string(JointName(j)) + "_confidence";
  return header + "\n";
}

std::string CsvRow(const StoredPose& p) {
  std::string row = std::to_string(p.frame) + "," + std::to_string(p.timestamp_us) + "," +
                    std::to_string(p.pose.track);
  for (float v : p.pose.joints) row += "," + Fmt("%.4f", v);
  for (float v : p.pose.confidence) row += "," + Fmt("%.3f", v);
  return row + "\n";
}

std::string JsonLine(const StoredPose& p) {
  nlohmann::json joints = nlohmann::json::array();
  for (size_t j = 0; j + 2 < p.pose.joints.size(); j += 3) {
    joints.push_back({p.pose.joints[j], p.pose.joints[j + 1], p.pose.joints[j + 2]});
  }
  const nlohmann::json line = {{"frame", p.frame},
                               {"timestamp_us", p.timestamp_us},
                               {"track", p.pose.track},
                               {"joints", joints},
                               {"confidence", p.pose.confidence},
                               {"centroid", p.pose.centroid},
                               {"voxels", p.pose.voxels}};
  return line.dump() + "\n";
}

}  // namespace

// A file produced a piece at a time (see Exporter::Next).
class Exporter::Source {
 public:
  virtual ~Source() = default;
  // Appends the next piece of the file to `out`; false once it is complete.
  virtual StatusOr<bool> Step(std::string& out) = 0;
};

namespace {

// CSV and JSON lines: the header, then every listed track, a page of poses
// read from the store per step.
class PagedFile final : public Exporter::Source {
 public:
  PagedFile(Store& store, int64_t session, std::vector<int> tracks, std::string header,
            std::string (*row)(const StoredPose&))
      : store_(store), session_(session), tracks_(std::move(tracks)), header_(std::move(header)),
        row_(row) {}
  StatusOr<bool> Step(std::string& out) override {
    out += header_;
    header_.clear();
    if (next_ >= tracks_.size()) return false;
    VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> page,
                            store_.Poses(session_, tracks_[next_], INT64_MIN, INT64_MAX, after_, kPage));
    for (const StoredPose& p : page) out += row_(p);
    after_ = page.empty() ? -1 : page.back().frame;
    if (static_cast<int>(page.size()) < kPage) {
      ++next_;
      after_ = -1;
    }
    return true;
  }

 private:
  Store& store_;
  int64_t session_;
  std::vector<int> tracks_;
  std::string header_;
  std::string (*row_)(const StoredPose&);
  size_t next_ = 0;     // the track being read
  int64_t after_ = -1;  // its last frame read
};

// TRC and BVH: one track in memory (their headers hold the frame count and
// rate), the header, then kPage rows per step.
class TrackFile final : public Exporter::Source {
 public:
  TrackFile(std::string header, size_t rows, std::function<std::string(size_t)> row)
      : header_(std::move(header)), rows_(rows), row_(std::move(row)) {}
  StatusOr<bool> Step(std::string& out) override {
    out += header_;
    header_.clear();
    if (next_ >= rows_) return false;
    for (const size_t end = std::min(rows_, next_ + kPage); next_ < end; ++next_) out += row_(next_);
    return true;
  }

 private:
  std::string header_;
  size_t rows_;
  std::function<std::string(size_t)> row_;
  size_t next_ = 0;
};

// Poses of one track in memory (TRC and BVH need the frame count and rate
// in their headers before the first frame).
StatusOr<std::vector<StoredPose>> AllPoses(Store& store, int64_t session, int track) {
  std::vector<StoredPose> all;
  for (int64_t after = -1;;) {
    VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> page,
                            store.Poses(session, track, INT64_MIN, INT64_MAX, after, kPage));
    for (StoredPose& p : page) {
      if (static_cast<int>(p.pose.joints.size()) == 3 * kNumJoints) all.push_back(std::move(p));
    }
    if (static_cast<int>(page.size()) < kPage) break;
    after = page.back().frame;
  }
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

std::string TrcHeader(int64_t session, int track, size_t frames, double rate) {
  const std::string n = std::to_string(frames);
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
  return h + "\n\n";
}

TrackFile Trc(std::vector<StoredPose> poses, int64_t session, int track) {
  auto all = std::make_shared<const std::vector<StoredPose>>(std::move(poses));
  const int64_t t0 = all->front().timestamp_us;
  return {TrcHeader(session, track, all->size(), FrameRate(*all)), all->size(), [all, t0](size_t i) {
            const StoredPose& p = (*all)[i];
            std::string row = std::to_string(i + 1) + "\t" + Fmt("%.5f", (p.timestamp_us - t0) / 1e6);
            for (float v : p.pose.joints) row += "\t" + Fmt("%.2f", v * 1000.0);
            return row + "\n";
          }};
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

TrackFile Bvh(std::vector<StoredPose> poses) {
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
  auto all = std::make_shared<const std::vector<StoredPose>>(std::move(poses));
  return {std::move(h), all->size(), [all, nodes](size_t f) {
    std::vector<Eigen::Matrix3d> global(nodes.size());
    const float* J = (*all)[f].pose.joints.data();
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
    return row + "\n";
  }};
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

StatusOr<std::unique_ptr<Exporter>> Exporter::Open(Store& store, int64_t session, int track,
                                                   ExportFormat format) {
  VOXCAP_ASSIGN_OR_RETURN(ExportInfo info, DescribeExport(session, track, format));
  VOXCAP_RETURN_IF_ERROR(store.GetSession(session).status());
  std::unique_ptr<Source> source;
  if (format == ExportFormat::kCsv || format == ExportFormat::kJsonLines) {
    std::vector<int> tracks;
    if (track > 0) {
      tracks.push_back(track);
    } else {
      VOXCAP_ASSIGN_OR_RETURN(std::vector<TrackRecord> all, store.Tracks(session));
      for (const TrackRecord& t : all) tracks.push_back(t.track);
    }
    const bool csv = format == ExportFormat::kCsv;
    source = std::make_unique<PagedFile>(store, session, std::move(tracks), csv ? CsvHeader() : "",
                                         csv ? CsvRow : JsonLine);
  } else {
    VOXCAP_ASSIGN_OR_RETURN(std::vector<StoredPose> poses, AllPoses(store, session, track));
    source = std::make_unique<TrackFile>(format == ExportFormat::kTrc
                                             ? Trc(std::move(poses), session, track)
                                             : Bvh(std::move(poses)));
  }
  return std::unique_ptr<Exporter>(new Exporter(std::move(info), std::move(source)));
}

Exporter::Exporter(ExportInfo info, std::unique_ptr<Source> source)
    : info_(std::move(info)), source_(std::move(source)) {}

Exporter::~Exporter() = default;

StatusOr<std::string> Exporter::Next() {
  while (!done_ && pending_.size() - pos_ < kChunk) {
    pending_.erase(0, pos_);
    pos_ = 0;
    VOXCAP_ASSIGN_OR_RETURN(const bool more, source_->Step(pending_));
    done_ = !more;
  }
  const size_t n = std::min(kChunk, pending_.size() - pos_);
  std::string out = pending_.substr(pos_, n);
  pos_ += n;
  return out;
}

Status WriteExport(Store& store, int64_t session, int track, ExportFormat format,
                   const std::function<bool(const std::string&)>& sink) {
  VOXCAP_ASSIGN_OR_RETURN(std::unique_ptr<Exporter> e, Exporter::Open(store, session, track, format));
  while (true) {
    VOXCAP_ASSIGN_OR_RETURN(std::string chunk, e->Next());
    if (chunk.empty()) return OkStatus();
    if (!sink(chunk)) return Status(StatusCode::kCancelled, "export: the receiver stopped");
  }
}

}  // namespace voxcap
