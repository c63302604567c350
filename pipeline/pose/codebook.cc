#include "pipeline/pose/codebook.h"

#include "pipeline/pose/ann.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

namespace voxcap {

struct Codebook::Index {
  std::unique_ptr<AnnIndex> ann;
};

namespace {

constexpr char kMagic[8] = {'V', 'O', 'X', 'C', 'P', 'C', 'B', '\n'};

uint64_t Fnv1a(const void* data, size_t n, uint64_t h) {
  const auto* p = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

class Writer {
 public:
  explicit Writer(std::ofstream* out) : out_(out) {}
  void Bytes(const void* p, size_t n) {
    out_->write(static_cast<const char*>(p), static_cast<std::streamsize>(n));
    hash_ = Fnv1a(p, n, hash_);
  }
  template <typename T> void Pod(const T& v) { Bytes(&v, sizeof(T)); }
  template <typename T> void Vec(const std::vector<T>& v) { Bytes(v.data(), v.size() * sizeof(T)); }
  uint64_t hash() const { return hash_; }

 private:
  std::ofstream* out_;
  uint64_t hash_ = 1469598103934665603ull;
};

class Reader {
 public:
  Reader(const std::vector<char>& data, std::string path) : data_(data), path_(std::move(path)) {}
  Status Bytes(void* p, size_t n, const char* what) {
    if (n > data_.size() - pos_) return DataLossError(path_ + ": truncated in " + what);
    if (n == 0) return OkStatus();  // p may be an empty vector's null data()
    std::memcpy(p, data_.data() + pos_, n);
    pos_ += n;
    return OkStatus();
  }
  template <typename T> Status Pod(T* v, const char* what) { return Bytes(v, sizeof(T), what); }
  template <typename T> Status Vec(std::vector<T>* v, size_t n, const char* what) {
    if (n > (data_.size() - pos_) / sizeof(T)) return DataLossError(path_ + ": truncated in " + what);
    v->resize(n);
    return Bytes(v->data(), n * sizeof(T), what);
  }
  size_t pos() const { return pos_; }

 private:
  const std::vector<char>& data_;
  std::string path_;
  size_t pos_ = 0;
};

}  // namespace

Codebook::Codebook(CodebookInfo info) : info_(std::move(info)) {}
Codebook::~Codebook() = default;

int Codebook::Add(const CylinderFeature& f, const CanonicalJoints& joints, int clip, int frame) {
  const int id = size();
  const size_t base = features_.size();
  features_.resize(base + kFeatureDims);
  for (int i = 0; i < kFeatureDims; ++i)
    features_[base + i] =
        static_cast<uint8_t>(std::clamp(std::lround(f.values[i] * 255.0f), 0l, 255l));
  const size_t ib = invariant_.size();
  invariant_.resize(ib + kInvariantDims);
  InvariantFeature(f.values.data(), invariant_.data() + ib);
  joints_.push_back(joints);
  clip_.push_back(clip);
  frame_.push_back(frame);
  finalized_ = false;
  return id;
}

void Codebook::AddTransition(int from, int to) { pending_transitions_.emplace_back(from, to); }

bool Codebook::HasTransition(int from, int to) const {
  const auto s = Successors(from);
  return std::binary_search(s.begin(), s.end(), to);
}

void Codebook::ComputeMeans() {
  mean_bone_.fill(0);
  if (joints_.empty()) return;
  for (const CanonicalJoints& j : joints_)
    for (int k = 1; k < kNumJoints; ++k) mean_bone_[k] += (j[k] - j[JointParent(k)]).norm();
  for (int k = 1; k < kNumJoints; ++k) mean_bone_[k] /= static_cast<float>(joints_.size());
}

Status Codebook::Finalize(const IndexOptions& options, const Progress& progress) {
  const int n = size();
  if (n == 0) return FailedPreconditionError("codebook: no entries");
  for (int i = 0; i < n; ++i) pending_transitions_.emplace_back(i, i);
  std::sort(pending_transitions_.begin(), pending_transitions_.end());
  pending_transitions_.erase(std::unique(pending_transitions_.begin(), pending_transitions_.end()),
                             pending_transitions_.end());
  succ_offsets_.assign(n + 1, 0);
  succ_.clear();
  succ_.reserve(pending_transitions_.size());
  for (const auto& [from, to] : pending_transitions_) {
    if (from < 0 || from >= n || to < 0 || to >= n)
      return InvalidArgumentError("codebook: transition " + std::to_string(from) + " -> " +
                                  std::to_string(to) + " outside 0.." + std::to_string(n - 1));
    ++succ_offsets_[from + 1];
    succ_.push_back(to);
  }
  for (int i = 0; i < n; ++i) succ_offsets_[i + 1] += succ_offsets_[i];
  pending_transitions_.clear();
  pending_transitions_.shrink_to_fit();
  ComputeMeans();
  VOXCAP_RETURN_IF_ERROR(BuildIndex(options, progress));
  finalized_ = true;
  return OkStatus();
}

Status Codebook::BuildIndex(const IndexOptions& options, const Progress& progress) {
  const int n = size();
  if (invariant_.size() != size_t(n) * kInvariantDims) {
    // Loaded from a file: recompute the invariant summaries from the bytes.
    invariant_.resize(size_t(n) * kInvariantDims);
    tbb::parallel_for(0, n, [&](int i) {
      float v[kFeatureDims];
      const uint8_t* f = Feature(i);
      for (int d = 0; d < kFeatureDims; ++d) v[d] = f[d] / 255.0f;
      InvariantFeature(v, invariant_.data() + size_t(i) * kInvariantDims);
    });
  }
  auto index = std::make_unique<Index>();
  try {
    index->ann = std::make_unique<AnnIndex>(
        kInvariantDims, n, AnnOptions{options.m, options.ef_construction, options.ef_search});
    std::unique_ptr<tbb::global_control> limit;
    if (options.threads > 0)
      limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    options.threads);
    // The first point alone, so the graph has an entry point before any
    // parallel inserts (hnswlib supports concurrent addPoint after that).
    index->ann->Add(invariant_.data(), 0);
    std::atomic<int64_t> done{1};
    std::mutex progress_mu;
    constexpr int kChunk = 1024;
    if (options.deterministic) {
      for (int i = 1; i < n; ++i) {
        index->ann->Add(invariant_.data() + size_t(i) * kInvariantDims, i);
        if (progress && (i % kChunk == 0 || i + 1 == n)) progress(i + 1, n);
      }
    } else {
      tbb::parallel_for(tbb::blocked_range<int>(1, n, kChunk), [&](const tbb::blocked_range<int>& r) {
        for (int i = r.begin(); i != r.end(); ++i)
          index->ann->Add(invariant_.data() + size_t(i) * kInvariantDims, i);
        const int64_t d = done.fetch_add(r.size()) + r.size();
        if (progress) {
          std::lock_guard lock(progress_mu);
          progress(d, n);
        }
      });
    }
  } catch (const std::exception& e) {
    return ResourceExhaustedError(std::string("codebook: building the index failed: ") + e.what());
  }
  index_ = std::move(index);
  invariant_.clear();
  invariant_.shrink_to_fit();
  return OkStatus();
}

Status Codebook::Save(const std::string& path) const {
  if (!finalized_) return FailedPreconditionError("codebook: Save before Finalize");
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return UnavailableError(path + ": cannot write");
    out.write(kMagic, sizeof(kMagic));
    Writer w(&out);
    const uint32_t version = kCodebookVersion, dims = kFeatureDims, joints = kNumJoints;
    const uint32_t angle = kAngleBins, height = kHeightBins, radius = kRadiusBins;
    const uint64_t n = size();
    w.Pod(version);
    w.Pod(dims);
    w.Pod(angle);
    w.Pod(height);
    w.Pod(radius);
    w.Pod(kRadiusEdge0);
    w.Pod(kRadiusEdge1);
    w.Pod(joints);
    w.Pod(info_.voxel_size_m);
    w.Pod(info_.reference_height_m);
    w.Pod(static_cast<uint32_t>(info_.render));
    w.Pod(static_cast<uint32_t>(info_.clips.size()));
    for (const std::string& c : info_.clips) {
      w.Pod(static_cast<uint32_t>(c.size()));
      w.Bytes(c.data(), c.size());
    }
    w.Pod(n);
    w.Pod(static_cast<uint64_t>(succ_.size()));
    w.Vec(features_);
    w.Vec(joints_);
    w.Vec(clip_);
    w.Vec(frame_);
    w.Vec(succ_offsets_);
    w.Vec(succ_);
    const uint64_t hash = w.hash();
    out.write(reinterpret_cast<const char*>(&hash), sizeof(hash));
    if (!out.flush()) return UnavailableError(path + ": write failed (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return UnavailableError(path + ": " + ec.message());
  return index_->ann->Save(path + ".hnsw");
}

StatusOr<std::unique_ptr<Codebook>> Codebook::Load(const std::string& path,
                                                   const IndexOptions& rebuild) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(path + ": cannot open codebook");
  std::vector<char> data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return FromBytes(std::move(data), path, rebuild, path + ".hnsw");
}

StatusOr<std::unique_ptr<Codebook>> Codebook::FromBytes(std::vector<char> data, const std::string& path,
                                                        const IndexOptions& rebuild,
                                                        const std::string& sidecar) {
  if (data.size() < sizeof(kMagic) + 8 || std::memcmp(data.data(), kMagic, sizeof(kMagic)) != 0)
    return InvalidArgumentError(path + ": not a voxcap codebook (bad magic)");
  // The version first, so a file from a newer build is named as such.
  uint32_t file_version;
  std::memcpy(&file_version, data.data() + sizeof(kMagic), sizeof(file_version));
  if (file_version != kCodebookVersion)
    return FailedPreconditionError(path + ": codebook version " + std::to_string(file_version) +
                                   ", this build reads version " +
                                   std::to_string(kCodebookVersion) + " (rebuild it)");
  uint64_t stored_hash;
  std::memcpy(&stored_hash, data.data() + data.size() - 8, 8);
  if (Fnv1a(data.data() + sizeof(kMagic), data.size() - sizeof(kMagic) - 8,
            1469598103934665603ull) != stored_hash)
    return DataLossError(path + ": checksum mismatch (damaged or truncated file)");
  std::vector<char> body(data.begin() + sizeof(kMagic), data.end() - 8);
  data.clear();
  Reader r(body, path);
  uint32_t version, dims, angle, height, radius, joints, render, nclips;
  float e0, e1;
  CodebookInfo info;
  VOXCAP_RETURN_IF_ERROR(r.Pod(&version, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&dims, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&angle, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&height, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&radius, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&e0, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&e1, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&joints, "header"));
  if (dims != kFeatureDims || angle != kAngleBins || height != kHeightBins ||
      radius != kRadiusBins || e0 != kRadiusEdge0 || e1 != kRadiusEdge1 || joints != kNumJoints)
    return FailedPreconditionError(path + ": feature layout differs from this build's (rebuild it)");
  VOXCAP_RETURN_IF_ERROR(r.Pod(&info.voxel_size_m, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&info.reference_height_m, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&render, "header"));
  if (render > 1) return DataLossError(path + ": unknown render mode " + std::to_string(render));
  info.render = static_cast<CodebookRender>(render);
  VOXCAP_RETURN_IF_ERROR(r.Pod(&nclips, "header"));
  if (nclips > (1u << 20)) return DataLossError(path + ": implausible clip count");
  for (uint32_t c = 0; c < nclips; ++c) {
    uint32_t len;
    VOXCAP_RETURN_IF_ERROR(r.Pod(&len, "clip names"));
    std::vector<char> name;
    VOXCAP_RETURN_IF_ERROR(r.Vec(&name, len, "clip names"));
    info.clips.emplace_back(name.begin(), name.end());
  }
  uint64_t n, nsucc;
  VOXCAP_RETURN_IF_ERROR(r.Pod(&n, "header"));
  VOXCAP_RETURN_IF_ERROR(r.Pod(&nsucc, "header"));
  if (n == 0 || n > (1u << 30)) return DataLossError(path + ": implausible entry count");
  auto cb = std::make_unique<Codebook>(std::move(info));
  VOXCAP_RETURN_IF_ERROR(r.Vec(&cb->features_, n * kFeatureDims, "features"));
  VOXCAP_RETURN_IF_ERROR(r.Vec(&cb->joints_, n, "joints"));
  VOXCAP_RETURN_IF_ERROR(r.Vec(&cb->clip_, n, "clips"));
  VOXCAP_RETURN_IF_ERROR(r.Vec(&cb->frame_, n, "frames"));
  VOXCAP_RETURN_IF_ERROR(r.Vec(&cb->succ_offsets_, n + 1, "transitions"));
  VOXCAP_RETURN_IF_ERROR(r.Vec(&cb->succ_, nsucc, "transitions"));
  if (r.pos() != body.size()) return DataLossError(path + ": trailing bytes after the data");
  if (cb->succ_offsets_[0] != 0 || cb->succ_offsets_[n] != nsucc)
    return DataLossError(path + ": transition table inconsistent");
  for (uint64_t i = 0; i < n; ++i)
    if (cb->succ_offsets_[i] > cb->succ_offsets_[i + 1])
      return DataLossError(path + ": transition table inconsistent");
  for (int32_t s : cb->succ_)
    if (s < 0 || uint64_t(s) >= n) return DataLossError(path + ": transition out of range");
  cb->ComputeMeans();

  // The index: the sidecar if it holds exactly this many points.
  bool loaded = false;
  if (StatusOr<std::unique_ptr<AnnIndex>> ann = sidecar.empty()
                                                   ? StatusOr<std::unique_ptr<AnnIndex>>(NotFoundError(""))
                                                   : AnnIndex::Load(sidecar, kInvariantDims, rebuild.ef_search);
      ann.ok() && (*ann)->size() == static_cast<int64_t>(n)) {
    cb->index_ = std::make_unique<Index>();
    cb->index_->ann = std::move(*ann);
    loaded = true;
  }
  if (!loaded) {
    if (!sidecar.empty()) {
      std::fprintf(stderr, "codebook: %s: index sidecar missing or stale, rebuilding (%llu entries)\n",
                   path.c_str(), static_cast<unsigned long long>(n));
    }
    VOXCAP_RETURN_IF_ERROR(cb->BuildIndex(rebuild, {}));
    // A read-only location keeps the in-memory index only.
    if (!sidecar.empty()) static_cast<void>(cb->index_->ann->Save(sidecar));
  }
  cb->finalized_ = true;
  return cb;
}

namespace {

void KeepBest(std::vector<PoseCandidate>* out, int k) {
  std::sort(out->begin(), out->end(),
            [](const PoseCandidate& a, const PoseCandidate& b) { return a.bc > b.bc; });
  if (static_cast<int>(out->size()) > k) out->resize(k);
}

}  // namespace

void Codebook::Query(const float* sqrt_hist, const QueryOptions& options,
                     std::vector<PoseCandidate>* out) const {
  out->clear();
  if (!index_) return;
  float inv[kInvariantDims];
  InvariantFeature(sqrt_hist, inv);
  std::vector<std::pair<float, int64_t>> hits;
  index_->ann->Search(inv, std::max(options.ann_k, options.k), &hits);
  out->reserve(hits.size());
  for (const auto& [d, id] : hits) {
    const int e = static_cast<int>(id);
    PoseCandidate c;
    c.entry = e;
    c.bc = BestShift(sqrt_hist, Feature(e), &c.shift);
    out->push_back(c);
  }
  KeepBest(out, options.k);
}

void Codebook::QueryExact(const float* sqrt_hist, int k, std::vector<PoseCandidate>* out) const {
  out->assign(size(), {});
  tbb::parallel_for(0, size(), [&](int e) {
    PoseCandidate& c = (*out)[e];
    c.entry = e;
    c.bc = BestShift(sqrt_hist, Feature(e), &c.shift);
  });
  KeepBest(out, k);
}

size_t Codebook::MemoryBytes() const {
  size_t bytes = features_.size() + joints_.size() * sizeof(CanonicalJoints) +
                 (clip_.size() + frame_.size() + succ_.size()) * 4 + succ_offsets_.size() * 4;
  if (index_) bytes += index_->ann->MemoryBytes();
  return bytes;
}

}  // namespace voxcap
