// Scene description files (YAML, docs/scene-format.md): the rig, the volume,
// the room, the people (motion, placement, build, clothing), lighting drift,
// shadows, sensor noise and JPEG quality of one synthetic capture.
//
//   StatusOr<SceneSpec> scene = LoadScene("scenes/two_people.yaml");
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "pipeline/geometry/rig.h"
#include "core/status.h"
#include "sim/body.h"
#include "sim/mocap.h"

namespace voxcap {

struct PersonSpec {
  std::string name;
  std::string bvh;                   // resolved path
  MocapOptions mocap;                // unit/up overrides
  Eigen::Vector2d position{0, 0};    // where the clip's first pelvis position lands (m)
  double heading_deg = 0;            // facing at the first frame, counter-clockwise from +X
  double time_offset_s = 0;          // clip time at scene time 0
  double speed = 1.0;                // playback speed
  bool loop = false;                 // loop the clip (else hold its last frame)
  Build build = Build::kAverage;
  double height_m = 0;               // 0 = the clip's own height
  Clothing clothing;
  // Keep the clip's own floor placement (takes of several people that share
  // one world frame): `position` then shifts it and `heading_deg` turns it
  // about the world origin, instead of placing the first pelvis position.
  bool keep_world = false;
  double elevation_m = 0;            // raise (or lower) the whole motion, e.g. a seat without a chair
  double enter_s = -1e9;             // present in the room from ...
  double leave_s = 1e9;              // ... until (seconds of scene time)
};

struct RingSpec {
  int cameras = 8;
  double radius_m = 4.0;
  double height_m = 2.6;
  Eigen::Vector3d target{0, 0, 1.0};
  int width = 640;
  int height = 480;
  double hfov_deg = 68;
  std::array<double, 5> distortion{};
  double yaw_jitter_deg = 0;
};

// How one kind of room surface looks (docs/scene-format.md, `room.floor` and
// `room.walls`): a procedural pattern around a base colour, or an image.
struct SurfaceLook {
  // tiles (square, grout lines), planks (long boards with grain), carpet
  // (fine speckle, no seams) or plain (a mottled paint).
  std::string pattern = "tiles";
  std::optional<Eigen::Vector3f> colour;  // mean albedo, RGB in [0, 1]; unset: the studio's own
  double scale_m = 0.5;    // tile size, plank length, or the image's width on the surface
  double variation = 0.12; // colour change from tile to tile (plank to plank), a share
  std::string texture;     // an image tiled every scale_m (replaces pattern and colour)
  cv::Mat image;           // the texture, loaded (BGR, 8 bits)

  static SurfaceLook Make(std::string pattern, std::optional<Eigen::Vector3f> colour, double scale_m,
                          double variation) {
    SurfaceLook s;
    s.pattern = std::move(pattern);
    s.colour = colour;
    s.scale_m = scale_m;
    s.variation = variation;
    return s;
  }
};

struct RoomLook {
  SurfaceLook floor;
  SurfaceLook walls = SurfaceLook::Make("plain", std::nullopt, 1.0, 0.1);
  double poster_spacing_m = 2.1;  // one framed poster per this much wall (0: bare walls)
  // Background-plate mode: a video dataset (folder or manifest) of a real
  // rig's empty room. Its background footage replaces the rendered room;
  // people and their floor shadows are composited over it (resolved path).
  std::string plate;
};

struct SceneSpec {
  std::string name = "scene";
  std::string path;  // the file it came from
  uint64_t seed = 1;
  double fps = 30;
  int num_frames = 30;
  int num_background_frames = 10;
  Rig rig;                  // cameras (+ volume)
  std::optional<RingSpec> ring;  // how the rig was generated, if it was
  Eigen::Vector3d room_size{10, 10, 3.2};  // x, y extent centred on the origin; height
  RoomLook room;
  std::vector<PersonSpec> people;
  double light_drift = 0.25;     // relative gain amplitude
  double light_period_s = 6.0;
  Eigen::Vector3d light_dir{0.35, 0.25, -1.0};
  double ambient = 0.45;
  double shadow_strength = 0.45;
  double shadow_softness_m = 0.25;
  double noise_sigma = 3.0;  // grey levels
  int jpeg_quality = 85;
};

// Paths inside the scene resolve against the scene file's folder, then the
// project's data folder (VOXCAP_DATA_DIR, default <source>/data).
StatusOr<SceneSpec> LoadScene(const std::string& path);
StatusOr<SceneSpec> ParseScene(const std::string& yaml_text, const std::string& name,
                               const std::string& base_dir);

// N cameras on a circle looking at the target (the studio's default rig).
Rig MakeRingRig(const RingSpec& ring, uint64_t seed);
// The scene's ring with `cameras` cameras instead (the same spec and seed,
// the scene's volume kept). INVALID_ARGUMENT when the scene's rig is not a
// ring.
Status UseRingOf(int cameras, SceneSpec* scene);

std::string DataDir();

}  // namespace voxcap
