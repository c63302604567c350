// voxcap-eval: renders a studio scene, runs every pipeline stage that exists on
// it, and writes a JSON report of accuracy against ground truth and per-stage
// timings (docs/evaluation.md). Stages not built yet appear as null.
//
//   voxcap-eval --scene scenes/two_people.yaml --report out/report.json
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <CLI/CLI.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include "bench/eval_report.h"
#include "bench/keypoint_score.h"
#include "bench/label_score.h"
#include "bench/pose_score.h"
#include "pipeline/carve/carver.h"
#include "pipeline/codec/codec.h"
#include "pipeline/label/components.h"
#include "pipeline/label/labeler.h"
#include "pipeline/pipeline.h"
#include "pipeline/segment/morphology.h"
#include "pipeline/segment/segmenter.h"
#include "io/files.h"
#include "sim/progress.h"
#include "sim/scene.h"
#include "sim/studio.h"

using namespace voxcap;
using Clock = std::chrono::steady_clock;

namespace {

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct Counts {
  int64_t tp = 0, fp = 0, fn = 0, shadow = 0, shadow_bg = 0;
  // The people's true pixels by the class the model gave them, before the
  // mask's clean-up (PixelClass; with --pixel-classes only).
  std::array<int64_t, 4> person_as{};
  double F1() const { return 2.0 * tp / std::max<int64_t>(1, 2 * tp + fp + fn); }
};

// One evaluation of a scene: the stages as functions over the state they
// share (the studio, the models, the per-stage samples). Everything runs on
// one thread, so the timings are per-core figures.
class Evaluation {
 public:
  Evaluation(const SceneSpec& scene, const Studio& studio, int frames, ProjectionTable table,
             const CarveOptions& carve)
      : scene(scene), studio(studio), n(frames), views(studio.num_views()), table(std::move(table)),
        carve(carve), carver(&this->table, carve), labeler(studio.volume(), label_options),
        label_scorer(studio.volume(), static_cast<int>(scene.people.size()), labeler.min_person_voxels(),
                     label_options.birth_frames),
        seg_ours(views), seg_mog(views) {}

  // Background models per view from the empty-room frames, through JPEG like
  // everything a client sends. `pipe`: the pipeline's path (its own models,
  // sparse segmentation, carving, guided carving when on, labeling), so each
  // set of models sees every frame once.
  Status BuildModels() {
    std::vector<uint8_t> buf;
    for (int v = 0; v < views; ++v) {
      std::vector<cv::Mat> bgs;
      for (int k = 0; k < scene.num_background_frames; ++k) {
        cv::Mat img;
        studio.RenderBackground(k, v, &img);
        VOXCAP_RETURN_IF_ERROR(EncodeJpeg(img, scene.jpeg_quality, &buf));
        bgs.push_back(*DecodeJpeg(buf.data(), buf.size()));
      }
      if (bgs.empty()) return InvalidArgumentError("the scene has no background frames");
      auto a = ColourDistortionSegmenter::FromEmptyFrames(bgs, segment);
      auto b = Mog2Segmenter::Create(bgs, {});
      if (!a.ok() || !b.ok()) return InternalError("background models");
      ours.push_back(std::move(*a));
      mog2.push_back(std::move(*b));
      backgrounds.push_back(std::move(bgs));
    }
    PipelineOptions po;
    po.segment = segment;
    po.carve = carve;
    po.label = label_options;
    po.guide = guide;
    VOXCAP_ASSIGN_OR_RETURN(pipe, CapturePipeline::Create(studio.rig(), po, nullptr));
    VOXCAP_RETURN_IF_ERROR(pipe->SetBackground(backgrounds));
    backgrounds.clear();
    return OkStatus();
  }

  // One frame: every view rendered, encoded, decoded and segmented (ours and
  // MOG2 against the truth masks), then carved and labeled.
  Status Frame(int f) {
    auto t0 = Clock::now();
    const FrameTruth truth = studio.Truth(f);
    truth_ms.Add(MsSince(t0));
    t0 = Clock::now();
    const VoxelTruth vox = studio.Voxels(truth);
    voxel_ms.Add(MsSince(t0));
    for (const auto& list : vox.per_person) voxels_per_person.Add(static_cast<double>(list.size()));
    std::vector<BitMask> frame_masks(views);
    std::vector<cv::Mat> decoded(views);
    for (int v = 0; v < views; ++v) VOXCAP_RETURN_IF_ERROR(View(f, v, truth, &frame_masks[v], &decoded[v]));
    return CarveAndLabel(f, vox, frame_masks, decoded);
  }

