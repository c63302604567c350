// keypoint_eval: the keypoint path on studio scenes with the synthetic
// detector's faults (docs/keypoints.md, "Evaluation"): per scene and rig
// size, skeleton errors, assembly, identities; a Markdown line per run and
// a JSON report.
//
//   build/bench/keypoint_eval --scene tests/data/scenes/label_cross_two.yaml --cameras 3,8 --json out.json
#include <cstdio>
#include <fstream>
#include <sstream>

#include <CLI/CLI.hpp>

#include "bench/keypoint_score.h"

using namespace voxcap;

int main(int argc, char** argv) {
  CLI::App app{"The keypoint path on studio scenes, scored against the truth"};
  std::vector<std::string> scenes;
  std::string cameras_list = "0", json_path, faults_name = "default";
  int frames = 0;
  uint64_t seed = 1;
  bool trace = false, no_filter = false;
  double accel = JointFilterOptions{}.accel_sigma, meas = JointFilterOptions{}.measurement_sigma_m;
  app.add_flag("--no-filter", no_filter, "without the joints' Kalman filter (JointFilterOptions::enabled)");
  app.add_option("--filter-accel", accel, "the joint filter's acceleration noise, m/s^2");
  app.add_option("--filter-measurement", meas, "the joint filter's measurement noise for two views, m");
  app.add_option("--scene", scenes, "scene files (YAML), one or more")->required();
  app.add_option("--cameras", cameras_list, "comma-separated ring sizes to run (0: the scene's rig)");
  app.add_option("--faults", faults_name, "detector faults: default (docs/keypoints.md) or none")
      ->check(CLI::IsMember({"default", "none"}));
  app.add_option("--seed", seed, "the detector's fault seed");
  app.add_option("--frames", frames, "only the first N frames");
  app.add_option("--json", json_path, "write the report here");
  app.add_flag("--trace", trace, "print every scored pose");
  CLI11_PARSE(app, argc, argv);
  std::vector<int> cameras;
  std::stringstream ss(cameras_list);
  for (std::string item; std::getline(ss, item, ',');) {
    try {
      cameras.push_back(std::stoi(item));
    } catch (...) {
      std::fprintf(stderr, "keypoint_eval: --cameras: %s is not a number\n", item.c_str());
      return 2;
    }
    if (cameras.back() < 0 || cameras.back() > kMaxKeypointViews) {
      std::fprintf(stderr, "keypoint_eval: --cameras: %d is not 0..%d\n", cameras.back(), kMaxKeypointViews);
      return 2;
    }
  }
  nlohmann::json report = nlohmann::json::array();
  std::printf("| scene | views | MPJPE mm | median | wrists | PCK100 | poses | assembled | contact frames, right | id switches | unplaced joints | ms median |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const std::string& scene : scenes)
    for (int c : cameras) {
      KeypointRunOptions o;
      o.cameras = c;
      o.faults = faults_name == "none" ? DetectorFaults::None() : DetectorFaults{};
      o.faults.seed = seed;
      o.max_frames = frames;
      o.trace = trace;
      o.pipeline.keypoints.filter.enabled = !no_filter;
      o.pipeline.keypoints.filter.accel_sigma = accel;
      o.pipeline.keypoints.filter.measurement_sigma_m = meas;
      StatusOr<KeypointRun> run = RunKeypointScene(scene, o);
      if (!run.ok()) {
        std::fprintf(stderr, "keypoint_eval: %s: %s\n", scene.c_str(), run.status().message().c_str());
        return 1;
      }
      nlohmann::json j = run->ToJson();
      j["scene"] = scene;
      j["faults"] = faults_name;
      j["seed"] = seed;
      report.push_back(j);
      auto f = [](const nlohmann::json& v, const char* fmt) {
        if (v.is_null()) return std::string("null");
        char b[32];
        std::snprintf(b, sizeof b, fmt, v.get<double>());
        return std::string(b);
      };
      const nlohmann::json& r = j["skeletons"]["refined"];
      std::printf("| %s | %d | %s | %s | %s | %s | %s | %s | %lld, %s | %d | %s | %s |\n", scene.c_str(), run->views,
                  f(r["mpjpe_mm"], "%.1f").c_str(), f(r["median_mm"], "%.1f").c_str(), f(r["wrist_mm"], "%.1f").c_str(),
                  f(r["pck100"], "%.3f").c_str(), f(j["skeletons"]["poses_fraction"], "%.3f").c_str(),
                  f(j["assembly"]["assembled_right"], "%.3f").c_str(), static_cast<long long>(run->contact_frames),
                  f(j["assembly"]["contact_assembled_right"], "%.3f").c_str(), run->id_switches,
                  f(j["unplaced_joint_share"], "%.3f").c_str(), f(j["keypoints_frame_median_ms"], "%.2f").c_str());
    }
  if (!json_path.empty()) {
    std::ofstream out(json_path);
    if (!(out << report.dump(2) << "\n")) {
      std::fprintf(stderr, "keypoint_eval: cannot write %s\n", json_path.c_str());
      return 1;
    }
  }
  return 0;
}
