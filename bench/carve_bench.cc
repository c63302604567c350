// Carving benchmarks (one thread unless the name says otherwise):
//   - the Shimosaka et al. volume (120x120x68 at 35 mm), 8 VGA views: table carver
//     (coarse-to-fine and flat) against the straightforward per-voxel loop;
//   - segmentation + carving of an 8-view frame set against decoding its 8 JPEGs,
//     also through the pipeline with the texture cue and guided carving;
//   - scaling with views (4, 8, 16), resolution (VGA, 720p) and voxel size.
// Run: build/bench/carve_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
#include <chrono>
#include <map>
#include <tuple>

#include <benchmark/benchmark.h>
#include <opencv2/core/utility.hpp>
#include <tbb/global_control.h>

#include "pipeline/carve/carver.h"
#include "pipeline/codec/codec.h"
#include "pipeline/pipeline.h"
#include "pipeline/segment/segmenter.h"
#include "io/files.h"
#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

struct Setup {
  std::unique_ptr<Studio> studio;
  std::unique_ptr<ProjectionTable> table;
  std::vector<BitMask> masks;                         // exact masks of one frame
  std::vector<std::vector<uint8_t>> jpegs;            // that frame's views, JPEG q85
  std::vector<std::vector<cv::Mat>> backgrounds;      // per view, the empty room through JPEG
  std::vector<std::unique_ptr<Segmenter>> segmenters;  // one per view
  std::vector<std::unique_ptr<Segmenter>> frozen;      // the same, background update off
  // A clip of consecutive frame sets (JPEG q85 and decoded) for the benchmarks
  // that segment: an adapting background model must see changing frames.
  std::vector<std::vector<std::vector<uint8_t>>> clip_jpegs;
  std::vector<std::vector<cv::Mat>> clip_images;
};

// views, image width (640 or 1280), voxel size in mm.
const Setup& Get(int views, int width, int voxel_mm) {
  static std::map<std::tuple<int, int, int>, std::unique_ptr<Setup>> cache;
  auto& slot = cache[{views, width, voxel_mm}];
  if (slot) return *slot;
  slot = std::make_unique<Setup>();
  const int height = width == 640 ? 480 : 720;
  const double vs = voxel_mm / 1000.0;
  // 4.2 x 4.2 x 2.38 m: 120 x 120 x 68 voxels at 35 mm, as in Shimosaka et al..
  const std::string yaml =
      "name: carve_bench\nseed: 3\nfps: 30\nframes: 40\nbackground_frames: 10\n"
      "rig:\n  ring: {cameras: " + std::to_string(views) + ", radius_m: 4.2, height_m: 2.6, "
      "target: [0, 0, 0.9], width: " + std::to_string(width) + ", height: " + std::to_string(height) +
      ", hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0]}\n"
      "volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: " + std::to_string(vs) +
      ", dims: [" + std::to_string(static_cast<int>(4.2 / vs + 0.5)) + ", " +
      std::to_string(static_cast<int>(4.2 / vs + 0.5)) + ", " +
      std::to_string(static_cast<int>(2.38 / vs + 0.5)) + "]}\n"
      "people:\n"
      "  - {bvh: mocap/cmu/131_01.bvh, position: [-0.8, -0.2], time_offset_s: 1.0, height_m: 1.78}\n"
      "  - {bvh: mocap/cmu/002_01.bvh, position: [0.9, 0.5], heading_deg: 200, height_m: 1.66}\n";
  StatusOr<SceneSpec> scene = ParseScene(yaml, "carve_bench.yaml", std::string(VOXCAP_SOURCE_DIR) + "/data");
  if (!scene.ok()) std::abort();
  StatusOr<std::unique_ptr<Studio>> s = Studio::Create(*scene);
  if (!s.ok()) std::abort();
  slot->studio = std::move(*s);
  StatusOr<ProjectionTable> t = ProjectionTable::Build(slot->studio->rig(), slot->studio->volume());
  if (!t.ok()) std::abort();
  slot->table = std::make_unique<ProjectionTable>(std::move(*t));
  const FrameTruth truth = slot->studio->Truth(20);
  std::vector<uint8_t> jpg;
  for (int v = 0; v < views; ++v) {
    std::vector<cv::Mat> bgs;
    for (int k = 0; k < 10; ++k) {
      cv::Mat img;
      slot->studio->RenderBackground(k, v, &img);
      if (!EncodeJpeg(img, 85, &jpg).ok()) std::abort();
      bgs.push_back(*DecodeJpeg(jpg.data(), jpg.size()));
    }
    slot->backgrounds.push_back(bgs);
    auto seg = ColourDistortionSegmenter::FromEmptyFrames(bgs, {});
    SegmentOptions frozen_opt;
    frozen_opt.learning_rate = 0;
    auto frozen = ColourDistortionSegmenter::FromEmptyFrames(bgs, frozen_opt);
    if (!seg.ok() || !frozen.ok()) std::abort();
    slot->segmenters.push_back(std::move(*seg));
    slot->frozen.push_back(std::move(*frozen));
    cv::Mat img, ids;
    slot->studio->RenderView(truth, v, &img, &ids);
    slot->masks.push_back(BitMask::FromMat(ids));
    if (!EncodeJpeg(img, 85, &jpg).ok()) std::abort();
    slot->jpegs.push_back(jpg);
  }
  return *slot;
}

