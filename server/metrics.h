// Server-wide counters and latency histograms, rendered in the Prometheus
// text format at /metrics. Updates are lock-free (atomics); only rendering
// takes a lock-free snapshot, so a scrape never slows a session.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

namespace voxcap {

// Cumulative-bucket histogram of milliseconds.
class LatencyHistogram {
 public:
  static constexpr std::array<double, 12> kBoundsMs = {1,  2,   5,   10,  20,   33,
                                                       50, 100, 200, 500, 1000, 5000};
  void Observe(double ms);
  // "name_bucket{le=...,stage="x"} n" lines plus _sum and _count.
  void Render(const std::string& name, const std::string& labels, std::string* out) const;

 private:
  std::array<std::atomic<uint64_t>, kBoundsMs.size() + 1> buckets_{};
  std::atomic<uint64_t> count_{0};
  std::atomic<uint64_t> sum_us_{0};
};

struct Metrics {
  std::atomic<uint64_t> frames_received{0};
  std::atomic<uint64_t> frames_processed{0};
  std::atomic<uint64_t> frames_failed{0};
  std::atomic<uint64_t> frames_dropped{0};
  std::atomic<uint64_t> frames_stored{0};
  std::atomic<uint64_t> poses_stored{0};
  std::atomic<uint64_t> store_errors{0};
  std::atomic<uint64_t> sessions_created{0};
  std::atomic<uint64_t> sessions_resumed{0};
  std::atomic<uint64_t> checkpoints{0};  // checkpoints committed
  std::atomic<uint64_t> requests_refused{0};  // bad token, over a limit
  std::atomic<uint64_t> http_requests{0};
  std::atomic<uint64_t> segmentation_lost{0};  // segmentation_lost events
  LatencyHistogram queue, decode, segment, carve, label, pose, total;
};

// Per live session, at scrape time.
struct SessionGauge {
  int64_t id = 0;
  int queue_depth = 0;  // frame sets waiting before stage 1
  int in_flight = 0;    // frame sets inside the stages
  double fps = 0;       // results per second over the last frames
  int subscribers = 0;
  // The last result's worst view (NaN: no view had the figure).
  double worst_predicted_empty = 0, worst_ambiguous = 0;
};

// The Prometheus text exposition of `m` and the sessions.
std::string RenderPrometheus(const Metrics& m, const std::vector<SessionGauge>& sessions);

}  // namespace voxcap
