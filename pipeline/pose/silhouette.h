// The person's silhouette in every view, as rays (papers/001, 002: the fit
// checks each view's outline, not only the carved volume). A visual hull
// projects onto the silhouettes it was carved from, so the outline of the
// person's own voxels in a view is the person's part of that view's
// foreground mask, at the voxel's resolution and already separated from
// the other people by the labeler; no mask has to reach the pose stage.
//
// The rays are what the articulated fit needs of a silhouette: a ray
// through an outline pixel must pass through the body somewhere, which,
// unlike a hull voxel, does not say where along the ray (the phantom
// volume a few views carve around a body holds voxels no body part is
// near, but every ray through it still crosses the body).
//
//   std::vector<SilhouetteRay> rays;
//   SilhouetteRays(surface_voxels, 0.03f, rig.cameras, 48, &rays);
#pragma once

#include <span>
#include <vector>

#include <Eigen/Core>

#include "pipeline/geometry/camera.h"

namespace voxcap {

struct SilhouetteRay {
  Eigen::Vector3d origin;     // the camera centre (world, m)
  Eigen::Vector3d direction;  // unit, through the outline pixel
  int view = 0;
};

// Rays through up to `per_view` outline cells of the projection of
// `voxels` (centres, cubes of side `voxel_m`) into each camera, evenly
// spread along the outline. The projection is rasterised on a grid whose
// cell is one voxel's median footprint in that view; a cell is on the
// outline when it is covered and a 4-neighbour is not. Views that see no
// voxel add no ray. Appends to `out` (cleared first).
void SilhouetteRays(std::span<const Eigen::Vector3d> voxels, double voxel_m,
                    std::span<const Camera> cameras, int per_view, std::vector<SilhouetteRay>* out);

// Distance between the line through a ray and the segment A-B, with the
// segment's closest point's position s in [0, 1] and the offset e from
// the line to that point (perpendicular to the ray).
double RaySegmentDistance(const SilhouetteRay& ray, const double* A, const double* B, double* s,
                          double* e);

}  // namespace voxcap
