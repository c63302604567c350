#include "pipeline/pose/ann.h"

#include <algorithm>
#include <filesystem>

#include <hnswlib/hnswlib.h>

namespace voxcap {

struct AnnIndex::Impl {
  explicit Impl(int dims) : space(dims) {}
  hnswlib::L2Space space;
  std::unique_ptr<hnswlib::HierarchicalNSW<float>> hnsw;
};

AnnIndex::AnnIndex(int dims, int64_t capacity, const AnnOptions& o)
    : impl_(std::make_unique<Impl>(dims)) {
  impl_->hnsw = std::make_unique<hnswlib::HierarchicalNSW<float>>(
      &impl_->space, static_cast<size_t>(std::max<int64_t>(capacity, 1)), o.m, o.ef_construction);
  impl_->hnsw->setEf(o.ef_search);
}

AnnIndex::~AnnIndex() = default;

StatusOr<std::unique_ptr<AnnIndex>> AnnIndex::Load(const std::string& path, int dims,
                                                   int ef_search) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return NotFoundError(path + ": no index file");
  std::unique_ptr<AnnIndex> a(new AnnIndex());
  a->impl_ = std::make_unique<Impl>(dims);
  try {
    a->impl_->hnsw = std::make_unique<hnswlib::HierarchicalNSW<float>>(&a->impl_->space, path);
  } catch (const std::exception& e) {
    return DataLossError(path + ": " + e.what());
  }
  if (a->impl_->hnsw->data_size_ != dims * sizeof(float))
    return DataLossError(path + ": index has another dimension");
  a->impl_->hnsw->setEf(ef_search);
  return a;
}

Status AnnIndex::Save(const std::string& path) const {
  try {
    impl_->hnsw->saveIndex(path);
  } catch (const std::exception& e) {
    return UnavailableError(path + ": " + e.what());
  }
  return OkStatus();
}

void AnnIndex::Add(const float* v, int64_t id) { impl_->hnsw->addPoint(v, static_cast<size_t>(id)); }

void AnnIndex::Search(const float* q, int k, std::vector<std::pair<float, int64_t>>* out) const {
  out->clear();
  if (impl_->hnsw->cur_element_count == 0) return;
  auto hits = impl_->hnsw->searchKnn(q, static_cast<size_t>(k));
  out->resize(hits.size());
  for (size_t i = hits.size(); i-- > 0;) {
    (*out)[i] = {hits.top().first, static_cast<int64_t>(hits.top().second)};
    hits.pop();
  }
}

int64_t AnnIndex::size() const { return static_cast<int64_t>(impl_->hnsw->cur_element_count); }

size_t AnnIndex::MemoryBytes() const {
  const auto& h = *impl_->hnsw;
  size_t bytes = h.max_elements_ * h.size_data_per_element_;
  for (size_t i = 0; i < h.cur_element_count; ++i)
    bytes += h.element_levels_[i] > 0 ? h.size_links_per_element_ * h.element_levels_[i] : 0;
  return bytes;
}

}  // namespace voxcap
