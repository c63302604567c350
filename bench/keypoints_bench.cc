// The keypoint path (issue 16 target: association + triangulation +
// assembly <= 2 ms per frame for 4 people and 8 views on one core): people
// standing apart and close, 2 px of noise, 10 % of keypoints missed, one
// false detection. BM_JointCandidates is the first step alone;
// BM_KeypointFrame the whole frame: candidates, assembly, tracks and the
// joint filter (the tracker and filter see the same frame again each
// iteration, as a person standing still).
// Run: build/bench/keypoints_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only
#include <benchmark/benchmark.h>

#include "pipeline/geometry/test_ring.h"
#include "pipeline/keypoints/assemble.h"
#include "pipeline/keypoints/associate.h"
#include "pipeline/keypoints/smooth.h"
#include "pipeline/keypoints/track.h"
#include "pipeline/keypoints/test_people.h"

namespace voxcap {
namespace {

Scene Frame(const std::vector<Camera>& cams, int64_t count) {
  std::vector<Person3D> people;
  for (int h = 0; h < count; ++h)
    people.push_back(Standing({0.7 * std::cos(1.7 * h), 0.7 * std::sin(1.7 * h)}, 0.9 * h));
  return Detect(cams, people, 2.0, 0.1, true, 11);
}

// Args: views, people.
void BM_JointCandidates(benchmark::State& state) {
  const std::vector<Camera> cams = TestRing(static_cast<int>(state.range(0)));
  const Scene s = Frame(cams, state.range(1));
  std::vector<JointCandidate> c;
  for (auto _ : state) {
    if (!TriangulateJointCandidates(cams, s.views, {}, &c).ok()) std::abort();
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["candidates"] = static_cast<double>(c.size());
}

BENCHMARK(BM_JointCandidates)->Unit(benchmark::kMillisecond)->Args({8, 4})->Args({8, 2})->Args({4, 4})->Args({3, 2});

void BM_KeypointFrame(benchmark::State& state) {
  const std::vector<Camera> cams = TestRing(static_cast<int>(state.range(0)));
  const Scene s = Frame(cams, state.range(1));
  std::vector<JointCandidate> c;
  std::vector<KeypointPerson> people;
  KeypointTracker tracker({}, {});
  JointFilter filter({});
  LabeledFrame labels;
  std::vector<int> ids;
  int64_t frame = 0;
  for (auto _ : state) {
    if (!TriangulateJointCandidates(cams, s.views, {}, &c).ok() ||
        !AssemblePeople(cams, s.views, c, {}, {}, &people).ok() ||
        !tracker.Track(people, frame, frame * 33333, &labels, &ids).ok())
      std::abort();
    for (size_t i = 0; i < people.size(); ++i)
      if (ids[i] != 0) filter.Filter(ids[i], frame * 33333, &people[i]);
    ++frame;
    benchmark::DoNotOptimize(people.data());
  }
  state.counters["people"] = static_cast<double>(people.size());
}

BENCHMARK(BM_KeypointFrame)->Unit(benchmark::kMillisecond)->Args({8, 4})->Args({3, 2});

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
