// The keypoint path's joint-candidate triangulation (issue 16 target:
// association + triangulation + assembly <= 2 ms per frame for 4 people and
// 8 views on one core): people standing apart and close, 2 px of noise,
// 10 % of keypoints missed, one false detection.
// Run: build/bench/keypoints_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only
#include <benchmark/benchmark.h>

#include "pipeline/geometry/test_ring.h"
#include "pipeline/keypoints/associate.h"
#include "pipeline/keypoints/test_people.h"

namespace voxcap {
namespace {

// Args: views, people.
void BM_JointCandidates(benchmark::State& state) {
  const std::vector<Camera> cams = TestRing(static_cast<int>(state.range(0)));
  std::vector<Person3D> people;
  for (int h = 0; h < state.range(1); ++h)
    people.push_back(Standing({0.7 * std::cos(1.7 * h), 0.7 * std::sin(1.7 * h)}, 0.9 * h));
  const Scene s = Detect(cams, people, 2.0, 0.1, true, 11);
  std::vector<JointCandidate> c;
  for (auto _ : state) {
    if (!TriangulateJointCandidates(cams, s.views, {}, &c).ok()) std::abort();
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["candidates"] = static_cast<double>(c.size());
}

BENCHMARK(BM_JointCandidates)->Unit(benchmark::kMillisecond)->Args({8, 4})->Args({8, 2})->Args({4, 4})->Args({3, 2});

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
