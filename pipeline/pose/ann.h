// Approximate nearest neighbours by L2 distance (hnswlib's HNSW graph). The one
// translation unit that includes hnswlib (its headers define non-inline
// globals), used by the codebook index and the codebook builder's
// near-duplicate search.
//
//   AnnIndex ann(dims, capacity, {});
//   ann.Add(vec, id);            // thread-safe after the first Add
//   ann.Search(query, k, &hits); // (squared distance, id), nearest first
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/status.h"

namespace voxcap {

struct AnnOptions {
  int m = 16;
  int ef_construction = 100;
  int ef_search = 128;
};

class AnnIndex {
 public:
  AnnIndex(int dims, int64_t capacity, const AnnOptions& options);
  ~AnnIndex();
  AnnIndex(const AnnIndex&) = delete;
  AnnIndex& operator=(const AnnIndex&) = delete;

  // Loads a saved graph; fails when it is unreadable or not `dims`-dimensional.
  static StatusOr<std::unique_ptr<AnnIndex>> Load(const std::string& path, int dims,
                                                  int ef_search);
  Status Save(const std::string& path) const;

  void Add(const float* v, int64_t id);
  void Search(const float* q, int k, std::vector<std::pair<float, int64_t>>* out) const;
  int64_t size() const;
  size_t MemoryBytes() const;

 private:
  AnnIndex() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace voxcap
