// A rig: the calibrated cameras of one capture set-up plus (optionally) the
// capture volume. Rig files are OpenCV FileStorage documents (YAML, JSON or
// XML, chosen by the file extension) using OpenCV's calibration field names, so
// OpenCV tools can read what we write; docs/formats.md describes the layout.
//
//   StatusOr<Rig> rig = ReadRig("studio/rig.yaml");
//   Status s = WriteRig(*rig, "copy.json");
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/volume.h"
#include "core/status.h"

namespace voxcap {

// Deepest nesting a rig document may have (YAML and JSON; XML: tinyxml2's 100).
constexpr int kMaxRigDepth = 64;
// Longest camera name (bytes of UTF-8; camera names must be unique in a rig).
constexpr size_t kMaxCameraNameBytes = 128;

struct Rig {
  std::vector<Camera> cameras;
  std::optional<Volume> volume;

  Status Check() const;
};

// Reads a rig file. Errors name the file and the field ("rig.yaml:
// cameras[1].camera_matrix: expected 3x3 matrix, got 2x3").
StatusOr<Rig> ReadRig(const std::string& path);
// Same, from an in-memory document; `name` stands in for the path in errors and
// `format_hint` is ".yaml", ".json" or ".xml".
StatusOr<Rig> ParseRig(const std::string& text, const std::string& format_hint,
                       const std::string& name);
Status WriteRig(const Rig& rig, const std::string& path);

// The floor region every camera sees (at z = 0 and at 1 m, searched on a
// 5 cm grid over +-`search_m` around the origin), `height_m` high, as a
// voxel grid: a capture volume for a rig file that has none.
// FAILED_PRECONDITION when the cameras share no view of the floor.
StatusOr<Volume> VolumeSeenByAllCameras(const Rig& rig, double voxel_m, double height_m = 2.0,
                                        double search_m = 8.0);
StatusOr<std::string> SerializeRig(const Rig& rig, const std::string& format_hint);

// One camera from a single-camera OpenCV calibration file as OpenCV's
// calibration tools and many course/tutorial scripts write it: camera_matrix,
// distortion_coefficients, and extrinsics as rotation_vectors / rvec /
// rotation_matrix plus translation_vectors / tvec. `translation_unit_m` converts
// the file's length unit to metres (0.001 for millimetres). When the file has no
// image_width/image_height, `width`/`height` are used (e.g. read from the video).
struct CameraFileOptions {
  double translation_unit_m = 1.0;
  int width = 0;
  int height = 0;
  std::string name;
};
StatusOr<Camera> ReadOpenCvCameraFile(const std::string& path, const CameraFileOptions& options);

}  // namespace voxcap
