// The keypoint path on a studio scene (issue 16): the studio's synthetic
// detector (sim/detector.h) gives every frame's 2D detections, with its
// faults; CapturePipeline::ProcessKeypoints turns them into people, tracks
// and skeletons; everything is scored against the truth. Nothing is
// rendered, so a scene takes a second, not minutes.
//
// Skeletons are scored by PoseScorer (the voxcap joints, as the voxel path
// is; a joint the path could not place counts with its fallback position,
// never as 0 mm, and the share of such joints is reported; a true person
// with no pose, inside the volume or not, is a miss, as for the voxel
// path). Assembly: a frame is assembled right when every true person
// inside the capture volume's floor that two views or more detected is
// found exactly once, by a person holding only that person's
// detections (a merged detection counts as its front person's), and nobody
// else is found; contact frames are those with two true people whose limb
// capsules touch. Identities: each true person's track id over the frames,
// a change between two ids is a switch.
//
//   StatusOr<KeypointRun> run = RunKeypointScene("tests/data/scenes/label_cross_two.yaml", {});
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "bench/eval_report.h"
#include "bench/pose_score.h"
#include "pipeline/pipeline.h"
#include "sim/detector.h"

namespace voxcap {

struct KeypointRunOptions {
  int cameras = 0;  // 0: the scene's rig; else a ring of this many (the scene's ring spec)
  DetectorFaults faults;
  PipelineOptions pipeline;
  int max_frames = 0;  // 0: all
  bool trace = false;
};

struct KeypointRun {
  PoseScore score;
  int people = 0;
  int views = 0;
  int64_t frames = 0;
  int64_t assembly_frames = 0, assembled_frames = 0;  // frames with someone to find; of them, right
  int64_t contact_frames = 0, contact_assembled = 0;
  int id_switches = 0;
  int tracks = 0;          // ids given
  int phantom_tracks = 0;  // ids that never followed a true person
  double unplaced_joint_share = 0;  // of the scored poses' joints, placed with confidence 0
  // Faults the detector made, over the run.
  int64_t merged = 0, swapped = 0, false_people = 0, hidden = 0, keypoints = 0;
  Samples ms;  // ProcessKeypoints per frame
  nlohmann::json ToJson() const;
};

StatusOr<KeypointRun> RunKeypointScene(const std::string& scene_path, const KeypointRunOptions& options);

}  // namespace voxcap
