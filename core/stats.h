// Order statistics the whole project reads the same way: the q-quantile with
// linear interpolation between the two nearest ranks (numpy's default), so a
// p99 printed by the CLI, a benchmark and the evaluation report agree.
//
//   double p99 = Percentile(latencies_ms, 0.99);
#pragma once

#include <vector>

namespace voxcap {

// q in [0, 1] (clamped). NaN for no samples: nothing measured is not 0.
double Percentile(std::vector<double> v, double q);
inline double Median(std::vector<double> v) { return Percentile(std::move(v), 0.5); }
// The sample at the rank nearest to q (n - 1), not interpolated: always a
// value that was measured (the mocap mapping reads body heights and the
// floor this way). NaN for no samples.
double NearestRank(std::vector<double> v, double q);

}  // namespace voxcap