  // The decode floor, timed in a loop of its own: interleaved with the
  // segmenters' models (tens of MB per view) it would run on cold caches.
  Status DecodeFloor() {
  for (int rep = 0; rep < 3; ++rep) {
    for (const auto& j : kept_jpegs) {
      const auto t0 = Clock::now();
      StatusOr<cv::Mat> dec = DecodeJpeg(j.data(), j.size());
      decode_ms.Add(MsSince(t0));
      if (!dec.ok()) return dec.status();
    }
  }
    return OkStatus();
  }

  nlohmann::json StudioReport(double setup_ms) const {
    nlohmann::json st;
    st["render_views_per_s_per_core"] = render_ms.size() / (render_ms.Sum() / 1e3);
    // One-time: clips, per-pixel rays and the static room per camera (all cores).
    st["setup_ms"] = setup_ms;
    // Same-run ratio: rendering a view against decoding its JPEG.
    st["render_to_jpeg_decode_ratio"] = render_ms.Median() / decode_ms.Median();
    render_ms.WriteMs(st, "render_view");
    truth_ms.WriteMs(st, "truth_pose");
    voxel_ms.WriteMs(st, "truth_voxels");
    encode_ms.WriteMs(st, "jpeg_encode_view");
    decode_ms.WriteMs(st, "jpeg_decode_view");
    st["foreground_fraction_median"] = fg_fraction.Median();
    st["truth_voxels_per_person_median"] = voxels_per_person.Median();
    st["joints_on_own_silhouette_fraction"] =
        projected_joints ? static_cast<double>(visible_joints) / projected_joints : 0.0;
    return st;
  }

  nlohmann::json SegmentationReport() const {
    nlohmann::json seg;
    Samples f1, f1_mog, sh, sh_mog;
    nlohmann::json per_view = nlohmann::json::array();
    for (int v = 0; v < views; ++v) {
      auto frac = [](const Counts& c) {
        return static_cast<double>(c.shadow_bg) / std::max<int64_t>(1, c.shadow);
      };
      f1.Add(seg_ours[v].F1());
      f1_mog.Add(seg_mog[v].F1());
      sh.Add(frac(seg_ours[v]));
      sh_mog.Add(frac(seg_mog[v]));
      per_view.push_back({{"view", studio.rig().cameras[v].name},
                          {"f1", seg_ours[v].F1()},
                          {"shadow_as_background_fraction", frac(seg_ours[v])},
                          {"mog2_f1", seg_mog[v].F1()}});
    }
    seg["method"] = ours[0]->name();
    seg["f1_min"] = f1.Percentile(0);
    seg["f1_median"] = f1.Median();
    seg["shadow_as_background_fraction_min"] = sh.Percentile(0);
    seg["mog2_f1_median"] = f1_mog.Median();
    seg["mog2_shadow_as_background_fraction_min"] = sh_mog.Percentile(0);
    seg_ms.WriteMs(seg, "segment_view");
    mog_ms.WriteMs(seg, "mog2_view");
    seg["speedup_vs_mog2"] = mog_ms.Median() / seg_ms.Median();
    seg["segment_to_jpeg_decode_ratio"] = seg_ms.Median() / decode_ms.Median();
    seg["per_view"] = per_view;
    if (pixel_classes) {
      // Where the people's pixels went: read as the room itself (its colour
      // and brightness), as a shadow, as a highlight, or as a person.
      std::array<int64_t, 4> all{};
      for (const Counts& c : seg_ours)
        for (int k = 0; k < 4; ++k) all[k] += c.person_as[k];
      const double total = static_cast<double>(std::max<int64_t>(1, all[0] + all[1] + all[2] + all[3]));
      seg["person_pixels_as"] = {{"background", all[kClassBackground] / total},
                                 {"shadow", all[kClassShadow] / total},
                                 {"highlight", all[kClassHighlight] / total},
                                 {"foreground", all[kClassForeground] / total}};
      // The classes come from the scalar path: these timings are not the
      // segmenter's speed (segment_bench is).
      seg["timings_with_pixel_classes"] = true;
    }
    return seg;
  }

