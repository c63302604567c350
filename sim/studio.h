// The synthetic studio: a scene's people posed at every frame, rendered into
// every camera (textured room, shaded people with soft floor shadows, lighting
// drift, sensor noise), with ground truth: 3D joints, per-view person-id masks
// (occlusion-correct) and per-person voxel occupancy.
//
//   StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(scene);
//   FrameTruth truth = (*studio)->Truth(frame);
//   cv::Mat bgr, ids;
//   (*studio)->RenderView(truth, view, &bgr, &ids);
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "sim/body.h"
#include "sim/mocap.h"
#include "sim/scene.h"

namespace voxcap {

struct PersonTruth {
  int id = 0;  // 1-based, the value in the masks
  BodyPoints points;
  std::vector<Capsule> body;
};

// Soft floor shadow of the people at one instant (shared by all views).
struct FloorShadow {
  Eigen::Vector2f origin{0, 0};
  float cell = 0.02f;  // metres
  int nx = 0, ny = 0;
  std::vector<float> shade;  // multiplier on floor light, 1 = unshadowed
  float At(float x, float y) const;
};

struct FrameTruth {
  int frame = 0;
  int64_t timestamp_us = 0;
  double time_s = 0;
  std::vector<PersonTruth> people;  // only those present at this time
  std::shared_ptr<const FloorShadow> shadow;  // rendering aid, not ground truth
};

// Per-voxel person id in the scene's volume (0 = empty). Where two bodies
// overlap, the voxel belongs to the body it is deeper inside.
struct VoxelTruth {
  std::vector<uint8_t> labels;  // Volume::NumVoxels() entries
  std::vector<std::vector<uint32_t>> per_person;  // sorted voxel indices, by person index
};

class Studio {
 public:
  static StatusOr<std::unique_ptr<Studio>> Create(const SceneSpec& scene);
  ~Studio();

  const SceneSpec& scene() const { return scene_; }
  const Rig& rig() const { return scene_.rig; }
  const Volume& volume() const { return *scene_.rig.volume; }
  int num_views() const { return static_cast<int>(scene_.rig.cameras.size()); }
  int num_frames() const { return scene_.num_frames; }
  const std::vector<MocapClip>& clips() const { return clips_; }

  FrameTruth Truth(int frame) const;
  // Colour image (BGR, 8 bit) and person-id mask (8 bit, 0 = background).
  // `ids` may be null. Thread-safe: views can render in parallel.
  void RenderView(const FrameTruth& truth, int view, cv::Mat* bgr, cv::Mat* ids) const;
  // Empty room at background frame k (times before frame 0, so drift continues).
  void RenderBackground(int k, int view, cv::Mat* bgr) const;
  VoxelTruth Voxels(const FrameTruth& truth) const;

  // Lighting gain at scene time t (1 +- drift).
  double Gain(double t) const;

 private:
  struct ViewCache;
  Studio() = default;
  Status LoadPlate();  // background-plate mode: the footage this scene plays
  // `plate_index`: the footage index of this render (background k: k; frame
  // f: background frames + f), used in background-plate mode.
  void Render(const FrameTruth& truth, double t, uint64_t noise_seed, int view, int plate_index,
              cv::Mat* bgr, cv::Mat* ids) const;
  // Background-plate mode: the footage frame for render index i (the loaded
  // frames played forwards and backwards, so the footage never jumps).
  const cv::Mat& Plate(int i, int view) const;

  SceneSpec scene_;
  std::vector<MocapClip> clips_;
  std::vector<Eigen::Affine3d> placement_;  // world_from_clip per person (with height scale)
  std::vector<double> scale_;                 // height rescale per person
  std::vector<std::unique_ptr<ViewCache>> views_;
  std::vector<std::vector<cv::Mat>> plate_;  // [footage frame][view], plate mode only
};

}  // namespace voxcap
