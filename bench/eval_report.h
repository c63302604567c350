// Helpers for the evaluation report (docs/evaluation.md): timing samples with
// medians and percentiles, written as numbers whose unit is in the key name.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/stats.h"

namespace voxcap {

// A figure, or null when there is none (NaN: nothing was scored).
inline nlohmann::json Figure(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

class Samples {
 public:
  void Add(double v) { v_.push_back(v); }
  size_t size() const { return v_.size(); }
  // NaN (null in JSON) when nothing was measured.
  double Percentile(double q) const { return voxcap::Percentile(v_, q); }
  double Median() const { return Percentile(0.5); }
  double Sum() const {
    double t = 0;
    for (double x : v_) t += x;
    return t;
  }
  // {"<prefix>_median_ms": .., "<prefix>_p99_ms": ..} from samples in milliseconds.
  void WriteMs(nlohmann::json& j, const std::string& prefix) const {
    j[prefix + "_median_ms"] = Median();
    j[prefix + "_p99_ms"] = Percentile(0.99);
  }

 private:
  std::vector<double> v_;
};

}  // namespace voxcap
