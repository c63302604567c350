// Segmentation benchmarks: one VGA view of the demo scene, one thread, ours
// against OpenCV MOG2 on the same frames (issue: >= 5x faster), plus the JPEG
// decode of the same view (the per-frame floor). Run:
//   build/bench/segment_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
#include <benchmark/benchmark.h>
#include <opencv2/core/utility.hpp>

#include "pipeline/segment/segmenter.h"
#include "io/files.h"
#include "pipeline/codec/codec.h"
#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

struct Fixture {
  std::vector<cv::Mat> backgrounds, frames;
  std::vector<std::vector<uint8_t>> jpegs;
};

const Fixture& Data() {
  static Fixture* fx = [] {
    auto* f = new Fixture();
    StatusOr<SceneSpec> scene =
        LoadScene(std::string(VOXCAP_SOURCE_DIR) + "/scenes/two_people.yaml");
    if (!scene.ok()) std::abort();
    StatusOr<std::unique_ptr<Studio>> s = Studio::Create(*scene);
    if (!s.ok()) std::abort();
    auto through_jpeg = [&](const cv::Mat& img) {
      std::vector<uint8_t> jpg;
      if (!EncodeJpeg(img, 85, &jpg).ok()) std::abort();
      f->jpegs.push_back(jpg);
      return *DecodeJpeg(jpg.data(), jpg.size());
    };
    for (int k = 0; k < scene->num_background_frames; ++k) {
      cv::Mat img;
      (*s)->RenderBackground(k, 0, &img);
      f->backgrounds.push_back(through_jpeg(img));
    }
    f->jpegs.clear();
    for (int fr = 0; fr < 30; ++fr) {
      cv::Mat img;
      (*s)->RenderView((*s)->Truth(fr), 0, &img, nullptr);
      f->frames.push_back(through_jpeg(img));
    }
    return f;
  }();
  return *fx;
}

void Run(benchmark::State& state, Segmenter* seg, bool sparse = false) {
  const Fixture& d = Data();
  BitMask mask;
  size_t i = 0;
  auto* ours = dynamic_cast<ColourDistortionSegmenter*>(seg);
  for (auto _ : state) {
    const Status s = sparse ? ours->SegmentSparse(d.frames[i], &mask)
                            : seg->Segment(d.frames[i], &mask, nullptr);
    if (!s.ok()) std::abort();
    i = (i + 1) % d.frames.size();
  }
  state.SetItemsProcessed(state.iterations());
}

// cleanup: 0 none, 1 speckle (default), 2 majority; adapt: background model
// update on (default) or off; sparse: SegmentSparse (the carver's path);
// cue: the texture cue on (SegmentOptions::texture_cue, off by default).
void BM_SegmentColourDistortion(benchmark::State& state) {
  cv::setNumThreads(1);
  SegmentOptions opt;
  opt.speckle_filter = state.range(0) == 1;
  opt.majority_filter = state.range(0) == 2;
  if (state.range(1) == 0) opt.learning_rate = 0;
  opt.texture_cue = state.range(3) != 0;
  auto seg = ColourDistortionSegmenter::FromEmptyFrames(Data().backgrounds, opt);
  if (!seg.ok()) std::abort();
  Run(state, seg->get(), state.range(2) != 0);
}
BENCHMARK(BM_SegmentColourDistortion)
    ->ArgNames({"cleanup", "adapt", "sparse", "cue"})
    ->Args({1, 1, 0, 0})
    ->Args({0, 1, 0, 0})
    ->Args({2, 1, 0, 0})
    ->Args({1, 0, 0, 0})
    ->Args({1, 1, 1, 0})
    ->Args({1, 0, 1, 0})
    ->Args({1, 1, 0, 1})
    ->Args({1, 1, 1, 1})
    ->Unit(benchmark::kMillisecond);

void BM_SegmentMog2(benchmark::State& state) {
  cv::setNumThreads(1);  // MOG2 parallelises internally; compare one core with one core
  SegmentOptions opt;
  opt.speckle_filter = false;  // MOG2's own output, no clean-up
  auto seg = Mog2Segmenter::Create(Data().backgrounds, opt);
  if (!seg.ok()) std::abort();
  Run(state, seg->get());
}
BENCHMARK(BM_SegmentMog2)->Unit(benchmark::kMillisecond);

void BM_JpegDecodeVga(benchmark::State& state) {
  const Fixture& d = Data();
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(DecodeJpeg(d.jpegs[i].data(), d.jpegs[i].size()));
    i = (i + 1) % d.jpegs.size();
  }
}
BENCHMARK(BM_JpegDecodeVga)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