constexpr int kClipFrames = 12;

// The 8-view VGA setup with its clip (frames 10..21).
const Setup& GetClip() {
  Setup& s = const_cast<Setup&>(Get(8, 640, 35));
  if (!s.clip_jpegs.empty()) return s;
  std::vector<uint8_t> jpg;
  for (int f = 0; f < kClipFrames; ++f) {
    const FrameTruth truth = s.studio->Truth(10 + f);
    std::vector<std::vector<uint8_t>> jpegs;
    std::vector<cv::Mat> images;
    for (int v = 0; v < 8; ++v) {
      cv::Mat img;
      s.studio->RenderView(truth, v, &img, nullptr);
      if (!EncodeJpeg(img, 85, &jpg).ok()) std::abort();
      jpegs.push_back(jpg);
      images.push_back(*DecodeJpeg(jpg.data(), jpg.size()));
    }
    s.clip_jpegs.push_back(std::move(jpegs));
    s.clip_images.push_back(std::move(images));
  }
  return s;
}

void OneThread() {
  static tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  cv::setNumThreads(1);
}

void BM_CarveTable(benchmark::State& state) {
  OneThread();
  const Setup& s = Get(8, 640, 35);
  CarveOptions opt;
  opt.coarse_to_fine = state.range(0) != 0;
  Carver carver(s.table.get(), opt);
  Hull hull;
  for (auto _ : state) {
    if (!carver.Carve(s.masks, &hull).ok()) std::abort();
  }
  state.counters["voxels"] = static_cast<double>(hull.voxels.size());
  state.counters["table_MB"] = s.table->MemoryBytes() / 1e6;
  state.counters["table_build_ms"] = s.table->build_ms();
}
BENCHMARK(BM_CarveTable)->Arg(1)->Arg(0)->ArgName("coarse")->Unit(benchmark::kMillisecond);

void BM_CarveNaive(benchmark::State& state) {
  OneThread();
  const Setup& s = Get(8, 640, 35);
  Hull hull;
  for (auto _ : state) {
    if (!CarveNaive(s.studio->rig(), s.studio->volume(), s.masks, {}, &hull).ok()) std::abort();
  }
  state.counters["voxels"] = static_cast<double>(hull.voxels.size());
}
BENCHMARK(BM_CarveNaive)->Unit(benchmark::kMillisecond)->Iterations(3);

// Segmentation + carving of 8-view VGA frame sets (decoded images in hand,
// the clip's frames in turn)...
void BM_SegmentAndCarve8(benchmark::State& state) {
  OneThread();
  const Setup& s = GetClip();
  std::vector<Segmenter*> segs;
  for (const auto& p : s.segmenters) segs.push_back(p.get());
  Carver carver(s.table.get(), {});
  std::vector<BitMask> masks;
  Hull hull;
  size_t f = 0;
  for (auto _ : state) {
    if (!SegmentViews(segs, s.clip_images[f], &masks).ok()) std::abort();
    if (!carver.Carve(masks, &hull).ok()) std::abort();
    f = (f + 1) % s.clip_images.size();
  }
}
BENCHMARK(BM_SegmentAndCarve8)->Unit(benchmark::kMillisecond);

// The pipeline's path: sparse segmentation (only the tiles near people) then
// carving; adapt:0 with the background update switched off.
void BM_SparseSegmentAndCarve8(benchmark::State& state) {
  OneThread();
  const Setup& s = GetClip();
  std::vector<ColourDistortionSegmenter*> segs;
  for (const auto& p : state.range(0) ? s.segmenters : s.frozen) {
    segs.push_back(static_cast<ColourDistortionSegmenter*>(p.get()));
  }
  Carver carver(s.table.get(), {});
  Hull hull;
  std::vector<BitMask> masks;
  size_t f = 0;
  for (auto _ : state) {
    if (!SegmentViewsSparse(segs, s.clip_images[f], &masks).ok()) std::abort();
    if (!carver.Carve(masks, &hull).ok()) std::abort();
    f = (f + 1) % s.clip_images.size();
  }
  state.counters["voxels"] = static_cast<double>(hull.voxels.size());
}
BENCHMARK(BM_SparseSegmentAndCarve8)->Arg(1)->Arg(0)->ArgName("adapt")->Unit(benchmark::kMillisecond);

