// Pose benchmark, one person per call, one thread: the sub-stages of stage 3
// (cylindrical feature, codebook retrieval, Viterbi decoding, articulated
// refinement) and the whole per-person estimate, on the hulls and labels of a
// studio walk (pose_walk.yaml: 8 VGA cameras, 30 mm voxels, through the real
// front end). Each iteration takes the next frame of the sequence. Also the
// four-person scene with people in parallel (all cores).
// The codebook: VOXCAP_BENCH_CODEBOOK=<file>, else the build's default
// codebook (build/codebook/default.vxcb).
// Run: build/bench/pose_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only
#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <filesystem>
#include <map>
#include <set>

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include "bench/pose_score.h"
#include "io/files.h"
#include "pipeline/codec/codec.h"
#include "pipeline/pose/distance_field.h"
#include "pipeline/pose/keypoint_rays.h"
#include "pipeline/pose/silhouette.h"
#include "sim/detector.h"
#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {
namespace {

const std::string kRoot = VOXCAP_SOURCE_DIR;

std::shared_ptr<const Codebook> GetCodebook() {
  static std::shared_ptr<const Codebook> cb = [] {
    // VOXCAP_BENCH_CODEBOOK, else the build's default codebook.
    std::string path = (std::filesystem::read_symlink("/proc/self/exe").parent_path() / ".." /
                        "codebook" / "default.vxcb").string();
    if (const char* e = std::getenv("VOXCAP_BENCH_CODEBOOK")) path = e;
    StatusOr<std::unique_ptr<Codebook>> l = Codebook::Load(path);
    if (!l.ok()) {
      std::fprintf(stderr, "%s\n", l.status().ToString().c_str());
      std::abort();
    }
    std::unique_ptr<Codebook> c = std::move(*l);
    std::fprintf(stderr, "codebook: %d entries, %.1f MB\n", c->size(), c->MemoryBytes() / 1e6);
    return std::shared_ptr<const Codebook>(std::move(c));
  }();
  return cb;
}

struct Frame {
  Hull hull;
  LabeledFrame labels;
  int64_t timestamp_us = 0;
  std::vector<Eigen::Vector3f> person;  // the first track's voxel centres
  float height = 0;
  std::vector<std::vector<Detection2D>> detections;  // the studio detector's (hybrid mode)
};

struct Sequence {
  Volume volume;
  std::vector<Camera> cameras;
  std::vector<Frame> frames;
};

const Sequence& GetSequence(const std::string& scene_file) {
  static std::map<std::string, Sequence> cache;
  auto it = cache.find(scene_file);
  if (it != cache.end()) return it->second;
  Sequence& s = cache[scene_file];
  StatusOr<SceneSpec> scene = LoadScene(kRoot + "/tests/data/scenes/" + scene_file);
  if (!scene.ok()) std::abort();
  Volume& v = *scene->rig.volume;
  const Eigen::Vector3d size = v.voxel_size * v.dims.cast<double>();
  v.voxel_size = 0.03;
  v.dims = (size / v.voxel_size).array().ceil().cast<int>();
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  if (!studio.ok()) std::abort();
  StatusOr<std::unique_ptr<CapturePipeline>> pipe =
      CapturePipeline::Create((*studio)->rig(), {}, nullptr);
  if (!pipe.ok()) std::abort();
  std::vector<std::vector<cv::Mat>> bgs((*studio)->num_views());
  for (int c = 0; c < (*studio)->num_views(); ++c)
    for (int k = 0; k < scene->num_background_frames; ++k) {
      cv::Mat img;
      (*studio)->RenderBackground(k, c, &img);
      bgs[c].push_back(*JpegRoundTrip(img, scene->jpeg_quality));
    }
  if (!(*pipe)->SetBackground(bgs).ok()) std::abort();
  s.volume = (*studio)->volume();
  s.cameras = (*studio)->rig().cameras;
  const SyntheticDetector detector((*studio)->rig(), {});
  for (int f = 0; f < (*studio)->num_frames(); ++f) {
    const FrameTruth truth = (*studio)->Truth(f);
    std::vector<cv::Mat> images;
    for (int c = 0; c < (*studio)->num_views(); ++c) {
      cv::Mat img;
      (*studio)->RenderView(truth, c, &img, nullptr);
      images.push_back(*JpegRoundTrip(img, scene->jpeg_quality));
    }
    FrameOutput out;
    if (!(*pipe)->Process(images, f, truth.timestamp_us, &out).ok()) std::abort();
    if (out.labels.tracks.empty()) continue;
    Frame fr;
    fr.hull = std::move(out.hull);
    fr.labels = std::move(out.labels);
    fr.timestamp_us = truth.timestamp_us;
    fr.detections = detector.Detect(truth).views;
    const int id = fr.labels.tracks[0].id;
    fr.height = static_cast<float>(fr.labels.tracks[0].height_m);
    for (size_t i = 0; i < fr.hull.voxels.size(); ++i)
      if (fr.labels.voxel_track[i] == id)
        fr.person.push_back(s.volume.Center(static_cast<int64_t>(fr.hull.voxels[i])).cast<float>());
    s.frames.push_back(std::move(fr));
  }
  return s;
}

std::unique_ptr<tbb::global_control> OneThread() {
  return std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, 1);
}

