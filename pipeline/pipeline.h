// The whole pipeline for one capture session (docs/architecture.md): per frame
// set, segmentation of all views, carving + person labeling with identities,
// then every person's skeleton. Process() runs the stages one after another;
// the server calls the three stage functions itself, overlapping them across
// frames (frame t in stage 3 while t+1 is carved and t+2 segmented).
//
//   auto p = CapturePipeline::Create(rig, {}, codebook);
//   (*p)->SetBackground(empty_frames_per_view);
//   FrameOutput out;
//   (*p)->Process(images, frame, timestamp_us, &out);
#pragma once

#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/carve/carver.h"
#include "pipeline/geometry/rig.h"
#include "pipeline/keypoints/assemble.h"
#include "pipeline/keypoints/associate.h"
#include "pipeline/keypoints/smooth.h"
#include "pipeline/keypoints/track.h"
#include "pipeline/label/labeler.h"
#include "pipeline/pose/codebook.h"
#include "pipeline/pose/estimator.h"
#include "pipeline/segment/segmenter.h"

namespace voxcap {

// Guided carving (papers/002's guided segmentation, in the volume): the
// people of the previous frame, moved by their floor velocity, are this
// frame's prior. Within `margin_voxels` of it, a voxel the carving lost is
// kept when every camera that sees it says foreground or "undecided" (a
// shadow- or highlight-like pixel: the background's chroma, darker or
// brighter, which colour alone cannot tell from a white shirt in front of
// a pale wall) and at least `min_foreground_share` of them say foreground.
// A pixel that matches the background is never overruled, so a prior with
// nobody under it adds nothing; the share keeps the phantom volume around
// a person small, and near the floor the prior does not grow, so it does
// not creep over a soft shadow (undecided in every view) (docs/carving.md).
struct GuideOptions {
  bool enabled = false;  // off by default: docs/segmentation.md has what it costs
  int margin_voxels = 1;
  float min_foreground_share = 0.75f;  // of the cameras that see a guided voxel
  // And at least this many say foreground: the cameras left must pin the
  // voxel down as a good rig would. With 4 cameras, one abstaining leaves a
  // hull of three, too fat: on the real 4-camera recording guidance made
  // a knee jump 0.40 m between frames (0.26 m without), and on the plate
  // room it cost 4-8 mm MPJPE on whole bodies. So it needs 5+ cameras; a
  // rig with fewer runs without it (exactly as with `enabled` false).
  int min_foreground_views = 5;
  // Below this height (m, world z) the prior only keeps the voxels it
  // holds and does not grow by the margin: a person's soft shadow on the
  // floor is undecided in every view.
  double floor_band_m = 0.15;
  // The previous frame's voxels that belong to nobody yet (a person not yet
  // confirmed, or too little of one to be a person) are part of the prior
  // too, where they were: so a person the colour model half loses from the
  // first frame can still be found.
  bool untracked_prior = true;
  Status Check() const;
};

// The keypoint path (docs/keypoints.md): 2D detections in, people out.
struct KeypointOptions {
  AssociationOptions association;
  AssemblyOptions assembly;
  JointFilterOptions filter;
  KeypointTrackOptions track;
  Status Check() const;
};

struct PipelineOptions {
  SegmentOptions segment;
  CarveOptions carve;
  LabelOptions label;
  PoseOptions pose;
  GuideOptions guide;
  KeypointOptions keypoints;
};

struct StageTimings {
  double segment_ms = 0;  // all views, in parallel (0 when the client sent masks)
  double carve_ms = 0, label_ms = 0, pose_ms = 0;
  double keypoints_ms = 0;  // the keypoint path: association, triangulation, assembly, tracks
};

// How well one view's segmentation went (docs/segmentation.md, "Saying
// when it fails"). NaN where a figure does not apply.
struct ViewQuality {
  double foreground_fraction = 0;  // of the view's pixels, in the mask
  // Of the view's pixels, read as shadow or highlight (the background's
  // chroma, darker or brighter): the ones the colour model cannot decide.
  // Only pixels near a foreground sample are classified; the rest count as
  // plain background. NaN when the client sent masks.
  double ambiguous_fraction = std::numeric_limits<double>::quiet_NaN();
  // Of the people tracked in the previous frame, moved by their floor
  // velocity: the share of their voxels this view sees whose pixel is
  // background in this frame's mask. NaN when no tracked person is in view.
  double predicted_empty_fraction = std::numeric_limits<double>::quiet_NaN();
};

struct FrameOutput {
  int64_t frame = 0;
  int64_t timestamp_us = 0;
  Hull hull;
  int64_t guided_voxels = 0;  // of the hull's voxels, the ones guided carving kept
  int64_t abstained_voxels = 0;  // ... and the ones cross-view abstention admitted
  LabeledFrame labels;  // its events include kSegmentationLost
  std::vector<ViewQuality> views;  // per camera, in rig order
  std::vector<PersonPose> poses;  // poses that became final with this frame
  // The keypoint path's people of this frame (ProcessKeypoints), COCO
  // keypoints in 3D; `keypoint_tracks[i]` is person i's track id, 0 while
  // it is a candidate.
  std::vector<KeypointPerson> keypoint_people;
  std::vector<int> keypoint_tracks;
  // Hybrid mode's input (docs/keypoints.md "Hybrid"): the frame set's 2D
  // detections per camera, beside its images, set by the caller before
  // EstimatePoses (Process sets it from its argument); empty: voxels alone.
  std::vector<std::vector<Detection2D>> detections;
  StageTimings timings;
};

class CapturePipeline {
 public:
  // `codebook` may be null: no skeletons, the rest runs. The rig must carry
  // a volume.
  static StatusOr<std::unique_ptr<CapturePipeline>> Create(
      const Rig& rig, const PipelineOptions& options, std::shared_ptr<const Codebook> codebook);
  ~CapturePipeline();

