#include "server/metrics.h"

#include <cstdio>

namespace voxcap {

void LatencyHistogram::Observe(double ms) {
  size_t b = 0;
  while (b < kBoundsMs.size() && ms > kBoundsMs[b]) ++b;
  buckets_[b].fetch_add(1, std::memory_order_relaxed);
  count_.fetch_add(1, std::memory_order_relaxed);
  sum_us_.fetch_add(static_cast<uint64_t>(ms * 1000.0 + 0.5), std::memory_order_relaxed);
}

void LatencyHistogram::Render(const std::string& name, const std::string& labels,
                              std::string* out) const {
  char line[256];
  uint64_t cumulative = 0;
  const std::string sep = labels.empty() ? "" : ",";
  for (size_t b = 0; b <= kBoundsMs.size(); ++b) {
    cumulative += buckets_[b].load(std::memory_order_relaxed);
    if (b < kBoundsMs.size()) {
      std::snprintf(line, sizeof line, "%s_bucket{%s%sle=\"%g\"} %llu\n", name.c_str(),
                    labels.c_str(), sep.c_str(), kBoundsMs[b] / 1000.0,
                    static_cast<unsigned long long>(cumulative));  // NOLINT(runtime/int)
    } else {
      std::snprintf(line, sizeof line, "%s_bucket{%s%sle=\"+Inf\"} %llu\n", name.c_str(),
                    labels.c_str(), sep.c_str(),
                    static_cast<unsigned long long>(cumulative));  // NOLINT(runtime/int)
    }
    *out += line;
  }
  std::snprintf(line, sizeof line, "%s_sum{%s} %.6f\n%s_count{%s} %llu\n", name.c_str(),
                labels.c_str(), sum_us_.load(std::memory_order_relaxed) / 1e6, name.c_str(),
                labels.c_str(),
                static_cast<unsigned long long>(count_.load(std::memory_order_relaxed)));  // NOLINT
  *out += line;
}

}  // namespace voxcap