void BM_Feature(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  size_t f = 0;
  for (auto _ : state) {
    const Frame& fr = s.frames[f++ % s.frames.size()];
    CylinderFeature feat;
    ComputeCylinderFeature(fr.person, 0, fr.height, &feat);
    benchmark::DoNotOptimize(feat.values[0]);
  }
}

// A frame's head-top height (HeadTopZ: the slices' blobs from the top down).
void BM_HeadTop(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  const PoseOptions o;
  size_t f = 0;
  for (auto _ : state) {
    const Frame& fr = s.frames[f++ % s.frames.size()];
    benchmark::DoNotOptimize(HeadTopZ(fr.person, static_cast<float>(s.volume.voxel_size), fr.height, o));
  }
}

void BM_Retrieval(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  auto cb = GetCodebook();
  std::vector<CylinderFeature> feats(s.frames.size());
  for (size_t f = 0; f < s.frames.size(); ++f)
    ComputeCylinderFeature(s.frames[f].person, 0, s.frames[f].height, &feats[f]);
  std::vector<PoseCandidate> hits;
  size_t f = 0;
  for (auto _ : state) {
    cb->Query(feats[f++ % feats.size()].values.data(), {}, &hits);
    benchmark::DoNotOptimize(hits.data());
  }
  state.counters["entries"] = cb->size();
}

void BM_RetrievalExactScan(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  auto cb = GetCodebook();
  CylinderFeature feat;
  ComputeCylinderFeature(s.frames[0].person, 0, s.frames[0].height, &feat);
  std::vector<PoseCandidate> hits;
  for (auto _ : state) {
    cb->QueryExact(feat.values.data(), 32, &hits);
    benchmark::DoNotOptimize(hits.data());
  }
}

void BM_Decoding(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  auto cb = GetCodebook();
  std::vector<CylinderFeature> feats(s.frames.size());
  std::vector<std::vector<PoseCandidate>> hits(s.frames.size());
  for (size_t f = 0; f < s.frames.size(); ++f) {
    ComputeCylinderFeature(s.frames[f].person, 0, s.frames[f].height, &feats[f]);
    cb->Query(feats[f].values.data(), {}, &hits[f]);
  }
  PoseDecoder dec(cb.get(), {});
  size_t f = 0;
  for (auto _ : state) {
    const size_t k = f++ % feats.size();
    if (k == 0) dec.Reset();
    dec.Push(feats[k].values.data(), hits[k]);
    PoseCandidate c;
    benchmark::DoNotOptimize(dec.Decided(&c));
  }
}

// The refinement's distance field of the person's voxels (BuildField: an
// exact Euclidean transform over their box and a 9 cm margin).
void BM_DistanceField(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  DistanceField df;
  size_t f = 0;
  int64_t cells = 0;
  for (auto _ : state) {
    BuildField(s.frames[f++ % s.frames.size()].person, 0.03f, 0.09f, &df);
    cells += static_cast<int64_t>(df.d.size());
    benchmark::DoNotOptimize(df.d.data());
  }
  state.counters["cells"] = benchmark::Counter(static_cast<double>(cells) / static_cast<double>(state.iterations()));
}