  nlohmann::json HullReport() const {
    nlohmann::json hull;
    hull["recall_fraction"] = static_cast<double>(hull_kept) / std::max<int64_t>(1, hull_truth);
    hull["precision_fraction"] = static_cast<double>(hull_kept) / std::max<int64_t>(1, hull_total);
    hull["voxels_median"] = hull_voxels.Median();
    hull["table_build_ms"] = table.build_ms();
    hull["table_memory_mb"] = table.MemoryBytes() / 1e6;
    carve_ms.WriteMs(hull, "carve_frame");
    // The same from the pipeline's path (SegmentSparse + carve, all views).
    hull["sparse_recall_fraction"] =
        static_cast<double>(sparse_kept) / std::max<int64_t>(1, hull_truth);
    hull["sparse_precision_fraction"] =
        static_cast<double>(sparse_kept) / std::max<int64_t>(1, sparse_total);
    sparse_ms.WriteMs(hull, "sparse_segment_and_carve_frame");
    hull["guided"] = pipe && pipe->guided();  // asked for and the rig has the cameras for it
    hull["guided_voxels_per_frame"] = static_cast<double>(guided_total) / std::max(1, n);
    {
      // Of the true voxels the pipeline's hull missed, the share that 0, 1,
      // 2, 3 and 4+ cameras read as background (0: too few cameras see it,
      // or it was carved and nothing put it back, e.g. under a floor rule).
      int64_t missed = 0;
      for (int64_t k : missed_by_votes) missed += k;
      nlohmann::json shares = nlohmann::json::array();
      for (int64_t k : missed_by_votes) shares.push_back(static_cast<double>(k) / std::max<int64_t>(1, missed));
      hull["missed_by_background_votes"] = shares;
    }
    hull["abstain"] = carve.abstain.enabled;
    hull["abstained_voxels_per_frame"] = static_cast<double>(abstained_total) / std::max(1, n);
    return hull;
  }

  nlohmann::json LabelingReport() {
    nlohmann::json lj = label_scorer.Finish().ToJson();
    lj["method"] = "search_type_volume_labeling";
    lj["search_distance_voxels"] = labeler.search_distance_voxels();
    lj["min_person_voxels"] = labeler.min_person_voxels();
    lj["events"] = {{"enter", label_events[LabelEvent::kEnter]},
                    {"leave", label_events[LabelEvent::kLeave]},
                    {"contact_start", label_events[LabelEvent::kContactStart]},
                    {"contact_end", label_events[LabelEvent::kContactEnd]}};
    lj["hull_voxels_median"] = label_voxels.Median();
    label_ms.WriteMs(lj, "label_frame");
    cc_ms.WriteMs(lj, "plain_components_frame");
    lj["label_to_plain_components_ratio"] = label_ms.Median() / std::max(1e-9, cc_ms.Median());
    return lj;
  }

  // Skeletons: the whole pipeline again (its own segmenters and tracks),
  // scored against the true joints at 30 mm voxels as the scene gives.
  // `hybrid`: with the studio detector's detections (default faults)
  // beside the images (the hybrid mode, docs/keypoints.md).
  StatusOr<nlohmann::json> PoseReport(const std::string& scene_path, const std::string& codebook_path,
                                      int frames, bool hybrid = false) const {
    StatusOr<std::unique_ptr<Codebook>> cb = Codebook::Load(codebook_path);
    if (!cb.ok()) return cb.status();
    nlohmann::json pj;
    pj["codebook"] = {{"path", codebook_path}, {"entries", (*cb)->size()},
                      {"memory_mb", (*cb)->MemoryBytes() / 1e6}};
    // Whether the scene's motions are in the codebook (then this is not a
    // held-out figure; docs/pose.md has the held-out ones).
    nlohmann::json inside = nlohmann::json::array();
    for (const PersonSpec& p : scene.people) {
      const std::string clip = std::filesystem::path(p.bvh).filename().string();
      for (const std::string& c : (*cb)->info().clips)
        if (c == clip) inside.push_back(clip);
    }
    pj["scene_clips_in_codebook"] = inside;
    std::shared_ptr<const Codebook> shared(std::move(*cb));
    PoseRunOptions po;
    po.max_frames = frames > 0 ? frames : 0;
    po.pipeline.segment = segment;
    po.pipeline.carve = carve;
    po.pipeline.guide = guide;
    po.hybrid = hybrid;
    tbb::global_control all_threads(tbb::global_control::max_allowed_parallelism,
                                    tbb::this_task_arena::max_concurrency());
    StatusOr<PoseRun> run = RunPoseScene(scene_path, shared, po);
    if (!run.ok()) return run.status().WithPrefix("pose");
    pj["score"] = run->score.ToJson();
    // The pipeline's segmentation quality figures (what a live session reports).
    auto stats = [](std::vector<double> v) {
      nlohmann::json j = {{"count", v.size()}, {"median", nullptr}, {"max", nullptr}};
      if (v.empty()) return j;
      std::sort(v.begin(), v.end());
      j["median"] = v[v.size() / 2];
      j["max"] = v.back();
      return j;
    };
    pj["quality"] = {{"predicted_empty_fraction", stats(run->predicted_empty)},
                     {"ambiguous_fraction", stats(run->ambiguous)},
                     {"segmentation_lost_events", run->segmentation_lost}};
    return pj;
  }