  // What a pipeline for `rig` allocates, from the rig alone (the sizes
  // Create() and SetBackground() allocate, plus `frames_in_flight` frames'
  // working images), so a server can check it against a memory budget
  // before building anything. Saturates at INT64_MAX.
  static int64_t EstimateBytes(const Rig& rig, int frames_in_flight);
  // One decoded frame set of `rig` (BGR, every camera).
  static int64_t FrameSetBytes(const Rig& rig);

  // Frames of the empty room, per view (each view's list at least 1 long).
  Status SetBackground(const std::vector<std::vector<cv::Mat>>& frames_per_view);
  bool has_background() const { return !segmenters_.empty(); }
  // One synchronised frame set (BGR, one per camera, in rig order).
  // `detections` (hybrid mode): the views' 2D detections too, which join
  // the skeletons' fits (null: voxels alone).
  Status Process(const std::vector<cv::Mat>& images, int64_t frame, int64_t timestamp_us,
                 FrameOutput* out, const std::vector<std::vector<Detection2D>>* detections = nullptr);

  // The stages of Process(), for a caller that overlaps them across frames.
  // Each stage must see the frames in order; different stages may run at
  // the same time on different frames (they share no state).
  // Stage 1: the foreground of every view (sparse classification, views in
  // parallel). Needs the background.
  // `ambiguous` (optional): per view, the share of pixels read as shadow or
  // highlight, for CarveAndLabel's quality figures. `undecided` (optional):
  // per view, those pixels (guided carving's input; empty views when it is
  // off).
  Status Segment(const std::vector<cv::Mat>& images, std::vector<BitMask>* masks,
                 double* ms = nullptr, std::vector<double>* ambiguous = nullptr,
                 std::vector<BitMask>* undecided = nullptr);
  // Stage 2: the visual hull of the masks (the client's own masks may come
  // here directly, skipping stage 1) and the people in it.
  // Also fills out->views (with `ambiguous` from Segment, if given) and adds
  // the kSegmentationLost events. With guided carving on, `undecided` from
  // Segment (null or empty views: nothing to guide with, e.g. client masks).
  Status CarveAndLabel(const std::vector<BitMask>& masks, int64_t frame, int64_t timestamp_us,
                       FrameOutput* out, const std::vector<double>* ambiguous = nullptr,
                       const std::vector<BitMask>* undecided = nullptr);
  // The keypoint path instead of stages 1-3 (docs/keypoints.md): one frame
  // set's 2D detections, `detections[v]` camera v's (any number of people,
  // unassociated, COCO's 17 keypoints in the view's distorted pixels), to
  // people with tracks, events and voxcap skeletons in `out` (no hull; every
  // person of the frame gets its pose, lag 0). Needs neither background nor
  // codebook. INVALID_ARGUMENT for malformed detections (naming the view,
  // detection and keypoint); the session's tracks are then unchanged.
  Status ProcessKeypoints(const std::vector<std::vector<Detection2D>>& detections, int64_t frame,
                          int64_t timestamp_us, FrameOutput* out);
  // Stage 3: the skeleton of every person in `out` (nothing without a
  // codebook), with out->detections' keypoints when there are any (hybrid
  // mode: INVALID_ARGUMENT for malformed ones, the pose stage unchanged).
  Status EstimatePoses(FrameOutput* out);
  bool has_codebook() const { return codebook_ != nullptr; }
  // The id the keypoint path's next new person gets.
  int keypoint_next_id() const { return keypoint_tracker_->next_id(); }
  // Whether guided carving runs (asked for, and the rig has enough cameras).
  bool guided() const { return options_.guide.enabled; }

