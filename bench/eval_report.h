// Helpers for the evaluation report (docs/evaluation.md): timing samples with
// medians and percentiles, written as numbers whose unit is in the key name.
#pragma once

#include <algorithm>
#include <vector>

#include <nlohmann/json.hpp>

namespace voxcap {

class Samples {
 public:
  void Add(double v) { v_.push_back(v); }
  size_t size() const { return v_.size(); }
  double Percentile(double q) const {
    if (v_.empty()) return 0;
    std::vector<double> s = v_;
    std::sort(s.begin(), s.end());
    const double pos = q * (s.size() - 1);
    const size_t i = static_cast<size_t>(pos);
    const size_t k = std::min(i + 1, s.size() - 1);
    return s[i] + (pos - i) * (s[k] - s[i]);
  }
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
