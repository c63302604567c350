// The keypoint path's first step (issue 16; papers/003 §3.2): 2D keypoints
// detected in every view (any number of people per view, unassociated
// across views, COCO's 17 keypoints with confidences) become 3D joint
// candidates. For each keypoint type, every pair of points of that type in
// two views proposes a point (DLT, pipeline/geometry/triangulate.h), which
// collects the nearest same-type point of every other view whose pixel lies
// within max_reprojection_px of its projection; the proposal is then
// re-triangulated from all it collected, inside the same consensus, and
// proposals are taken greedily, most views first, lowest reprojection error
// next, each 2D point used at most once. Assembling candidates into people
// (semantic, limb-symmetry and interpenetration terms) is the next step.
//
//   std::vector<JointCandidate> joints;
//   VOXCAP_RETURN_IF_ERROR(TriangulateJointCandidates(rig.cameras, detections, {}, &joints));
#pragma once

#include <array>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"
#include "pipeline/geometry/camera.h"

namespace voxcap {

// Most detections one view may carry (a person is one detection), and most
// views: a keypoint type's points pair up in a table of their count squared.
constexpr int kMaxDetectionsPerView = 64;
constexpr int kMaxKeypointViews = 32;
// And most in one frame set, all views together: the assembly clusters
// them in O(n^3) and the candidates pair each type's points in O(n^2), so
// a hostile frame set of 32 views x 64 detections would take minutes
// (256, e.g. 8 views of 32 people, takes well under a second even when
// every detection is the same).
constexpr int kMaxDetectionsPerFrame = 256;

// COCO's keypoints, in its order (nose, eyes, ears, shoulders, elbows,
// wrists, hips, knees, ankles; left before right).
enum CocoKeypoint : int {
  kCocoNose = 0,
  kCocoLEye,
  kCocoREye,
  kCocoLEar,
  kCocoREar,
  kCocoLShoulder,
  kCocoRShoulder,
  kCocoLElbow,
  kCocoRElbow,
  kCocoLWrist,
  kCocoRWrist,
  kCocoLHip,
  kCocoRHip,
  kCocoLKnee,
  kCocoRKnee,
  kCocoLAnkle,
  kCocoRAnkle,
  kCocoKeypoints
};
// The mirror keypoint (left <-> right; the nose is its own).
int CocoMirror(int keypoint);

struct Keypoint2D {
  double x = 0, y = 0;     // pixels of the view's (distorted) image
  float confidence = 0;    // 0..1; 0: not detected
};
using Detection2D = std::array<Keypoint2D, kCocoKeypoints>;  // one person in one view

struct AssociationOptions {
  float min_confidence = 0.3f;     // weaker keypoints are left out
  double max_reprojection_px = 8;  // a view agrees within this distance
  int min_views = 2;               // fewest agreeing views for a candidate
  Status Check() const;
};

struct JointSource {
  int view = 0, detection = 0;  // which detection of which view saw the joint
};

struct JointCandidate {
  int type = 0;  // COCO keypoint index
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // world, metres
  std::vector<JointSource> sources;  // one per agreeing view, views ascending
  double rms_px = 0;                 // reprojection error over the sources
  float confidence = 0;              // mean of the sources' confidences
};

// `views[v]` holds camera v's detections: INVALID_ARGUMENT (naming the view,
// detection and keypoint) when the views do not match the cameras, there
// are more than kMaxKeypointViews, a view holds more than
// kMaxDetectionsPerView detections, all views together more than
// kMaxDetectionsPerFrame, a coordinate is not finite, or a confidence is
// outside [0, 1].
Status CheckDetections(const std::vector<Camera>& cameras, const std::vector<std::vector<Detection2D>>& views);

// `views[v]` holds camera v's detections. INVALID_ARGUMENT (naming the view,
// detection and keypoint) when the views do not match the cameras, there
// are more than kMaxKeypointViews, a view
// holds more than kMaxDetectionsPerView detections, all views together more
// than kMaxDetectionsPerFrame, a coordinate is not
// finite, or a confidence is outside [0, 1]; `out` is then empty. Points
// outside their image are left out, not refused (a detector may place a
// joint just beyond the border). Candidates come type by type, ascending.
Status TriangulateJointCandidates(const std::vector<Camera>& cameras,
                                  const std::vector<std::vector<Detection2D>>& views,
                                  const AssociationOptions& options, std::vector<JointCandidate>* out);

}  // namespace voxcap
