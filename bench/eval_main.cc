// voxcap-eval: renders a studio scene, runs every pipeline stage that exists on
// it, and writes a JSON report of accuracy against ground truth and per-stage
// timings (docs/evaluation.md). Stages not built yet appear as null.
//
//   voxcap-eval --scene scenes/two_people.yaml --report out/report.json
#include <chrono>
#include <cstdio>
#include <fstream>

#include <CLI/CLI.hpp>

#include "bench/eval_report.h"
#include "sim/jpeg.h"
#include "sim/progress.h"
#include "sim/scene.h"
#include "sim/studio.h"

using namespace voxcap;
using Clock = std::chrono::steady_clock;

namespace {

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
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
  CLI11_PARSE(app, argc, argv);

  StatusOr<SceneSpec> scene = LoadScene(scene_path);
  if (!scene.ok()) {
    std::fprintf(stderr, "voxcap-eval: %s\n", scene.status().ToString().c_str());
    return 2;
  }
  const auto setup0 = Clock::now();
  StatusOr<std::unique_ptr<Studio>> studio_or = Studio::Create(*scene);
  const double setup_ms = MsSince(setup0);
  if (!studio_or.ok()) {
    std::fprintf(stderr, "voxcap-eval: %s\n", studio_or.status().ToString().c_str());
    return 2;
  }
  const Studio& studio = **studio_or;
  const int n = frames >= 0 ? std::min(frames, studio.num_frames()) : studio.num_frames();
  const int views = studio.num_views();

  // Everything runs on this one thread, so the timings are per-core figures.
  Samples render_ms, truth_ms, voxel_ms, encode_ms, decode_ms, fg_fraction, voxels_per_person;
  int64_t visible_joints = 0, projected_joints = 0;
  ProgressBar bar("evaluating", n);
  std::vector<uint8_t> jpg;
  for (int f = 0; f < n; ++f) {
    auto t0 = Clock::now();
    const FrameTruth truth = studio.Truth(f);
    truth_ms.Add(MsSince(t0));
    t0 = Clock::now();
    const VoxelTruth vox = studio.Voxels(truth);
    voxel_ms.Add(MsSince(t0));
    for (const auto& list : vox.per_person) voxels_per_person.Add(static_cast<double>(list.size()));
    for (int v = 0; v < views; ++v) {
      cv::Mat bgr, ids;
      t0 = Clock::now();
      studio.RenderView(truth, v, &bgr, &ids);
      render_ms.Add(MsSince(t0));
      fg_fraction.Add(static_cast<double>(cv::countNonZero(ids)) / ids.total());
      t0 = Clock::now();
      Status s = EncodeJpeg(bgr, scene->jpeg_quality, &jpg);
      encode_ms.Add(MsSince(t0));
      if (!s.ok()) {
        std::fprintf(stderr, "voxcap-eval: %s\n", s.ToString().c_str());
        return 1;
      }
      t0 = Clock::now();
      StatusOr<cv::Mat> dec = DecodeJpeg(jpg.data(), jpg.size());
      decode_ms.Add(MsSince(t0));
      if (!dec.ok()) return 1;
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
    }
    bar.Update(f + 1);
  }

  const Camera& cam0 = studio.rig().cameras[0];
  nlohmann::json report;
  report["voxcap_eval_version"] = 1;
  report["scene"] = {{"name", scene->name},
                     {"file", scene_path},
                     {"views", views},
                     {"frames", n},
                     {"people", scene->people.size()},
                     {"image_width_px", cam0.width},
                     {"image_height_px", cam0.height},
                     {"voxel_size_m", studio.volume().voxel_size},
                     {"volume_voxels", studio.volume().NumVoxels()}};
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
  report["studio"] = st;
  // Stages land with their issues; until then they are reported as not measured.
  report["segmentation"] = nullptr;
  report["hull"] = nullptr;
  report["labeling"] = nullptr;
  report["pose"] = nullptr;
  nlohmann::json timings;
  render_ms.WriteMs(timings, "studio_render_view");
  decode_ms.WriteMs(timings, "jpeg_decode_view");
  timings["jpeg_decode_frame_set_median_ms"] = decode_ms.Median() * views;
  report["timings"] = timings;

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
  std::printf("scene %s: %zu people, %d views %dx%d, %d frames\n", scene->name.c_str(),
              scene->people.size(), views, cam0.width, cam0.height, n);
  std::printf("studio: %.0f views/s per core (median %.2f ms per view), %.0f voxels per person "
              "at %.0f mm\n",
              st["render_views_per_s_per_core"].get<double>(), render_ms.Median(),
              voxels_per_person.Median(), studio.volume().voxel_size * 1e3);
  std::printf("JPEG decode of one %d-view frame set: %.2f ms (the floor every frame pays)\n",
              views, decode_ms.Median() * views);
  for (const char* stage : {"segmentation", "hull", "labeling", "pose"}) {
    std::printf("%s: %s\n", stage, report[stage].is_null() ? "not built yet" : report[stage].dump().c_str());
  }
  std::printf("report: %s\n", report_path.c_str());
  return 0;
}
