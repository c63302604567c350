// pose_eval: skeleton accuracy of studio scenes through the whole pipeline
// (docs/pose.md). Prints one JSON object per scene.
//
//   build/bench/pose_eval --codebook cb.vxcb --cameras 8 tests/data/scenes/pose_walk.yaml
//   build/bench/pose_eval --codebook cb.vxcb --record walk.vxpr scene.yaml  # and keep the pose input
//   build/bench/pose_eval --codebook cb.vxcb --replay walk.vxpr             # the pose stage alone on it
#include <cstdio>
#include <memory>

#include <CLI/CLI.hpp>

#include "bench/pose_score.h"

using namespace voxcap;

int main(int argc, char** argv) {
  CLI::App app{"pose_eval: skeleton accuracy on studio scenes"};
  std::vector<std::string> scenes;
  std::string codebook_path;
  PoseRunOptions o;
  o.dump_dir = ".";
  double voxel_mm = 30;
  bool no_refine = false;
  bool replay = false;
  app.add_option("scenes", scenes, "scene files (with --replay: recordings)")->required();
  app.add_option("--record", o.record_path, "write the pose stage's input of the (one) scene here");
  app.add_flag("--replay", replay, "the arguments are recordings (--record): run the pose stage alone");
  app.add_option("--codebook", codebook_path, "codebook file")->required();
  app.add_option("--cameras", o.cameras, "ring of this many cameras (0: the scene's)");
  app.add_option("--voxel-mm", voxel_mm, "voxel size (0: the scene's)")->capture_default_str();
  app.add_option("--frames", o.max_frames, "first frames only (0: all)");
  app.add_option("--lag", o.pipeline.pose.decode.lag, "decoder lag (frames)")->capture_default_str();
  app.add_option("--k", o.pipeline.pose.query.k, "candidates per frame")->capture_default_str();
  app.add_option("--ann-k", o.pipeline.pose.query.ann_k, "neighbours from the index")->capture_default_str();
  app.add_option("--emission", o.pipeline.pose.decode.emission_scale, "emission scale")->capture_default_str();
  app.add_option("--jump", o.pipeline.pose.decode.jump_penalty, "jump penalty")->capture_default_str();
  app.add_flag("--no-refine", no_refine, "codebook pose only");
  app.add_option("--same-basin-voxels", o.pipeline.pose.refine.same_basin_voxels,
                 "skip the second fit when the first ends this close to the prediction")
      ->capture_default_str();
  app.add_option("--disagreement-m", o.pipeline.pose.refine.disagreement_scale_m,
                 "confidence scale of the two fits' disagreement (0: off)")
      ->capture_default_str();
  app.add_option("--track-hypothesis", o.pipeline.pose.refine.track_hypothesis,
                 "start the fit from the previous pose when it explains the voxels better (0/1)")
      ->capture_default_str();
  app.add_option("--max-joint-speed", o.pipeline.pose.max_joint_speed_m_s,
                 "reported joints move at most this fast, m/s (0: no limit)")
      ->capture_default_str();
  app.add_option("--head-area", o.pipeline.pose.head_area_m2,
                 "a frame's height is the head's, where a slice has a blob this large, m^2 (0: the hull's top)")
      ->capture_default_str();
  app.add_option("--hold-unconfident", o.pipeline.pose.hold_unconfident,
                 "report each joint its confidence's share of the way to the fit (0/1)")
      ->capture_default_str();
  app.add_option("--body-frames", o.pipeline.pose.body_frames,
                 "confident frames whose body fits make the person's bones (0: the codebook's proportions)")
      ->capture_default_str();
  app.add_option("--body-height", o.pipeline.pose.body_height,
                 "the standing height from the fitted bones once known (0/1)")
      ->capture_default_str();
  app.add_option("--silhouette-weight", o.pipeline.pose.refine.silhouette_weight,
                 "weight of each silhouette ray in the fit (0: off; replays of VPR1 recordings have no cameras)")
      ->capture_default_str();
  app.add_option("--prior-weight", o.pipeline.pose.refine.prior_weight,
                 "weight of the pull to each fit's start")
      ->capture_default_str();
  app.add_option("--coverage-weight", o.pipeline.pose.refine.coverage_weight,
                 "weight of each surface voxel's coverage in the fit")
      ->capture_default_str();
  app.add_option("--silhouette-rays", o.pipeline.pose.refine.silhouette_rays, "silhouette rays per view")
      ->capture_default_str();
  app.add_option("--silhouette-slack", o.pipeline.pose.refine.silhouette_slack_voxels,
                 "a ray this many voxels beyond the body still counts as covered")
      ->capture_default_str();
  app.add_flag("--hybrid", o.hybrid,
               "the studio detector's 2D detections beside the images join the fits (replays: VPR3 recordings)");
  app.add_option("--keypoint-weight", o.pipeline.pose.refine.keypoint_weight,
                 "hybrid mode: weight of each keypoint ray in the fit")
      ->capture_default_str();
  app.add_option("--keypoint-scale", o.pipeline.pose.refine.keypoint_scale_m,
                 "hybrid mode: a ray's distance (m) beyond which the Huber loss grows linearly")
      ->capture_default_str();
  app.add_option("--detector-seed", o.faults.seed, "hybrid mode: the studio detector's fault seed")
      ->capture_default_str();
  app.add_flag("--trace", o.trace, "print every pose's error");
  app.add_option("--max-voxels", o.pipeline.pose.refine.max_voxels, "surface voxels in the fit")->capture_default_str();
  app.add_option("--iterations", o.pipeline.pose.refine.iterations, "LM iterations per round")->capture_default_str();
  app.add_option("--rounds", o.pipeline.pose.refine.icp_rounds, "ICP rounds")->capture_default_str();
  app.add_option("--recombine", o.pipeline.pose.recombine_candidates, "decoder states for limb recombination")->capture_default_str();
  app.add_option("--dump-frames", o.dump_frames, "write view 0 of these frames with skeletons drawn");
  app.add_option("--dump-dir", o.dump_dir, "where --dump-frames go")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (!o.record_path.empty() && (scenes.size() != 1 || replay)) {
    std::fprintf(stderr, "pose_eval: --record takes one scene, and not with --replay\n");
    return 2;
  }
  o.voxel_size_m = voxel_mm * 1e-3;
  o.pipeline.pose.refine_enabled = !no_refine;
  StatusOr<std::unique_ptr<Codebook>> cb = Codebook::Load(codebook_path);
  if (!cb.ok()) {
    std::fprintf(stderr, "pose_eval: %s\n", cb.status().ToString().c_str());
    return 1;
  }
  std::shared_ptr<const Codebook> shared(std::move(*cb));
  for (const std::string& s : scenes) {
    StatusOr<PoseRun> run = replay ? ReplayPoseScene(s, shared, o) : RunPoseScene(s, shared, o);
    if (!run.ok()) {
      std::fprintf(stderr, "pose_eval: %s: %s\n", s.c_str(), run.status().ToString().c_str());
      return 1;
    }
    nlohmann::json j = run->score.ToJson();
    j["scene"] = s;
    j["people"] = run->people;
    j["frames"] = run->frames;
    j["seconds"] = run->seconds;
    std::printf("%s\n", j.dump().c_str());
  }
  return 0;
}
