// A tiny rig for tests that need a real session but not a real scene: N
// cameras of 64x48 px around a 2 x 2 x 2 m volume of 10 cm voxels, and a
// flat JPEG of that size. Shared by the hostile-client suite and the fuzzers.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/codec/codec.h"

namespace voxcap {

// `second_name` renames camera 1 (to make duplicate names, say).
inline std::string SmallRigYaml(int cameras = 2, const std::string& second_name = "") {
  std::string y = "cameras:\n";
  for (int c = 0; c < cameras; ++c) {
    const std::string name = c == 1 && !second_name.empty() ? second_name : "c" + std::to_string(c);
    y += "  - name: " + name +
         "\n    image_width: 64\n    image_height: 48\n"
         "    camera_matrix: [60, 0, 32, 0, 60, 24, 0, 0, 1]\n"
         "    rotation_matrix: [1, 0, 0, 0, 0, -1, 0, 1, 0]\n"
         "    translation_vector: [" + std::to_string(0.5 * c) + ", 1, 4]\n";
  }
  y += "volume:\n  min_corner: [-1, -1, 0]\n  voxel_size: 0.1\n  dims: [20, 20, 20]\n";
  return y;
}

inline std::string SmallJpeg(int shade = 90) {
  cv::Mat img(48, 64, CV_8UC3, cv::Scalar(40, shade, 160));
  std::vector<uint8_t> jpg;
  if (!EncodeJpeg(img, 90, &jpg).ok()) return "";
  return std::string(jpg.begin(), jpg.end());
}

}  // namespace voxcap