  nlohmann::json Timings() const {
    nlohmann::json timings;
    render_ms.WriteMs(timings, "studio_render_view");
    decode_ms.WriteMs(timings, "jpeg_decode_view");
    timings["jpeg_decode_frame_set_median_ms"] = decode_ms.Median() * views;
    seg_ms.WriteMs(timings, "segment_view");
    carve_ms.WriteMs(timings, "carve_frame");
    return timings;
  }

  void PrintSummary(const nlohmann::json& report, const std::string& report_path) const {
    const Camera& cam0 = studio.rig().cameras[0];
    const nlohmann::json& st = report["studio"];
    std::printf("scene %s: %zu people, %d views %dx%d, %d frames\n", scene.name.c_str(),
                scene.people.size(), views, cam0.width, cam0.height, n);
    std::printf("studio: %.0f views/s per core (median %.2f ms per view), %.0f voxels per person "
                "at %.0f mm\n",
                st["render_views_per_s_per_core"].get<double>(), render_ms.Median(),
                voxels_per_person.Median(), studio.volume().voxel_size * 1e3);
    std::printf("JPEG decode of one %d-view frame set: %.2f ms (the floor every frame pays)\n",
                views, decode_ms.Median() * views);
    const nlohmann::json& sj = report["segmentation"];
    std::printf("segmentation (%s): F1 min %.4f median %.4f, shadow pixels as background min %.4f; "
                "MOG2 F1 median %.4f; %.2f ms per view, %.1fx faster than MOG2\n",
                sj["method"].get<std::string>().c_str(), sj["f1_min"].get<double>(),
                sj["f1_median"].get<double>(), sj["shadow_as_background_fraction_min"].get<double>(),
                sj["mog2_f1_median"].get<double>(), sj["segment_view_median_ms"].get<double>(),
                sj["speedup_vs_mog2"].get<double>());
    const nlohmann::json& hj = report["hull"];
    std::printf("hull (from our masks, %d views): recall %.4f precision %.4f, %.0f voxels, carve %.2f "
                "ms per frame (table %.0f MB, built in %.0f ms)\n", views,
                hj["recall_fraction"].get<double>(), hj["precision_fraction"].get<double>(),
                hj["voxels_median"].get<double>(), hj["carve_frame_median_ms"].get<double>(),
                hj["table_memory_mb"].get<double>(), hj["table_build_ms"].get<double>());
    std::printf("hull (pipeline path, sparse segmentation): recall %.4f precision %.4f, segment + "
                "carve %.2f ms per frame set = %.2fx its JPEG decode\n",
                hj["sparse_recall_fraction"].get<double>(), hj["sparse_precision_fraction"].get<double>(),
                hj["sparse_segment_and_carve_frame_median_ms"].get<double>(),
                hj["sparse_segment_and_carve_frame_median_ms"].get<double>() /
                    (decode_ms.Median() * views));
    const nlohmann::json& lj = report["labeling"];
    std::printf("labeling: voxel accuracy %.4f (plain components %.4f), %lld contact frames: %s "
                "(plain %s), %d id switches, %d tracks, %d phantom; %.2f ms per frame = %.2fx plain "
                "components\n",
                lj["voxel_accuracy"].get<double>(), lj["plain_components_voxel_accuracy"].get<double>(),
                static_cast<long long>(lj["contact_frames"].get<int64_t>()),
                lj["contact_voxel_accuracy"].dump().c_str(),
                lj["plain_components_contact_voxel_accuracy"].dump().c_str(),
                lj["id_switches"].get<int>(), lj["tracks"].get<int>(), lj["phantom_tracks"].get<int>(),
                lj["label_frame_median_ms"].get<double>(), lj["label_to_plain_components_ratio"].get<double>());
    for (const char* stage : {"pose", "hybrid"}) {
      const nlohmann::json& pj = report[stage];
      if (pj.is_null()) {
        std::printf("%s: not built yet\n", stage);
        continue;
      }
      const nlohmann::json& sc = pj["score"];
      // A figure that is null (nothing scored) reads "none", never 0.
      const auto fig = [](const nlohmann::json& v, const char* format) {
        if (!v.is_number()) return std::string("none");
        char b[32];
        std::snprintf(b, sizeof b, format, v.get<double>());
        return std::string(b);
      };
      std::printf("%s: %lld of %lld person-frames found (%lld missing), MPJPE %s mm (codebook only %s), "
                  "wrists %s mm, PCK@100 %s, "
                  "largest joint jump %.3f m; per person median ms: feature %.2f, retrieval %.2f, "
                  "decoding %.2f, refinement %.2f\n",
                  stage, static_cast<long long>(sc["truth_poses"].get<int64_t>() - sc["missing_poses"].get<int64_t>()),
                  static_cast<long long>(sc["truth_poses"].get<int64_t>()),
                  static_cast<long long>(sc["missing_poses"].get<int64_t>()),
                  fig(sc["refined"]["mpjpe_mm"], "%.1f").c_str(), fig(sc["codebook_only"]["mpjpe_mm"], "%.1f").c_str(),
                  fig(sc["refined"]["wrist_mm"], "%.1f").c_str(), fig(sc["refined"]["pck100"], "%.3f").c_str(),
                  sc["max_joint_jump_m"].get<double>(), sc["median_ms"]["feature"].get<double>(),
                  sc["median_ms"]["retrieval"].get<double>(), sc["median_ms"]["decoding"].get<double>(),
                  sc["median_ms"]["refinement"].get<double>());
      const nlohmann::json& q = pj["quality"];
      std::printf("quality (the pipeline's own figures): predicted silhouette left empty median %s, max %s over "
                  "%lld view-frames with a tracked person; ambiguous pixels median %s; %d segmentation_lost "
                  "events\n",
                  fig(q["predicted_empty_fraction"]["median"], "%.3f").c_str(),
                  fig(q["predicted_empty_fraction"]["max"], "%.3f").c_str(),
                  static_cast<long long>(q["predicted_empty_fraction"]["count"].get<int64_t>()),
                  fig(q["ambiguous_fraction"]["median"], "%.4f").c_str(), q["segmentation_lost_events"].get<int>());
    }
    std::printf("report: %s\n", report_path.c_str());
  }

