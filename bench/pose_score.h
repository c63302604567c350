// Scores skeletons against the studio's true joints, and runs a studio scene
// through the whole pipeline (render -> JPEG -> segmentation + carving ->
// labeling -> pose) for the pose accuracy tests and voxcap-eval.
//
// Each estimated pose is matched to the true person whose pelvis is nearest
// on the floor at the pose's frame (identity is the labeler's business and is
// scored there). Errors are Euclidean, per joint, in millimetres.
//
//   PoseScorer scorer;
//   scorer.AddFrame(truth, poses);   // any order; poses carry their frame
//   PoseScore s = scorer.Finish();
#pragma once

#include <array>
#include <map>
#include <set>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/eval_report.h"
#include "pipeline/pipeline.h"
#include "pipeline/pose/estimator.h"
#include "sim/detector.h"
#include "sim/studio.h"

namespace voxcap {

// With no pose scored every figure is NaN (null in JSON): a person never
// found has no error, it is a miss (PoseScore::missing_poses), never 0 mm.
struct PoseErrors {
  std::array<double, kNumJoints> joint_mm{};  // mean error per joint
  double mpjpe_mm = NAN;                      // mean over joints and poses
  double wrist_mm = NAN;                      // mean over both wrists
  double pck100 = NAN;                        // share of joints within 100 mm
  double median_mm = NAN, p95_mm = NAN;
  nlohmann::json ToJson() const;
};

struct PoseScore {
  int64_t poses = 0;           // person-frames scored
  int64_t truth_poses = 0;     // person-frames with the person in the volume
  // Truth person-frames with no pose within 0.5 m (floor distance of the
  // pelvis): people not found, or found late. `poses_fraction` is the share
  // of truth person-frames that had one (NaN with no truth).
  int64_t missing_poses = 0;
  double poses_fraction = NAN;
  // The same from each person's first pose on (once the track is born);
  // NaN when nobody was found.
  double poses_fraction_after_birth = NAN;
  PoseErrors refined, decoded; // after refinement / codebook only
  double max_jump_m = 0;       // largest joint move between consecutive frames of a track
  // The same over joints reported with confidence >= 0.5 in both frames
  // (issue 15: a joint that cannot be placed is reported low-confidence
  // rather than jumping); NaN (null) when no track has two consecutive poses.
  double max_confident_jump_m = 0;
  double truth_max_jump_m = 0; // the true joints' largest move between consecutive frames
  int max_jump_joint = 0;
  int64_t max_jump_frame = 0;
  std::array<Eigen::Vector3d, kNumJoints> bias_mm{};  // mean signed error, body frame (fwd, left, up)
  int64_t arm_swaps = 0, leg_swaps = 0;  // poses whose arms (legs) fit better with sides swapped
  // The skeleton's size against the truth: the median over poses of the sum
  // of its bone lengths over the true sum (1 = right; NaN with no pose).
  double bone_length_ratio = NAN;
  // Never confidently wrong: over every scored joint, the share reported
  // with confidence >= 0.5 yet more than 100 mm off (NaN with no pose), and
  // the mean error of the confident and of the unconfident joints.
  double confidently_wrong_share = NAN;
  double confident_error_mm = NAN, unconfident_error_mm = NAN;
  double unconfident_share = NAN;
  std::array<double, 4> median_ms{};  // feature, retrieval, decoding, refinement
  std::array<double, 4> p99_ms{};
  nlohmann::json ToJson() const;
};

class PoseScorer {
 public:
  PoseScorer() {
    for (Eigen::Vector3d& b : bias_) b.setZero();  // Eigen does not zero on {}
  }
  // `truth` is the frame the poses were made for; poses of other frames (lag)
  // are matched against the truth remembered for their frame.
  void AddFrame(const FrameTruth& truth, const std::vector<PersonPose>& poses);
  PoseScore Finish() const;
  void set_trace(bool t) { trace_ = t; }  // print every scored pose

 private:
  bool trace_ = false;
  struct Sample {
    std::array<float, kNumJoints> refined_err, decoded_err;
    float size_ratio;  // the pose's total bone length over the truth's
    std::array<float, kNumJoints> confidence;
  };
  std::map<int64_t, std::vector<PersonTruth>> truth_;  // by frame
  std::vector<Sample> samples_;
  struct Last {
    int64_t frame = 0;
    JointPositions joints{};
    std::array<float, kNumJoints> confidence{};
  };
  std::map<int, Last> last_;  // per track
  int64_t consecutive_pairs_ = 0;  // poses of a track in consecutive frames
  double max_confident_jump_m_ = 0;
  double max_jump_m_ = 0, truth_max_jump_m_ = 0;
  int max_jump_joint_ = 0;
  int64_t max_jump_frame_ = 0;
  int64_t arm_swaps_ = 0, leg_swaps_ = 0;
  std::array<Eigen::Vector3d, kNumJoints> bias_{};
  int64_t truth_poses_ = 0;
  std::set<std::pair<int64_t, int>> found_;  // (frame, truth id) with a pose near it
  std::array<Samples, 4> ms_;  // feature, retrieval, decoding, refinement
};

// Draws a skeleton (bones as lines, joints as dots) projected by `camera`.
void DrawSkeleton(const Camera& camera, const JointPositions& joints, const cv::Scalar& colour,
                  cv::Mat* bgr);

struct PoseRunOptions {
  // Frames whose view-0 image is written with the true (green), codebook
  // (blue) and refined (red) skeletons drawn, as <dump_dir>/<scene>_<frame>.png.
  std::vector<int> dump_frames;
  std::string dump_dir;
  bool trace = false;  // per pose: its error, worst joint and decoded entry
  int cameras = 0;            // 0: the scene's ring as written; else a ring of this many
  double voxel_size_m = 0;    // 0: the scene's volume; else re-gridded to this size
  int max_frames = 0;         // 0: all
  PipelineOptions pipeline;
  // Non-empty: the pose stage's input of every frame (each tracked person's
  // voxels, the tracks' heights, the true joints, the studio detector's
  // detections) is written here, for ReplayPoseScene.
  std::string record_path;
  // Hybrid mode: the studio's synthetic detector (sim/detector.h, with
  // `faults`) gives every frame set's 2D detections beside its images, and
  // they join the skeletons' fits.
  bool hybrid = false;
  DetectorFaults faults;
};

struct PoseRun {
  PoseScore score;
  int people = 0;
  int64_t frames = 0;
  double seconds = 0;
  // The pipeline's own segmentation quality figures over every frame and
  // view (docs/segmentation.md): the predicted-silhouette emptiness where a
  // tracked person was in view, the ambiguous share, and the people it said
  // the segmentation lost.
  std::vector<double> predicted_empty, ambiguous;
  int segmentation_lost = 0;
};

StatusOr<PoseRun> RunPoseScene(const std::string& scene_path,
                               std::shared_ptr<const Codebook> codebook,
                               const PoseRunOptions& options);

// The pose stage alone on what RunPoseScene recorded (record_path): the same
// voxels and tracks frame by frame, so a change to the skeleton stage is
// measured in a tenth of the time (nothing is rendered, segmented, carved or
// labelled). Its figures equal RunPoseScene's with the same codebook and
// pose options; the recording is stale once segmentation, carving or
// labeling change. Uses options.pipeline.pose, options.trace and
// options.max_frames; the rest is fixed by the recording. DATA_LOSS for a
// file that is not a recording this build wrote.
StatusOr<PoseRun> ReplayPoseScene(const std::string& recording_path,
                                  std::shared_ptr<const Codebook> codebook,
                                  const PoseRunOptions& options);

}  // namespace voxcap