// The silhouette rays of the person's surface voxels in the 8 views.
void BM_SilhouetteRays(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  std::vector<std::vector<Eigen::Vector3d>> surfaces;
  for (const Frame& fr : s.frames) {
    std::set<std::array<int, 3>> occupied;
    auto key = [](const Eigen::Vector3f& p) {
      const Eigen::Vector3i g = (p / 0.03f).array().round().cast<int>();
      return std::array<int, 3>{g.x(), g.y(), g.z()};
    };
    for (const Eigen::Vector3f& p : fr.person) occupied.insert(key(p));
    std::vector<Eigen::Vector3d> surface;
    for (const Eigen::Vector3f& p : fr.person) {
      const std::array<int, 3> g = key(p);
      int inside = 0;
      for (int a = 0; a < 3; ++a)
        for (int d : {-1, 1}) {
          std::array<int, 3> q = g;
          q[a] += d;
          inside += occupied.count(q) > 0;
        }
      if (inside < 6) surface.push_back(p.cast<double>());
    }
    surfaces.push_back(std::move(surface));
  }
  size_t f = 0;
  int64_t rays = 0, voxels = 0;
  std::vector<SilhouetteRay> out;
  for (auto _ : state) {
    const std::vector<Eigen::Vector3d>& surface = surfaces[f++ % surfaces.size()];
    SilhouetteRays(surface, 0.03, s.cameras, 48, &out);
    rays += static_cast<int64_t>(out.size());
    voxels += static_cast<int64_t>(surface.size());
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["rays"] = benchmark::Counter(static_cast<double>(rays) / n);
  state.counters["surface_voxels"] = benchmark::Counter(static_cast<double>(voxels) / n);
}

void BM_Refinement(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("pose_walk.yaml");
  auto cb = GetCodebook();
  // Inputs as the estimator makes them: the decoded pose, 48 runners-up, the
  // previous frame's refined pose.
  struct Input {
    JointPositions init;
    std::vector<JointPositions> alts;
    BodyModel model;
  };
  std::vector<Input> inputs;
  PoseDecoder dec(cb.get(), {});
  for (const Frame& fr : s.frames) {
    CylinderFeature feat;
    ComputeCylinderFeature(fr.person, 0, fr.height, &feat);
    std::vector<PoseCandidate> hits, runners;
    cb->Query(feat.values.data(), {}, &hits);
    dec.Push(feat.values.data(), hits);
    PoseCandidate best;
    dec.Decided(&best);
    Input in;
    in.init = PlaceEntry(*cb, best, fr.height, feat.axis, 0);
    dec.RunnersUp(48, &runners);
    for (const PoseCandidate& c : runners) in.alts.push_back(PlaceEntry(*cb, c, fr.height, feat.axis, 0));
    in.model = BodyModel::FromJoints(in.init, fr.height);
    inputs.push_back(std::move(in));
  }
  // Args: the track hypothesis (a second fit from the previous pose) off /
  // on, the silhouette term off / on.
  RefineOptions ro;
  ro.track_hypothesis = state.range(0) != 0;
  ro.silhouette_weight = state.range(1) != 0 ? 1.0f : 0.0f;
  PoseRefiner refiner(ro);
  size_t f = 0;
  int64_t iterations = 0;
  JointPositions prev = inputs[0].init;
  for (auto _ : state) {
    const size_t k = f++ % inputs.size();
    RefineResult r;
    if (!refiner.Refine(s.frames[k].person, 0.03f, inputs[k].model, inputs[k].init, inputs[k].alts,
                        k ? &prev : nullptr, 1.0f / 30, &r, k ? &prev : nullptr, s.cameras).ok())
      std::abort();
    prev = r.joints;
    iterations += r.iterations;
  }
  state.counters["lm_iterations"] =
      benchmark::Counter(static_cast<double>(iterations) / static_cast<double>(state.iterations()));
}

// The whole per-person estimate (feature + retrieval + decoding + refinement).
// `hybrid`: with the studio detector's detections (faults as its defaults).
void EstimateFrames(benchmark::State& state, const std::string& scene, bool parallel, bool hybrid = false) {
  const auto one = parallel ? nullptr : OneThread();
  const Sequence& s = GetSequence(scene);
  auto cb = GetCodebook();
  PoseOptions po;
  po.refine.track_hypothesis = state.range(0) != 0;  // Args: off / on
  po.refine.silhouette_weight = state.range(1) != 0 ? 1.0f : 0.0f;
  auto est = std::make_unique<PoseEstimator>(cb.get(), s.volume, po);
  est->SetCameras(s.cameras);
  size_t f = 0;
  int64_t people = 0;
  std::vector<PersonPose> out;
  for (auto _ : state) {
    const size_t k = f++ % s.frames.size();
    if (k == 0) {
      state.PauseTiming();
      est = std::make_unique<PoseEstimator>(cb.get(), s.volume, po);
      est->SetCameras(s.cameras);
      state.ResumeTiming();
    }
    out.clear();
    if (!est->Estimate(s.frames[k].hull, s.frames[k].labels, s.frames[k].timestamp_us, &out,
                       hybrid ? &s.frames[k].detections : nullptr).ok())
      std::abort();
    people += static_cast<int64_t>(out.size());
  }
  state.counters["people_per_frame"] =
      benchmark::Counter(static_cast<double>(people) / static_cast<double>(state.iterations()));
}

void BM_PersonTotal(benchmark::State& state) { EstimateFrames(state, "pose_walk.yaml", false); }
void BM_FourPeopleParallel(benchmark::State& state) {
  EstimateFrames(state, "label_cross_four.yaml", true);
}
// Hybrid mode: the same with the detections of 8 views (association,
// keypoint rays in the fits, the bones from the keypoints).
void BM_PersonHybrid(benchmark::State& state) { EstimateFrames(state, "pose_walk.yaml", false, true); }
void BM_FourPeopleHybrid(benchmark::State& state) { EstimateFrames(state, "label_cross_four.yaml", true, true); }
// The association alone: four people's voxels, 8 views of detections.
void BM_AssignDetections(benchmark::State& state) {
  const auto one = OneThread();
  const Sequence& s = GetSequence("label_cross_four.yaml");
  size_t f = 0;
  std::vector<std::vector<int>> assigned;
  for (auto _ : state) {
    const Frame& fr = s.frames[f++ % s.frames.size()];
    std::map<int, std::vector<Eigen::Vector3f>> people;
    for (size_t i = 0; i < fr.hull.voxels.size(); ++i)
      if (fr.labels.voxel_track[i] > 0)
        people[fr.labels.voxel_track[i]].push_back(s.volume.Center(static_cast<int64_t>(fr.hull.voxels[i])).cast<float>());
    std::vector<std::span<const Eigen::Vector3f>> spans;
    for (const auto& [id, v] : people) spans.emplace_back(v);
    if (!AssignDetections(s.cameras, spans, 0.03f, fr.detections, {}, &assigned).ok()) std::abort();
  }
}

BENCHMARK(BM_Feature)->Unit(benchmark::kMillisecond)->Iterations(400);
BENCHMARK(BM_HeadTop)->Unit(benchmark::kMillisecond)->Iterations(400);
BENCHMARK(BM_Retrieval)->Unit(benchmark::kMillisecond)->Iterations(400);
BENCHMARK(BM_RetrievalExactScan)->Unit(benchmark::kMillisecond)->Iterations(20);
BENCHMARK(BM_Decoding)->Unit(benchmark::kMillisecond)->Iterations(400);
BENCHMARK(BM_DistanceField)->Unit(benchmark::kMillisecond)->Iterations(400);
BENCHMARK(BM_SilhouetteRays)->Unit(benchmark::kMillisecond)->Iterations(400);
BENCHMARK(BM_Refinement)->Unit(benchmark::kMillisecond)->Iterations(200)->ArgsProduct({{0, 1}, {0, 1}});
BENCHMARK(BM_PersonTotal)->Unit(benchmark::kMillisecond)->Iterations(200)->ArgsProduct({{0, 1}, {0, 1}});
BENCHMARK(BM_FourPeopleParallel)->Unit(benchmark::kMillisecond)->Iterations(100)->ArgsProduct({{0, 1}, {0, 1}});
BENCHMARK(BM_PersonHybrid)->Unit(benchmark::kMillisecond)->Iterations(200)->Args({1, 0});
BENCHMARK(BM_FourPeopleHybrid)->Unit(benchmark::kMillisecond)->Iterations(100)->Args({1, 0});
BENCHMARK(BM_AssignDetections)->Unit(benchmark::kMillisecond)->Iterations(200);

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