 private:
  Status View(int f, int v, const FrameTruth& truth, BitMask* mask, cv::Mat* decoded) {
    auto t0 = Clock::now();
    cv::Mat bgr, ids;
    t0 = Clock::now();
    studio.RenderView(truth, v, &bgr, &ids);
    render_ms.Add(MsSince(t0));
    fg_fraction.Add(static_cast<double>(cv::countNonZero(ids)) / ids.total());
    t0 = Clock::now();
    Status s = EncodeJpeg(bgr, scene.jpeg_quality, &jpg);
    encode_ms.Add(MsSince(t0));
    VOXCAP_RETURN_IF_ERROR(s);
    VOXCAP_ASSIGN_OR_RETURN(cv::Mat dec, DecodeJpeg(jpg.data(), jpg.size()));
    if (f < 10) kept_jpegs.push_back(jpg);
    *decoded = dec;
    // Segmentation against the truth mask; shadow pixels are those the
    // people darken by > 10 % outside every mask (rendered without them).
    FrameTruth empty = truth;
    empty.people.clear();
    empty.shadow.reset();
    cv::Mat empty_img;
    studio.RenderView(empty, v, &empty_img, nullptr);
    BitMask m_ours, m_mog;
    t0 = Clock::now();
    cv::Mat classes;
    if (!ours[v]->Segment(dec, &m_ours, pixel_classes ? &classes : nullptr).ok()) return InternalError("segment");
    seg_ms.Add(MsSince(t0));
    *mask = m_ours;
    t0 = Clock::now();
    if (!mog2[v]->Segment(dec, &m_mog, nullptr).ok()) return InternalError("segment");
    mog_ms.Add(MsSince(t0));
    // --dump-frame: the errors drawn over the decoded image.
    cv::Mat overlay = f == dump_frame ? dec.clone() : cv::Mat();
    for (int y = 0; y < ids.rows; ++y) {
      const uint8_t* idr = ids.ptr<uint8_t>(y);
      const uint8_t* a = bgr.ptr<uint8_t>(y);
      const uint8_t* b = empty_img.ptr<uint8_t>(y);
      for (int x = 0; x < ids.cols; ++x) {
        const bool tr = idr[x] != 0;
        const bool is_shadow = !tr && (b[3 * x] + b[3 * x + 1] + b[3 * x + 2]) > 60 &&
                               (a[3 * x] + a[3 * x + 1] + a[3 * x + 2]) <
                                   0.9 * (b[3 * x] + b[3 * x + 1] + b[3 * x + 2]);
        if (!overlay.empty()) {
          const bool got = m_ours.Get(x, y);
          if (tr != got) {  // BGR: missed person yellow, shadow kept magenta, other false red
            overlay.at<cv::Vec3b>(y, x) = tr ? cv::Vec3b(0, 255, 255)
                                             : (is_shadow ? cv::Vec3b(255, 0, 255) : cv::Vec3b(0, 0, 255));
          }
        }
        for (int which = 0; which < 2; ++which) {
          Counts& c = which ? seg_mog[v] : seg_ours[v];
          const bool got = which ? m_mog.Get(x, y) : m_ours.Get(x, y);
          c.tp += tr && got;
          c.fp += !tr && got;
          c.fn += tr && !got;
          c.shadow += is_shadow;
          c.shadow_bg += is_shadow && !got;
        }
        if (tr && !classes.empty()) ++seg_ours[v].person_as[classes.at<uint8_t>(y, x) & 3];
      }
    }
    if (!overlay.empty()) {
      const std::string out = dump_dir + "/" + scene.name + "_f" + std::to_string(f) + "_v" + std::to_string(v) + ".png";
      if (!cv::imwrite(out, overlay)) return InternalError("cannot write " + out);
    }
    // Joints that land in the image and on their own person's silhouette.
    const Camera& cam = studio.rig().cameras[v];
    for (const PersonTruth& p : truth.people) {
      for (int j = 0; j < kNumJoints; ++j) {
        Eigen::Vector2d px;
        if (!cam.Project(p.points[j], &px) || !cam.InImage(px)) continue;
        ++projected_joints;
        visible_joints += ids.at<uint8_t>(static_cast<int>(std::lround(px.y())),
                                          static_cast<int>(std::lround(px.x()))) == p.id;
      }
    }
    return OkStatus();
  }