// The same through CapturePipeline (Segment + CarveAndLabel, the labeling
// not counted), with the texture cue, guided carving (untracked prior
// included) and cross-view abstention on or off: what those cost per frame
// set.
void BM_PipelineSegmentAndCarve8(benchmark::State& state) {
  OneThread();
  const Setup& s = GetClip();
  PipelineOptions po;
  po.segment.texture_cue = state.range(0) != 0;
  po.guide.enabled = state.range(1) != 0;
  po.guide.untracked_prior = po.guide.enabled;
  po.carve.abstain.enabled = state.range(2) != 0;
  auto pipe = CapturePipeline::Create(s.studio->rig(), po, nullptr);
  if (!pipe.ok() || !(*pipe)->SetBackground(s.backgrounds).ok()) std::abort();
  std::vector<BitMask> masks, undecided;
  std::vector<double> ambiguous;
  FrameOutput out;
  int64_t frame = 0, guided = 0, abstained = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto& images = s.clip_images[frame % s.clip_images.size()];
    if (!(*pipe)->Segment(images, &masks, nullptr, &ambiguous, &undecided).ok()) std::abort();
    if (!(*pipe)->CarveAndLabel(masks, frame, frame * 33333, &out, &ambiguous, &undecided).ok()) std::abort();
    const double s_total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    state.SetIterationTime(s_total - out.timings.label_ms * 1e-3);
    guided += out.guided_voxels;
    abstained += out.abstained_voxels;
    ++frame;
  }
  state.counters["guided_voxels"] = static_cast<double>(guided) / std::max<int64_t>(1, frame);
  state.counters["abstained_voxels"] = static_cast<double>(abstained) / std::max<int64_t>(1, frame);
}
BENCHMARK(BM_PipelineSegmentAndCarve8)
    ->ArgNames({"cue", "guide", "abstain"})
    ->Args({0, 0, 0})
    ->Args({1, 0, 0})
    ->Args({0, 1, 0})
    ->Args({1, 1, 0})
    ->Args({0, 0, 1})
    ->Args({1, 1, 1})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// ...against decoding the same 8 JPEGs.
void BM_Decode8(benchmark::State& state) {
  OneThread();
  const Setup& s = GetClip();
  size_t f = 0;
  for (auto _ : state) {
    for (const auto& j : s.clip_jpegs[f]) benchmark::DoNotOptimize(DecodeJpeg(j.data(), j.size()));
    f = (f + 1) % s.clip_jpegs.size();
  }
}
BENCHMARK(BM_Decode8)->Unit(benchmark::kMillisecond);

// Scaling: views x width x voxel size (carving only, exact masks).
void BM_CarveScaling(benchmark::State& state) {
  OneThread();
  const Setup& s = Get(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)),
                       static_cast<int>(state.range(2)));
  Carver carver(s.table.get(), {});
  Hull hull;
  for (auto _ : state) {
    if (!carver.Carve(s.masks, &hull).ok()) std::abort();
  }
  state.counters["volume_voxels"] = static_cast<double>(s.studio->volume().NumVoxels());
  state.counters["table_MB"] = s.table->MemoryBytes() / 1e6;
}
BENCHMARK(BM_CarveScaling)
    ->ArgNames({"views", "width", "voxel_mm"})
    ->Args({4, 640, 35})
    ->Args({8, 640, 35})
    ->Args({16, 640, 35})
    ->Args({8, 1280, 35})
    ->Args({8, 640, 30})
    ->Args({8, 640, 20})
    ->Unit(benchmark::kMillisecond);

// Scaling of the pipeline's path (sparse segmentation + carving) with views and
// resolution, against decoding the same JPEGs, one frame set (background
// update off, so repeating the frame does not drift the model).
void BM_SparseScaling(benchmark::State& state) {
  OneThread();
  const Setup& s = Get(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)), 35);
  std::vector<cv::Mat> images;
  for (const auto& j : s.jpegs) images.push_back(*DecodeJpeg(j.data(), j.size()));
  std::vector<ColourDistortionSegmenter*> segs;
  for (const auto& p : s.frozen) segs.push_back(static_cast<ColourDistortionSegmenter*>(p.get()));
  Carver carver(s.table.get(), {});
  Hull hull;
  std::vector<BitMask> masks;
  for (auto _ : state) {
    if (!SegmentViewsSparse(segs, images, &masks).ok()) std::abort();
    if (!carver.Carve(masks, &hull).ok()) std::abort();
  }
  // The decode of the same views, timed here so the ratio is from this run.
  const auto t0 = std::chrono::steady_clock::now();
  constexpr int kReps = 20;
  for (int r = 0; r < kReps; ++r) {
    for (const auto& j : s.jpegs) benchmark::DoNotOptimize(DecodeJpeg(j.data(), j.size()));
  }
  state.counters["decode_ms"] =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / kReps;
}
BENCHMARK(BM_SparseScaling)
    ->ArgNames({"views", "width"})
    ->Args({4, 640})
    ->Args({8, 640})
    ->Args({16, 640})
    ->Args({8, 1280})
    ->Unit(benchmark::kMillisecond);

void BM_CarveTwoThreads(benchmark::State& state) {
  static tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
  const Setup& s = Get(8, 640, 35);
  Carver carver(s.table.get(), {});
  Hull hull;
  for (auto _ : state) {
    if (!carver.Carve(s.masks, &hull).ok()) std::abort();
  }
}
BENCHMARK(BM_CarveTwoThreads)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
