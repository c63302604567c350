// Studio micro-benchmarks (Google Benchmark): one VGA view of the demo scene,
// pose + shadow truth, voxel truth, JPEG encode/decode. Run:
//   build/bench/studio_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
#include <benchmark/benchmark.h>

#include "io/files.h"
#include "pipeline/codec/codec.h"
#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

const Studio& DemoStudio() {
  static std::unique_ptr<Studio> studio = [] {
    StatusOr<SceneSpec> scene = LoadScene(std::string(VOXCAP_SOURCE_DIR) + "/scenes/two_people.yaml");
    if (!scene.ok()) std::abort();
    StatusOr<std::unique_ptr<Studio>> s = Studio::Create(*scene);
    if (!s.ok()) std::abort();
    return std::move(*s);
  }();
  return *studio;
}

// Renders frame `t` round-robin over the views.
void RenderLoop(benchmark::State& state, const FrameTruth& t) {
  const Studio& s = DemoStudio();
  cv::Mat bgr, ids;
  int v = 0;
  for (auto _ : state) {
    s.RenderView(t, v, &bgr, &ids);
    v = (v + 1) % s.num_views();
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_RenderView(benchmark::State& state) { RenderLoop(state, DemoStudio().Truth(30)); }
BENCHMARK(BM_RenderView)->Unit(benchmark::kMillisecond);

// The same view with nobody in it: the per-pixel floor of the renderer
// (background, shadow lookup, gain, noise); the rest of BM_RenderView is people.
void BM_RenderEmptyView(benchmark::State& state) {
  const Studio& s = DemoStudio();
  FrameTruth t = s.Truth(30);
  t.people.clear();
  t.shadow.reset();
  RenderLoop(state, t);
}
BENCHMARK(BM_RenderEmptyView)->Unit(benchmark::kMillisecond);

void BM_TruthPose(benchmark::State& state) {
  const Studio& s = DemoStudio();
  int f = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(s.Truth(f));
    f = (f + 1) % s.num_frames();
  }
}
BENCHMARK(BM_TruthPose)->Unit(benchmark::kMillisecond);

void BM_TruthVoxels(benchmark::State& state) {
  const Studio& s = DemoStudio();
  const FrameTruth t = s.Truth(30);
  for (auto _ : state) benchmark::DoNotOptimize(s.Voxels(t));
}
BENCHMARK(BM_TruthVoxels)->Unit(benchmark::kMillisecond);

void BM_JpegEncodeVga(benchmark::State& state) {
  const Studio& s = DemoStudio();
  cv::Mat bgr;
  s.RenderView(s.Truth(30), 0, &bgr, nullptr);
  std::vector<uint8_t> jpg;
  for (auto _ : state) benchmark::DoNotOptimize(EncodeJpeg(bgr, 85, &jpg));
}
BENCHMARK(BM_JpegEncodeVga)->Unit(benchmark::kMillisecond);

void BM_JpegDecodeVga(benchmark::State& state) {
  const Studio& s = DemoStudio();
  cv::Mat bgr;
  s.RenderView(s.Truth(30), 0, &bgr, nullptr);
  std::vector<uint8_t> jpg;
  if (!EncodeJpeg(bgr, 85, &jpg).ok()) std::abort();
  for (auto _ : state) benchmark::DoNotOptimize(DecodeJpeg(jpg.data(), jpg.size()));
}
BENCHMARK(BM_JpegDecodeVga)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