  Status CarveAndLabel(int f, const VoxelTruth& vox, const std::vector<BitMask>& frame_masks,
                       const std::vector<cv::Mat>& decoded) {
    auto t0 = Clock::now();
    // The hull from our own masks against the truth voxels.
    Hull hull;
    t0 = Clock::now();
    if (!carver.Carve(frame_masks, &hull).ok()) return InternalError("carve/label");
    carve_ms.Add(MsSince(t0));
    hull_voxels.Add(static_cast<double>(hull.voxels.size()));
    hull_total += static_cast<int64_t>(hull.voxels.size());
    // The pipeline's path: sparse segmentation, carving (guided when on),
    // labeling.
    std::vector<BitMask> sparse_masks, undecided;
    std::vector<double> ambiguous;
    FrameOutput out;
    t0 = Clock::now();
    VOXCAP_RETURN_IF_ERROR(pipe->Segment(decoded, &sparse_masks, nullptr, &ambiguous, &undecided));
    VOXCAP_RETURN_IF_ERROR(pipe->CarveAndLabel(sparse_masks, f, static_cast<int64_t>(f * 1e6 / scene.fps), &out,
                                               &ambiguous, &undecided));
    sparse_ms.Add(MsSince(t0) - out.timings.label_ms);
    const Hull& sparse_hull = out.hull;
    sparse_total += static_cast<int64_t>(sparse_hull.voxels.size());
    guided_total += out.guided_voxels;
    abstained_total += out.abstained_voxels;
    {
      const LabeledFrame& labeled = out.labels;
      label_ms.Add(out.timings.label_ms);
      Components cc;
      t0 = Clock::now();
      ConnectedComponents6(studio.volume(), sparse_hull.voxels, nullptr, &cc);
      cc_ms.Add(MsSince(t0));
      label_voxels.Add(static_cast<double>(sparse_hull.voxels.size()));
      label_scorer.AddFrame(sparse_hull, vox, labeled.voxel_track);
      for (const LabelEvent& e : labeled.events) ++label_events[e.kind];
    }
    for (const auto& list : vox.per_person) {
      for (uint32_t idx : list) sparse_kept += sparse_hull.Get(idx);
    }
    // Why the pipeline's hull missed a true voxel: how many of the cameras
    // that see it read background there (as the carver reads the masks).
    {
      std::vector<BitMask> read(sparse_masks.size());
      for (size_t c = 0; c < read.size(); ++c) {
        if (carve.dilate_masks) Dilate3x3(sparse_masks[c], &read[c]);
        else read[c] = sparse_masks[c];
      }
      for (const auto& list : vox.per_person) {
        for (uint32_t idx : list) {
          if (sparse_hull.Get(idx)) continue;
          const Eigen::Vector3i p = studio.volume().Coord(idx);
          const size_t slot = table.Slot(p.x(), p.y(), p.z());
          int against = 0;
          for (int c = 0; c < table.num_cameras(); ++c) {
            const uint32_t en = table.entries(c)[slot];
            if (en != ProjectionTable::kOutside) against += !((read[c].Row(0)[en >> 6] >> (en & 63)) & 1);
          }
          ++missed_by_votes[std::min<int>(against, static_cast<int>(missed_by_votes.size()) - 1)];

        }
      }
    }
    for (const auto& list : vox.per_person) {
      for (uint32_t idx : list) hull_kept += hull.Get(idx);
      hull_truth += static_cast<int64_t>(list.size());
    }
    return OkStatus();
  }

