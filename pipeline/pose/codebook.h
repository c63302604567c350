// The pose codebook (Shimosaka et al. §2): example poses from motion capture, each
// with the cylindrical histogram of its voxels, its joints, and the sparse
// binary transitions between examples seen in the clips (eq. 2-3).
//
// Every entry is in a canonical frame: the body faces +x, the vertical axis
// through its voxel centroid is the origin, and lengths are divided by the
// body's standing height (so joints scale to any person). Retrieval is
// rotation-invariant (an HNSW index over InvariantFeature, hnswlib) followed
// by an exact re-ranking of the hits by Bhattacharyya coefficient at their
// best angular shift, which also gives the person's heading.
//
// File: a versioned binary file (docs/codebook-format.md); the HNSW graph is a
// sidecar "<file>.hnsw", rebuilt (and rewritten) when missing or stale.
//
//   StatusOr<std::unique_ptr<Codebook>> cb = Codebook::Load("codebook.vxcb");
//   std::vector<PoseCandidate> hits;
//   (*cb)->Query(feature.values.data(), {}, &hits);
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/pose/feature.h"
#include "core/joints.h"
#include "core/status.h"

namespace voxcap {

inline constexpr uint32_t kCodebookVersion = 1;

enum class CodebookRender : uint32_t { kSolid = 0, kHull = 1 };

struct CodebookInfo {
  float voxel_size_m = 0.03f;        // voxel size the entries were rendered at
  float reference_height_m = 1.75f;  // standing height of the rendered body
  CodebookRender render = CodebookRender::kSolid;
  std::vector<std::string> clips;    // source clip names, by clip index
};

// Canonical joints of one entry: x forward, y left, z up, origin on the
// floor under the voxel centroid, divided by the standing height.
using CanonicalJoints = std::array<Eigen::Vector3f, kNumJoints>;

struct PoseCandidate {
  int entry = -1;
  int shift = 0;   // angle bins the person is turned from the entry (ccw)
  float bc = 0;    // Bhattacharyya coefficient at that shift
};

struct QueryOptions {
  int k = 32;          // candidates returned, best first
  int ann_k = 96;      // neighbours taken from the rotation-invariant index
};

struct IndexOptions {
  int m = 16;
  int ef_construction = 100;
  int ef_search = 128;  // search breadth (hnswlib uses max(ef_search, ann_k))
  int threads = 0;      // 0 = all cores (parallel inserts only)
  // Insert the entries in entry order on one thread, so a codebook always
  // gets the same graph (the same retrievals, the same skeletons). Parallel
  // inserts race for the graph's links and give another graph every build:
  // two builds of the same 23,645-entry codebook moved single cells of the
  // skeleton benchmark by up to 44.7 mm and a rig's mean by up to 2.6 mm
  // (docs/pose.md). About twice the index time on two cores.
  bool deterministic = true;
};

class Codebook {
 public:
  using Progress = std::function<void(int64_t done, int64_t total)>;

  explicit Codebook(CodebookInfo info);
  ~Codebook();
  Codebook(const Codebook&) = delete;
  Codebook& operator=(const Codebook&) = delete;

  // ---- building (then Finalize) ----
  int Add(const CylinderFeature& canonical_feature, const CanonicalJoints& joints, int clip,
          int frame);
  void AddTransition(int from, int to);
  // Sorts the transitions (every entry may follow itself) and builds the index.
  Status Finalize(const IndexOptions& options, const Progress& progress = {});

  Status Save(const std::string& path) const;
  // Loads the entries; the index comes from the sidecar when it matches,
  // otherwise it is built (and the sidecar rewritten if possible).
  static StatusOr<std::unique_ptr<Codebook>> Load(const std::string& path,
                                                  const IndexOptions& rebuild = {});
  // The same from the file's bytes; `name` stands in for the path in errors.
  // The index comes from `sidecar` when it matches (empty: always built,
  // nothing written).
  static StatusOr<std::unique_ptr<Codebook>> FromBytes(std::vector<char> data, const std::string& name,
                                                       const IndexOptions& rebuild = {},
                                                       const std::string& sidecar = "");

  // ---- use ----
  const CodebookInfo& info() const { return info_; }
  int size() const { return static_cast<int>(clip_.size()); }
  const uint8_t* Feature(int i) const { return features_.data() + size_t(i) * kFeatureDims; }
  const CanonicalJoints& Joints(int i) const { return joints_[i]; }
  int Clip(int i) const { return clip_[i]; }
  int Frame(int i) const { return frame_[i]; }
  std::span<const int32_t> Successors(int i) const {
    return {succ_.data() + succ_offsets_[i], succ_.data() + succ_offsets_[i + 1]};
  }
  bool HasTransition(int from, int to) const;
  // Mean bone length per joint (to its parent), as a fraction of height.
  const std::array<float, kNumJoints>& MeanBoneLengths() const { return mean_bone_; }

  // Best candidates for a square-rooted histogram, by Bhattacharyya
  // coefficient at each candidate's best shift. Thread-safe.
  void Query(const float* sqrt_hist, const QueryOptions& options,
             std::vector<PoseCandidate>* out) const;
  // Exact scan of every entry (the oracle the index is measured against).
  void QueryExact(const float* sqrt_hist, int k, std::vector<PoseCandidate>* out) const;

  size_t MemoryBytes() const;
  bool finalized() const { return finalized_; }

 private:
  struct Index;
  Status BuildIndex(const IndexOptions& options, const Progress& progress);
  void ComputeMeans();

  CodebookInfo info_;
  std::vector<uint8_t> features_;      // size * 432, sqrt-histogram * 255
  std::vector<float> invariant_;       // size * 144, only until the index is built
  std::vector<CanonicalJoints> joints_;
  std::vector<int32_t> clip_, frame_;
  std::vector<std::pair<int32_t, int32_t>> pending_transitions_;
  std::vector<uint32_t> succ_offsets_{0};
  std::vector<int32_t> succ_;
  std::array<float, kNumJoints> mean_bone_{};
  std::unique_ptr<Index> index_;
  bool finalized_ = false;
};

}  // namespace voxcap
