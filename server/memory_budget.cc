#include "server/memory_budget.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/text.h"

namespace voxcap {

MemoryBudget::Lease& MemoryBudget::Lease::operator=(Lease&& o) noexcept {
  if (this != &o) {
    Release();
    budget_ = o.budget_;
    bytes_ = o.bytes_;
    o.budget_ = nullptr;
  }
  return *this;
}

void MemoryBudget::Lease::Release() {
  if (!budget_) return;
  std::lock_guard<std::mutex> l(budget_->mu_);
  budget_->used_ -= bytes_;
  budget_ = nullptr;
}

StatusOr<MemoryBudget::Lease> MemoryBudget::Reserve(int64_t bytes, const std::string& what) {
  if (bytes < 0) return InternalError("memory budget: negative reservation for " + what);
  std::lock_guard<std::mutex> l(mu_);
  if (bytes > total_ - used_) {
    return ResourceExhaustedError(what + " needs " + FormatBytes(bytes) + "; " + FormatBytes(total_ - used_) +
                                  " of the server's " + FormatBytes(total_) +
                                  " memory budget are free (--memory-budget)");
  }
  used_ += bytes;
  if (used_ > peak_) peak_ = used_;
  return Lease(this, bytes);
}

int64_t MemoryBudget::used() const {
  std::lock_guard<std::mutex> l(mu_);
  return used_;
}

int64_t MemoryBudget::peak() const {
  std::lock_guard<std::mutex> l(mu_);
  return peak_;
}

int64_t DefaultMemoryBudget() {
  int64_t total = 0;
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  int64_t kb = 0;
  while (meminfo >> key >> kb) {
    if (key == "MemTotal:") {
      total = kb * 1024;
      break;
    }
    meminfo.ignore(256, '\n');
  }
  // cgroup v2 limit ("max" = none).
  std::ifstream cg("/sys/fs/cgroup/memory.max");
  std::string limit;
  if (cg >> limit && limit != "max") {
    const int64_t v = std::atoll(limit.c_str());
    if (v > 0 && (total == 0 || v < total)) total = v;
  }
  if (total <= 0) total = int64_t{4} << 30;
  return total / 4 * 3;
}

int64_t ResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  int64_t size = 0, resident = 0;
  statm >> size >> resident;
  return resident * sysconf(_SC_PAGESIZE);
}

StatusOr<int64_t> ParseBytes(const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  double scale = 1;
  const std::string unit = end ? std::string(end) : "";
  if (unit == "" || unit == "B") scale = 1;
  else if (unit == "K" || unit == "KiB") scale = 1024.0;
  else if (unit == "M" || unit == "MiB") scale = 1024.0 * 1024;
  else if (unit == "G" || unit == "GiB") scale = 1024.0 * 1024 * 1024;
  else if (unit == "T" || unit == "TiB") scale = 1024.0 * 1024 * 1024 * 1024;
  else return InvalidArgumentError("memory size " + Printable(text) + ": use bytes or K, M, G, T");
  if (end == text.c_str() || !std::isfinite(v) || v <= 0 || v * scale > 9.0e18) {
    return InvalidArgumentError("memory size " + Printable(text) + ": must be a positive size");
  }
  return static_cast<int64_t>(v * scale);
}

std::string FormatBytes(int64_t bytes) {
  char buf[32];
  const double b = static_cast<double>(bytes);
  if (b >= 1024.0 * 1024 * 1024) std::snprintf(buf, sizeof buf, "%.2f GiB", b / (1024.0 * 1024 * 1024));
  else if (b >= 1024.0 * 1024) std::snprintf(buf, sizeof buf, "%.1f MiB", b / (1024.0 * 1024));
  else std::snprintf(buf, sizeof buf, "%.0f KiB", b / 1024.0);
  return buf;
}

}  // namespace voxcap