 public:
  const SceneSpec& scene;
  const Studio& studio;
  const int n, views;
  ProjectionTable table;
  const CarveOptions carve;  // the pipeline's too
  const Carver carver;
  const LabelOptions label_options;
  VolumeLabeler labeler;
  LabelScorer label_scorer;
  std::vector<std::unique_ptr<Segmenter>> ours, mog2;
  std::vector<std::vector<cv::Mat>> backgrounds;  // until the pipeline has them
  std::unique_ptr<CapturePipeline> pipe;          // the pipeline's path, no skeletons
  GuideOptions guide;                             // --guide (the pipeline's default: off)
  std::vector<Counts> seg_ours, seg_mog;
  bool pixel_classes = false;  // --pixel-classes
  SegmentOptions segment;      // ours (the pipeline's too); MOG2 keeps the defaults
  int dump_frame = -1;         // --dump-frame: this frame's segmentation errors as images
  std::string dump_dir;
  Samples seg_ms, mog_ms, carve_ms, hull_voxels, sparse_ms, label_ms, cc_ms, label_voxels;
  Samples render_ms, truth_ms, voxel_ms, encode_ms, decode_ms, fg_fraction, voxels_per_person;
  std::vector<std::vector<uint8_t>> kept_jpegs;  // decode is timed on its own, after the loop
  std::vector<uint8_t> jpg;
  int64_t hull_kept = 0, hull_truth = 0, hull_total = 0, sparse_kept = 0, sparse_total = 0, guided_total = 0,
          abstained_total = 0;
  std::array<int64_t, 5> missed_by_votes{};  // pipeline hull's missed true voxels, by background votes
  int64_t visible_joints = 0, projected_joints = 0;
  int label_events[5] = {0, 0, 0, 0, 0};
};

int Fail(const Status& s) {
  std::fprintf(stderr, "voxcap-eval: %s\n", s.ToString().c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"voxcap-eval: accuracy and timing of every pipeline stage on a studio scene"};
  std::string scene_path, report_path;
  int frames = -1;
  bool print_json = false;
  app.add_flag("--json", print_json, "also print the report on stdout");
  app.add_option("--scene", scene_path, "scene file (YAML)")->required();
  app.add_option("--report", report_path, "JSON report to write")->required();
  app.add_option("--frames", frames, "evaluate only the first N frames");
  // The default codebook sits next to the build's bench/ folder.
  std::string codebook_path =
      (std::filesystem::path(argv[0]).parent_path() / ".." / "codebook" / "default.vxcb").string();
  app.add_option("--codebook", codebook_path, "pose codebook (default: the build's default codebook)");
  bool pixel_classes = false;
  app.add_flag("--pixel-classes", pixel_classes,
               "also report the class each true person pixel was given (background, shadow, highlight, "
               "foreground); the segmentation timings are then not representative");
  int dump_frame = -1;
  std::string dump_dir = ".";
  app.add_option("--dump-frame", dump_frame,
                 "write this frame's segmentation errors over each view's image, as DIR/<scene>_f<F>_v<V>.png "
                 "(missed person yellow, shadow kept as foreground magenta, other false foreground red)");
  app.add_option("--dump-dir", dump_dir, "folder for --dump-frame (default: the current one)");
  int carve_votes = 0;
  app.add_option("--carve-votes", carve_votes,
                 "carve with k-of-n: a voxel survives this many cameras that call it background "
                 "(CarveOptions::max_background_votes, default 0)");
  bool texture_cue = false;
  app.add_flag("--texture-cue", texture_cue,
               "segment with the texture cue on (SegmentOptions::texture_cue, docs/segmentation.md)");
  std::string guide = "off";
  bool abstain = false;
  app.add_flag("--abstain", abstain,
               "carve with cross-view abstention (CarveOptions::abstain, docs/carving.md; off by default)");
  app.add_option("--guide", guide,
                 "guided carving (docs/carving.md): off (the default, colour alone), all (tracked people and "
                 "the voxels of nobody yet as the prior), tracked (tracked people only)")
      ->check(CLI::IsMember({"all", "tracked", "off"}));
  CLI11_PARSE(app, argc, argv);
  // Per-core figures: MOG2 (OpenCV) and the carver (oneTBB) would otherwise use every core.
  cv::setNumThreads(1);
  tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);