  // Session checkpoints. The stages run different frames at once, so each
  // stage's state is taken on the stage's own thread right after the frame
  // it belongs to: LabelState() after CarveAndLabel(), PoseState() after
  // EstimatePoses() of the same frame (empty without a codebook). The
  // background model is not in them: it is rebuilt from the stored
  // empty-room frames (SetBackground), and its slow adaptation to the room
  // starts again from there.
  // A pipeline that has run keypoint frame sets gives the keypoint path's
  // state instead (its tracks and joint filters; RestoreState tells the two
  // apart).
  std::string LabelState() const;
  std::string PoseState() const { return poses_ ? poses_->SaveState() : std::string(); }
  // Puts the two back (either may be empty: that stage starts afresh; the
  // pose state is ignored without a codebook), and new people get ids from
  // `next_track_id` on at least. DATA_LOSS for
  // bytes that are not a checkpoint of this rig's volume.
  Status RestoreState(std::string_view label_state, std::string_view pose_state, int next_track_id);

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
  std::vector<ColourDistortionSegmenter*> segmenter_ptrs_;  // the same, for SegmentViewsSparse
  std::unique_ptr<VolumeLabeler> labeler_;
  std::unique_ptr<PoseEstimator> poses_;
  std::unique_ptr<KeypointTracker> keypoint_tracker_;
  std::unique_ptr<JointFilter> joint_filter_;
  bool keypoints_used_ = false;  // ProcessKeypoints has run: LabelState() is the keypoint path's
  // The previous frame's people, for the predicted silhouettes of the
  // quality figures: their voxels (volume index, index into `tracks`) and
  // tracks (floor velocities).
  struct Previous {
    int64_t timestamp_us = 0;
    std::vector<std::pair<uint32_t, uint32_t>> voxels;
    std::vector<TrackState> tracks;
    std::vector<uint32_t> untracked;  // hull voxels of no track (guided carving's untracked prior)
  };
  Previous previous_;
  // Per previous track, its floor motion until `timestamp_us`, in whole voxels.
  std::vector<Eigen::Vector2i> PredictedShifts(int64_t timestamp_us) const;
  // Guided carving: adds to `hull` the voxels the prior keeps (GuideOptions).
  int64_t Guide(const std::vector<BitMask>& masks, const std::vector<BitMask>& undecided,
                int64_t timestamp_us, Hull* hull) const;
  void Quality(const std::vector<BitMask>& masks, const std::vector<double>* ambiguous, FrameOutput* out);
};

}  // namespace voxcap
