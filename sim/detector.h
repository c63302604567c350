// The studio's 2D keypoint detector (issue 16): what a CNN pose detector
// would report in each view for the studio's people, from their true joints,
// with the faults real detectors have, so the keypoint path is scored
// against ground truth (docs/keypoints.md, "Evaluation").
//
// The 17 COCO keypoints: shoulders to ankles are the true joints; the face
// (nose, eyes, ears) is placed on the head from anatomy (ears 7.5 cm either
// side of the head joint, eyes 3.5 cm above it and 8.5 cm in front, the
// nose 10.5 cm in front), facing the way the hips face, tilted with the
// neck -> head_top line. A keypoint is hidden in a view when the line from
// the camera to it passes through a body capsule (another person's, or the
// person's own away from the keypoint). Faults, each from its own seeded
// stream per frame and view:
//   - pixel noise, sigma `noise_px` for a visible keypoint, `hidden_noise_px`
//     for a hidden one; confidences 0.6-1 visible, 0.3-0.65 hidden;
//   - keypoints missed: `miss` of the visible, `hidden_miss` of the hidden;
//   - left and right swapped: a whole detection (`swap`), or one mirrored
//     pair (`pair_swap` per pair);
//   - false people: per view a Poisson count of mean `false_people`, each a
//     person's 2D skeleton moved elsewhere in the image and rescaled;
//   - merged people: two people whose boxes overlap (IoU >= 0.3) in a view
//     come out, with probability `merge`, as one detection: the nearer
//     person's, with one limb (arm or leg) of the other's, and the other
//     person is not detected in that view.
//
//   SyntheticDetector detector(studio.rig(), {});
//   KeypointFrame d = detector.Detect(truth);
//   pipeline->ProcessKeypoints(d.views, frame, timestamp_us, &out);
#pragma once

#include <cstdint>
#include <vector>

#include "pipeline/geometry/rig.h"
#include "pipeline/keypoints/associate.h"
#include "sim/studio.h"

namespace voxcap {

struct DetectorFaults {
  double noise_px = 3, hidden_noise_px = 8;
  double miss = 0.05, hidden_miss = 0.3;
  double swap = 0.02, pair_swap = 0.02;
  double false_people = 0.1;
  double merge = 0.5;
  uint64_t seed = 1;
  // No faults at all: exact projections of visible and hidden keypoints, confidence 1.
  static DetectorFaults None();
};

// The true COCO keypoints of a studio person.
std::array<Eigen::Vector3d, kCocoKeypoints> CocoKeypoints(const BodyPoints& p);

struct KeypointFrame {
  std::vector<std::vector<Detection2D>> views;  // per camera, shuffled
  // Per camera and detection: the true person's id (PersonTruth::id; for a
  // merged detection the person whose detection it is), 0 for a false one.
  std::vector<std::vector<int>> owner;
  int merged = 0, swapped = 0, false_people = 0;  // faults made in this frame
  int hidden = 0, keypoints = 0;  // of the true people's projected keypoints in the image
};

class SyntheticDetector {
 public:
  SyntheticDetector(const Rig& rig, const DetectorFaults& faults) : rig_(rig), faults_(faults) {}
  KeypointFrame Detect(const FrameTruth& truth) const;

 private:
  Rig rig_;
  DetectorFaults faults_;
};

}  // namespace voxcap
