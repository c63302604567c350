// Builds a pose codebook (pipeline/pose/codebook.h) from mocap clips: samples
// every clip at a fixed rate, adds left-right mirrored copies, turns each pose
// to the canonical frame (facing +x, scaled to the reference height), drops
// near-duplicates, renders each kept pose into voxels with the studio's body
// model at the session's voxel size, and records the clip order as sparse
// binary transitions (Shimosaka et al. eq. 2-3).
//
//   CodebookBuildOptions o;
//   o.clips = {"data/mocap/cmu/131_01.bvh"};
//   StatusOr<std::unique_ptr<Codebook>> cb = BuildCodebook(o, progress);
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/pose/codebook.h"
#include "sim/body.h"
#include "sim/mocap.h"

namespace voxcap {

struct CodebookBuildOptions {
  std::vector<std::string> clips;  // BVH files
  double sample_fps = 30;          // poses taken per second of each clip
  bool mirror = true;              // also the left-right mirrored pose
  // Poses whose joints are all within this distance (at the reference height)
  // of an already kept pose are merged into it. 0 keeps every pose.
  double dedup_m = 0.02;
  float voxel_size_m = 0.03f;
  // The visual hull of a virtual ring rig: it carries the same phantom
  // volume as real hulls and retrieves better than solid bodies (docs/pose.md).
  CodebookRender render = CodebookRender::kHull;
  // kHull: the virtual rig that carves the hull (a ring of cameras).
  int hull_cameras = 8;
  int transition_span = 2;  // frame f links to f+1 .. f+span (frame drops, speed)
  uint64_t seed = 1;        // sub-voxel placement jitter
  IndexOptions index;
};

struct CodebookBuildStats {
  int64_t sampled = 0;  // poses sampled (mirrors included)
  int64_t kept = 0;     // after removing near-duplicates
  double seconds = 0;
};

// `stage` names the step ("sampling", "rendering", "indexing").
using BuildProgress = std::function<void(const char* stage, int64_t done, int64_t total)>;

StatusOr<std::unique_ptr<Codebook>> BuildCodebook(const CodebookBuildOptions& options,
                                                  const BuildProgress& progress,
                                                  CodebookBuildStats* stats = nullptr);

// The pose in the canonical frame: pelvis over the origin, facing +x, scaled
// so the clip's standing height becomes `reference_height_m`.
BodyPoints CanonicalPose(const BodyPoints& p, double clip_height_m, double reference_height_m);
// Left-right mirror (y -> -y, left and right joints swapped).
BodyPoints MirrorPose(const BodyPoints& p);

// Voxel centres inside the body (solid), on a grid of `voxel_size_m` shifted by
// `offset` (each coordinate in [0, voxel)).
std::vector<Eigen::Vector3f> VoxelizeBody(const std::vector<Capsule>& body, float voxel_size_m,
                                          const Eigen::Vector3f& offset);
// The visual hull of the body as seen by a ring of `cameras` VGA cameras
// (the studio's default ring), on the same grid: the solid voxels plus every
// voxel that projects inside all silhouettes.
std::vector<Eigen::Vector3f> VoxelizeBodyHull(const std::vector<Capsule>& body,
                                              float voxel_size_m, const Eigen::Vector3f& offset,
                                              int cameras);

}  // namespace voxcap
