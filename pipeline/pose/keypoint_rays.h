// Hybrid mode's association (issue 16 item 3): which person of the labeled
// volume each 2D detection of a view belongs to, and the keypoint rays the
// person's articulated fit then adds (RefineOptions::keypoint_weight).
//
// The labeled volume decides (papers/003's semantic term, with the hull's
// identities instead of a CNN's): per view, every person's voxels are
// splatted into a coarse depth buffer (cells of HybridOptions::cell_px; each
// voxel covers the cells its projected width reaches, the nearest person
// wins a cell), and each detection votes, with its confident keypoints'
// confidences, for the people whose cells its keypoints fall on. Pairs are
// taken best share first, one detection per person and view and one person
// per detection, and a detection whose share for the person is below
// min_share belongs to nobody (a false detection, or one the hull missed).
//
//   std::vector<std::vector<int>> assigned;  // [person][view]: detection or -1
//   AssignDetections(cameras, people, voxel, detections, {}, &assigned);
//   KeypointRays(cameras, detections, assigned[p], {}, &rays);
#pragma once

#include <array>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "core/joints.h"
#include "core/status.h"
#include "pipeline/geometry/camera.h"
#include "pipeline/keypoints/associate.h"
#include "pipeline/pose/refine.h"

namespace voxcap {

struct HybridOptions {
  float min_confidence = 0.3f;  // weaker keypoints neither vote nor become rays (as the keypoint path)
  float min_share = 0.5f;       // of a detection's confident keypoints' confidence on the person
  int cell_px = 4;              // depth-buffer cell, pixels (larger on images over 2^20 cells of it)
  int max_voxels = 1500;        // per person and view splatted (evenly subsampled beyond)
  // The person's bones from the keypoints: the upper arms, forearms, thighs
  // and shins (left and right pooled) measured between joints that rays of
  // two or more views place (RayPoints), their median over the person's
  // last body_window such frames; once each has body_min_frames, the
  // person's model takes them, and the standing height they imply (their
  // sum against the codebook's proportions of the same bones) sizes the
  // rest and the codebook query, as PoseOptions::body_frames does from the
  // body fit. A hull top is not a height when the person sits.
  bool body_from_keypoints = true;
  int body_min_frames = 5;
  int body_window = 300;
  // RayPoints: a joint counts as placed when its rays pass at most this far
  // (RMS) from their least-squares point.
  float max_ray_rms_m = 0.05f;
  Status Check() const;
};

// The joints the rays place: per joint with rays of two or more views
// whose directions are not nearly parallel, their confidence-weighted
// least-squares point, when the rays pass within max_rms_m (RMS) of it.
// Returns how many joints are placed.
int RayPoints(std::span<const JointRay> rays, double max_rms_m, std::array<Eigen::Vector3d, kNumJoints>* points,
              std::array<bool, kNumJoints>* placed);

// `people[p]`: person p's voxel centres (world, m). `detections[v]`: camera
// v's. Out: assigned[p][v], the detection of view v that is person p's, or
// -1. INVALID_ARGUMENT for detections CheckDetections refuses.
Status AssignDetections(const std::vector<Camera>& cameras, const std::vector<std::span<const Eigen::Vector3f>>& people,
                        float voxel_size_m, const std::vector<std::vector<Detection2D>>& detections,
                        const HybridOptions& options, std::vector<std::vector<int>>* assigned);

// The rays of one person's detections (`assigned[v]` per view, -1: none):
// shoulders to ankles onto the voxcap joints of the same name, the ears'
// midpoint (both ears confident) onto the head; confidences below
// min_confidence and points outside the image are left out.
void KeypointRays(const std::vector<Camera>& cameras, const std::vector<std::vector<Detection2D>>& detections,
                  const std::vector<int>& assigned, const HybridOptions& options, std::vector<JointRay>* rays);

}  // namespace voxcap
