// The server's memory budget: every large allocation a client can cause
// (a session's tables and models, a queued frame set, a background upload)
// is reserved here first, and refused with RESOURCE_EXHAUSTED when it does
// not fit, so the process stays within --memory-budget whatever the mix of
// requests. Reservations are leases, released when they go out of scope.
//
//   MemoryBudget budget(8ll << 30);
//   StatusOr<MemoryBudget::Lease> l = budget.Reserve(bytes, "session 3");
//   if (!l.ok()) return l.status();  // RESOURCE_EXHAUSTED, with the figures
#pragma once

#include <cstdint>
#include <mutex>
#include <string>

#include "core/status.h"

namespace voxcap {

class MemoryBudget {
 public:
  class Lease {
   public:
    Lease() = default;
    Lease(Lease&& o) noexcept : budget_(o.budget_), bytes_(o.bytes_) { o.budget_ = nullptr; }
    Lease& operator=(Lease&& o) noexcept;
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    ~Lease() { Release(); }
    int64_t bytes() const { return bytes_; }
    void Release();

   private:
    friend class MemoryBudget;
    Lease(MemoryBudget* b, int64_t bytes) : budget_(b), bytes_(bytes) {}
    MemoryBudget* budget_ = nullptr;
    int64_t bytes_ = 0;
  };

  explicit MemoryBudget(int64_t total_bytes) : total_(total_bytes) {}
  // RESOURCE_EXHAUSTED naming `what`, its size and what is free.
  StatusOr<Lease> Reserve(int64_t bytes, const std::string& what);
  int64_t total() const { return total_; }
  int64_t used() const;
  int64_t peak() const;

 private:
  const int64_t total_;
  mutable std::mutex mu_;
  int64_t used_ = 0, peak_ = 0;
};

// 75% of the machine's memory (or of the cgroup's limit when that is lower).
int64_t DefaultMemoryBudget();
// The process's resident set now (bytes), from /proc/self/statm.
int64_t ResidentBytes();
// "8G", "512M", "1048576", "1.5G" (binary units) -> bytes; INVALID_ARGUMENT otherwise.
StatusOr<int64_t> ParseBytes(const std::string& text);
// "1.50 GiB", "12.0 MiB", ...
std::string FormatBytes(int64_t bytes);

}  // namespace voxcap
