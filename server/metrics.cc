#include "server/metrics.h"

#include <cmath>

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

std::string RenderPrometheus(const Metrics& m, const std::vector<SessionGauge>& sessions) {
  std::string out;
  auto counter = [&](const char* name, const char* help, const std::atomic<uint64_t>& v) {
    out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " counter\n" + name + " " +
           std::to_string(v.load(std::memory_order_relaxed)) + "\n";
  };
  counter("voxcap_frames_received_total", "Frame sets accepted from clients.", m.frames_received);
  counter("voxcap_frames_processed_total", "Frame sets through the pipeline (with or without error).",
          m.frames_processed);
  counter("voxcap_frames_failed_total", "Frame sets refused (bad input), each answered with an error.",
          m.frames_failed);
  counter("voxcap_frames_dropped_total", "Frame sets dropped by drop-oldest sessions.", m.frames_dropped);
  counter("voxcap_frames_stored_total", "Frame results committed to storage.", m.frames_stored);
  counter("voxcap_poses_stored_total", "Skeletons committed to storage.", m.poses_stored);
  counter("voxcap_store_errors_total", "Results that could not be stored.", m.store_errors);
  counter("voxcap_sessions_created_total", "Sessions created.", m.sessions_created);
  counter("voxcap_sessions_resumed_total", "Interrupted sessions resumed.", m.sessions_resumed);
  counter("voxcap_checkpoints_total", "Session checkpoints committed.", m.checkpoints);
  counter("voxcap_requests_refused_total", "Calls refused for a bad token or a limit.", m.requests_refused);
  counter("voxcap_http_requests_total", "HTTP requests served.", m.http_requests);
  counter("voxcap_segmentation_lost_total",
          "People lost by the segmentation (segmentation_lost events): gone while their predicted silhouette "
          "came out empty in most views.", m.segmentation_lost);
  out += "# HELP voxcap_stage_latency_seconds Per-stage time of each frame set.\n"
         "# TYPE voxcap_stage_latency_seconds histogram\n";
  const std::pair<const char*, const LatencyHistogram*> stages[] = {
      {"queue", &m.queue}, {"decode", &m.decode}, {"segment", &m.segment}, {"carve", &m.carve},
      {"label", &m.label}, {"pose", &m.pose},     {"total", &m.total}};
  for (const auto& [name, h] : stages) {
    h->Render("voxcap_stage_latency_seconds", std::string("stage=\"") + name + "\"", &out);
  }
  out += "# HELP voxcap_sessions_open Open sessions.\n# TYPE voxcap_sessions_open gauge\n";
  out += "voxcap_sessions_open " + std::to_string(sessions.size()) + "\n";
  // One gauge per session: `value` picks the figure.
  auto per_session = [&](const char* name, const char* help, auto value) {
    out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " gauge\n";
    char line[160];
    for (const SessionGauge& s : sessions) {
      const double v = static_cast<double>(value(s));
      if (std::isnan(v)) {
        std::snprintf(line, sizeof line, "%s{session=\"%lld\"} NaN\n", name,
                      static_cast<long long>(s.id));  // NOLINT(runtime/int)
      } else {
        std::snprintf(line, sizeof line, "%s{session=\"%lld\"} %g\n", name,
                      static_cast<long long>(s.id), v);  // NOLINT(runtime/int)
      }
      out += line;
    }
  };
  per_session("voxcap_session_queue_depth", "Frame sets waiting before stage 1.",
              [](const SessionGauge& s) { return s.queue_depth; });
  per_session("voxcap_session_in_flight", "Frame sets inside the pipeline stages.",
              [](const SessionGauge& s) { return s.in_flight; });
  per_session("voxcap_session_fps", "Results per second over the session's last frames.",
              [](const SessionGauge& s) { return s.fps; });
  per_session("voxcap_session_subscribers", "Live subscribers.",
              [](const SessionGauge& s) { return s.subscribers; });
  per_session("voxcap_session_predicted_empty_fraction",
              "Last result, worst view: share of the tracked people's predicted silhouette left empty by the "
              "segmentation (NaN: nobody tracked in view).",
              [](const SessionGauge& s) { return s.worst_predicted_empty; });
  per_session("voxcap_session_ambiguous_fraction",
              "Last result, worst view: share of pixels read as shadow or highlight (NaN: masks sent).",
              [](const SessionGauge& s) { return s.worst_ambiguous; });
  double fps = 0;
  for (const SessionGauge& s : sessions) fps += s.fps;
  char line[160];
  std::snprintf(line, sizeof line,
                "# HELP voxcap_fps Results per second, all sessions.\n# TYPE voxcap_fps gauge\nvoxcap_fps %.2f\n", fps);
  out += line;
  return out;
}

}  // namespace voxcap