  StatusOr<SceneSpec> scene = LoadScene(scene_path);
  if (!scene.ok()) return Fail(scene.status());
  const auto setup0 = Clock::now();
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  const double setup_ms = MsSince(setup0);
  if (!studio.ok()) return Fail(studio.status());
  const int n = frames >= 0 ? std::min(frames, (*studio)->num_frames()) : (*studio)->num_frames();
  StatusOr<ProjectionTable> table = ProjectionTable::Build((*studio)->rig(), (*studio)->volume());
  if (!table.ok()) return Fail(table.status());
  CarveOptions carve;
  carve.max_background_votes = carve_votes;
  carve.abstain.enabled = abstain;
  if (Status s = carve.Check(); !s.ok()) return Fail(s.WithPrefix("--carve-votes"));
  Evaluation e(*scene, **studio, n, std::move(*table), carve);
  e.pixel_classes = pixel_classes;
  e.segment.texture_cue = texture_cue;
  e.guide.enabled = guide != "off";
  e.guide.untracked_prior = guide == "all";
  e.dump_frame = dump_frame;
  e.dump_dir = dump_dir;
  if (Status s = e.BuildModels(); !s.ok()) return Fail(s);
  ProgressBar bar("evaluating", n);
  for (int f = 0; f < n; ++f) {
    if (Status s = e.Frame(f); !s.ok()) return Fail(s.WithPrefix("frame " + std::to_string(f)));
    bar.Update(f + 1);
  }
  if (Status s = e.DecodeFloor(); !s.ok()) return Fail(s);

  const Camera& cam0 = e.studio.rig().cameras[0];
  nlohmann::json report;
  report["voxcap_eval_version"] = 1;
  report["scene"] = {{"name", scene->name},
                     {"file", scene_path},
                     {"views", e.views},
                     {"frames", n},
                     {"people", scene->people.size()},
                     {"image_width_px", cam0.width},
                     {"image_height_px", cam0.height},
                     {"voxel_size_m", e.studio.volume().voxel_size},
                     {"volume_voxels", e.studio.volume().NumVoxels()}};
  report["studio"] = e.StudioReport(setup_ms);
  report["segmentation"] = e.SegmentationReport();
  report["hull"] = e.HullReport();
  report["labeling"] = e.LabelingReport();
  StatusOr<nlohmann::json> pose = e.PoseReport(scene_path, codebook_path, frames);
  if (!pose.ok()) return Fail(pose.status());
  report["pose"] = *pose;
  // The hybrid mode: the same with the studio detector's detections beside the images.
  StatusOr<nlohmann::json> hybrid = e.PoseReport(scene_path, codebook_path, frames, true);
  if (!hybrid.ok()) return Fail(hybrid.status().WithPrefix("hybrid"));
  report["hybrid"] = *hybrid;
  // The keypoint path on the same scene and rig, from the studio detector's
  // keypoints with its default faults (docs/keypoints.md).
  KeypointRunOptions ko;
  ko.max_frames = n;
  StatusOr<KeypointRun> keypoints = RunKeypointScene(scene_path, ko);
  if (!keypoints.ok()) return Fail(keypoints.status().WithPrefix("keypoints"));
  report["keypoints"] = keypoints->ToJson();
  report["timings"] = e.Timings();

  std::ofstream out(report_path);
  if (!out) {
    std::fprintf(stderr, "voxcap-eval: cannot write %s\n", report_path.c_str());
    return 1;
  }
  out << report.dump(2) << "\n";
  if (print_json) {
    std::printf("%s\n", report.dump(2).c_str());
    return 0;
  }
  e.PrintSummary(report, report_path);
  return 0;
}
