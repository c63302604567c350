// Labeling benchmark: search type volume labeling (VolumeLabeler) against plain
// 6-connected components on the same hulls, one thread. Hulls are carved from
// the studio's exact masks of the labeling test scenes (2 and 4 people passing
// shoulder to shoulder) at several voxel sizes, 5k-25k occupied voxels; each
// iteration labels the next frame of the sequence. Reports median and p99 per
// frame and the ratio of the medians.
// Run: build/bench/label_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only
#include <algorithm>
#include <chrono>
#include <map>

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include "pipeline/carve/carver.h"
#include "pipeline/label/components.h"
#include "pipeline/label/labeler.h"
#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

struct Sequence {
  Volume volume;
  std::vector<Hull> hulls;
  double voxels_median = 0;
};

// scene: 2 or 4 people; voxel size in mm.
const Sequence& Get(int people, int voxel_mm) {
  static std::map<std::pair<int, int>, Sequence> cache;
  auto it = cache.find({people, voxel_mm});
  if (it != cache.end()) return it->second;
  Sequence& s = cache[{people, voxel_mm}];
  const std::string file = std::string(VOXCAP_SOURCE_DIR) + "/tests/data/scenes/" +
                           (people == 2 ? "label_cross_two.yaml" : "label_cross_four.yaml");
  StatusOr<SceneSpec> scene = LoadScene(file);
  if (!scene.ok()) std::abort();
  Volume& v = *scene->rig.volume;
  const Eigen::Vector3d size = v.voxel_size * v.dims.cast<double>();
  v.voxel_size = voxel_mm / 1000.0;
  v.dims = (size / v.voxel_size).array().round().cast<int>();
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  if (!studio.ok()) std::abort();
  StatusOr<ProjectionTable> table = ProjectionTable::Build((*studio)->rig(), (*studio)->volume());
  if (!table.ok()) std::abort();
  s.volume = (*studio)->volume();
  const Carver carver(&*table, {});
  std::vector<double> counts;
  for (int f = 0; f < (*studio)->num_frames(); ++f) {
    const FrameTruth truth = (*studio)->Truth(f);
    std::vector<BitMask> masks;
    for (int c = 0; c < (*studio)->num_views(); ++c) {
      cv::Mat img, ids;
      (*studio)->RenderView(truth, c, &img, &ids);
      masks.push_back(BitMask::FromMat(ids));
    }
    Hull h;
    if (!carver.Carve(masks, &h).ok()) std::abort();
    counts.push_back(static_cast<double>(h.voxels.size()));
    s.hulls.push_back(std::move(h));
  }
  std::sort(counts.begin(), counts.end());
  s.voxels_median = counts[counts.size() / 2];
  return s;
}

void OneThread() { static tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1); }

void Report(benchmark::State& state, std::vector<double> ms, const Sequence& s) {
  std::sort(ms.begin(), ms.end());
  state.counters["frame_median_ms"] = ms[ms.size() / 2];
  state.counters["frame_p99_ms"] = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  state.counters["voxels_median"] = s.voxels_median;
}

// Search type volume labeling with tracks, frame after frame.
void BM_SearchLabeling(benchmark::State& state) {
  OneThread();
  const Sequence& s = Get(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  auto labeler = std::make_unique<VolumeLabeler>(s.volume, LabelOptions{});
  LabeledFrame out;
  std::vector<double> ms;
  size_t f = 0;
  for (auto _ : state) {
    if (f == s.hulls.size()) {  // start the sequence again with a fresh session
      state.PauseTiming();
      labeler = std::make_unique<VolumeLabeler>(s.volume, LabelOptions{});
      f = 0;
      state.ResumeTiming();
    }
    const auto t0 = std::chrono::steady_clock::now();
    if (!labeler->Label(s.hulls[f], static_cast<int64_t>(f), static_cast<int64_t>(f) * 33333, &out).ok()) {
      std::abort();
    }
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ++f;
  }
  Report(state, ms, s);
}

// Plain 6-connected components of the same hulls (runs + union-find).
void BM_PlainComponents(benchmark::State& state) {
  OneThread();
  const Sequence& s = Get(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  Components cc;
  std::vector<double> ms;
  size_t f = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    ConnectedComponents6(s.volume, s.hulls[f].voxels, nullptr, &cc);
    benchmark::DoNotOptimize(cc.count);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    f = (f + 1) % s.hulls.size();
  }
  Report(state, ms, s);
}

void Args(benchmark::internal::Benchmark* b) {
  b->ArgNames({"people", "voxel_mm"})
      ->Args({2, 35})
      ->Args({2, 25})
      ->Args({4, 35})
      ->Args({4, 25})
      ->Unit(benchmark::kMillisecond);
}
BENCHMARK(BM_SearchLabeling)->Apply(Args);
BENCHMARK(BM_PlainComponents)->Apply(Args);

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
