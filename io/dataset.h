// Reading recordings on disk (docs/dataset-format.md): a dataset directory
// (what the studio writes: rig, background frames, per-frame per-view images,
// ground truth) and what a real user has (one video file per camera plus a
// rig file, listed in a manifest). One reader serves both, so every later
// stage runs the same way on each; the client and the studio both use it.
//
//   StatusOr<std::unique_ptr<Dataset>> ds = Dataset::Open("out/demo");
//   std::vector<cv::Mat> views;
//   (*ds)->ReadFrame(0, &views);
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/joints.h"
#include "core/status.h"
#include "pipeline/geometry/rig.h"

namespace voxcap {

// Where the layout keeps a view's image (sub: "frames", "background",
// "gt/masks") and a frame's voxel truth; the studio writer uses the same.
std::string DatasetImagePath(const std::string& dir, const std::string& sub, const std::string& view,
                             int frame, const char* ext);
std::string DatasetVoxelPath(const std::string& dir, int frame);

struct TruthPerson {
  int id = 0;
  std::array<Eigen::Vector3d, kNumJoints> joints;
};

class Dataset {
 public:
  // `path`: a dataset directory (holding dataset.yaml) or a manifest .yaml file.
  static StatusOr<std::unique_ptr<Dataset>> Open(const std::string& path);
  ~Dataset();

  const std::string& name() const { return name_; }
  const Rig& rig() const { return rig_; }
  int num_views() const { return static_cast<int>(rig_.cameras.size()); }
  int num_frames() const { return num_frames_; }
  int num_background_frames() const { return num_background_; }
  double fps() const { return fps_; }
  bool has_truth() const { return has_truth_; }
  bool is_video() const { return !videos_.empty(); }

  // All views of one frame (BGR, 8 bit). Video datasets read fastest in order.
  Status ReadFrame(int frame, std::vector<cv::Mat>* views, int64_t* timestamp_us = nullptr);
  Status ReadBackground(int index, std::vector<cv::Mat>* views);
  // The same frames as JPEG files, for sending: a studio dataset's files as
  // they are on disk; a video's frames encoded at `quality`.
  Status ReadFrameJpeg(int frame, std::vector<std::vector<uint8_t>>* views,
                       int64_t* timestamp_us = nullptr, int quality = 90);
  Status ReadBackgroundJpeg(int index, std::vector<std::vector<uint8_t>>* views, int quality = 90);
  // Ground truth (studio datasets only).
  Status ReadTruthMasks(int frame, std::vector<cv::Mat>* masks) const;
  Status ReadTruthVoxels(int frame, Volume* volume, std::vector<int>* ids,
                         std::vector<std::vector<uint32_t>>* per_person) const;
  const std::vector<TruthPerson>& TruthJoints(int frame) const { return joints_[frame]; }

 private:
  struct Video;
  // The views' JPEG bytes of frame `index` of `sub` (frames, background),
  // from the files or encoded from `videos`.
  Status ReadJpegs(const std::vector<std::unique_ptr<Video>>& videos, const char* sub, int index,
                   std::vector<std::vector<uint8_t>>* views, int quality);
  Dataset() = default;
  std::string name_, dir_;
  Rig rig_;
  int num_frames_ = 0, num_background_ = 0;
  double fps_ = 30;
  bool has_truth_ = false;
  std::vector<std::string> view_names_;
  std::vector<int64_t> timestamps_;
  std::vector<std::vector<TruthPerson>> joints_;
  std::vector<std::unique_ptr<Video>> videos_, background_videos_;
};

// Per-frame voxel truth file ("VXVOX001" format).
Status WriteVoxelFile(const std::string& path, const Volume& vol, const std::vector<int>& ids,
                      const std::vector<std::vector<uint32_t>>& per_person);

}  // namespace voxcap
