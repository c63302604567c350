// The whole pipeline for one capture session (DESIGN.md data flow): per frame
// set, segmentation + carving of all views, person labeling with identities,
// then every person's skeleton. Stages run one after another here; the
// server overlaps them across frames (three stages, oneTBB).
//
//   auto p = CapturePipeline::Create(rig, {}, codebook);
//   (*p)->SetBackground(empty_frames_per_view);
//   FrameOutput out;
//   (*p)->Process(images, frame, timestamp_us, &out);
#pragma once

#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/carve/carver.h"
#include "pipeline/geometry/rig.h"
#include "pipeline/label/labeler.h"
#include "pipeline/pose/codebook.h"
#include "pipeline/pose/estimator.h"
#include "pipeline/segment/segmenter.h"

namespace voxcap {

struct PipelineOptions {
  SegmentOptions segment;
  CarveOptions carve;
  LabelOptions label;
  PoseOptions pose;
};

struct StageTimings {
  double segment_carve_ms = 0, label_ms = 0, pose_ms = 0;
};

struct FrameOutput {
  int64_t frame = 0;
  int64_t timestamp_us = 0;
  Hull hull;
  LabeledFrame labels;
  std::vector<PersonPose> poses;  // poses that became final with this frame
  StageTimings timings;
};

class CapturePipeline {
 public:
  // `codebook` may be null: no skeletons, the rest runs. The rig must carry
  // a volume.
  static StatusOr<std::unique_ptr<CapturePipeline>> Create(
      const Rig& rig, const PipelineOptions& options, std::shared_ptr<const Codebook> codebook);
  ~CapturePipeline();

  // Frames of the empty room, per view (each view's list at least 1 long).
  Status SetBackground(const std::vector<std::vector<cv::Mat>>& frames_per_view);
  // One synchronised frame set (BGR, one per camera, in rig order).
  Status Process(const std::vector<cv::Mat>& images, int64_t frame, int64_t timestamp_us,
                 FrameOutput* out);

  const Rig& rig() const { return rig_; }
  const Volume& volume() const { return *rig_.volume; }
  const ProjectionTable& table() const { return *table_; }
  const VolumeLabeler& labeler() const { return *labeler_; }

 private:
  CapturePipeline() = default;
  Rig rig_;
  PipelineOptions options_;
  std::shared_ptr<const Codebook> codebook_;
  std::unique_ptr<ProjectionTable> table_;
  std::unique_ptr<Carver> carver_;
  std::vector<std::unique_ptr<ColourDistortionSegmenter>> segmenters_;
  std::unique_ptr<VolumeLabeler> labeler_;
  std::unique_ptr<PoseEstimator> poses_;
};

}  // namespace voxcap
