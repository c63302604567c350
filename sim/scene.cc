#include "sim/scene.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <yaml-cpp/yaml.h>

#include "core/text.h"
#include "io/dataset.h"

#ifndef VOXCAP_SOURCE_DIR
#define VOXCAP_SOURCE_DIR "."
#endif

namespace voxcap {
namespace {

namespace fs = std::filesystem;

// Voxels along one axis of a scene's volume (the total is capped by Volume::Check).
constexpr int kMaxDim = 1 << 16;

// Field readers that turn yaml-cpp's exceptions into errors naming the field.
class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  Status Error(const YAML::Node& n, const std::string& field, const std::string& msg) const {
    const int line = n.IsDefined() && n.Mark().line >= 0 ? n.Mark().line + 1 : 0;
    return InvalidArgumentError(file_ + (line ? ":" + std::to_string(line) : "") + ": " + field +
                                ": " + msg);
  }

  template <typename T>
  Status Get(const YAML::Node& parent, const char* key, const std::string& field, T* out) const {
    const YAML::Node n = parent[key];
    if (!n.IsDefined() || n.IsNull()) return OkStatus();  // keep default
    try {
      *out = n.as<T>();
    } catch (const YAML::Exception&) {
      return Error(n, field, "has the wrong type");
    }
    return OkStatus();
  }

  template <int N>
  Status GetVec(const YAML::Node& parent, const char* key, const std::string& field,
                Eigen::Matrix<double, N, 1>* out) const {
    const YAML::Node n = parent[key];
    if (!n.IsDefined() || n.IsNull()) return OkStatus();
    if (!n.IsSequence() || static_cast<int>(n.size()) != N) {
      return Error(n, field, "expected a list of " + std::to_string(N) + " numbers");
    }
    try {
      for (int i = 0; i < N; ++i) (*out)[i] = n[i].as<double>();
    } catch (const YAML::Exception&) {
      return Error(n, field, "expected numbers");
    }
    if (!out->allFinite()) return Error(n, field, "not finite");
    return OkStatus();
  }

  Status GetColour(const YAML::Node& parent, const char* key, const std::string& field,
                   Eigen::Vector3f* out) const {
    Eigen::Vector3d c = out->cast<double>();
    VOXCAP_RETURN_IF_ERROR(GetVec<3>(parent, key, field, &c));
    if ((c.array() < 0).any() || (c.array() > 1).any()) {
      return Error(parent[key], field, "colour components must be in [0, 1]");
    }
    *out = c.cast<float>();
    return OkStatus();
  }

  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

std::string Resolve(const std::string& p, const std::string& base_dir) {
  if (fs::path(p).is_absolute()) return p;
  const fs::path a = fs::path(base_dir) / p;
  if (fs::exists(a)) return a.string();
  const fs::path b = fs::path(DataDir()) / p;
  if (fs::exists(b)) return b.string();
  return a.string();  // the error will name the scene-relative path
}

// Every key of `n` is one of `known` (a typo is an error, never a default).
Status OnlyKeys(const Reader& r, const YAML::Node& n, const std::string& field,
                std::initializer_list<const char*> known) {
  if (!n.IsMap()) return r.Error(n, field, "must be a mapping");
  for (const auto& kv : n) {
    const std::string key = kv.first.as<std::string>();
    bool ok = false;
    for (const char* k : known) ok |= key == k;
    if (!ok) return r.Error(kv.first, field + "." + key, "unknown field");
  }
  return OkStatus();
}

// The named room looks (docs/scene-format.md).
StatusOr<RoomLook> RoomPreset(const std::string& name) {
  RoomLook look;
  if (name == "studio") return look;
  if (name == "wood_white") {
    look.floor = SurfaceLook::Make("planks", Eigen::Vector3f(0.62f, 0.47f, 0.31f), 1.2, 0.15);
    look.walls = SurfaceLook::Make("plain", Eigen::Vector3f(0.88f, 0.87f, 0.84f), 1.0, 0.04);
    look.poster_spacing_m = 0;
    return look;
  }
  if (name == "dark_carpet") {
    look.floor = SurfaceLook::Make("carpet", Eigen::Vector3f(0.11f, 0.10f, 0.10f), 0.5, 0.1);
    return look;
  }
  if (name == "cluttered") {
    look.poster_spacing_m = 0.8;
    return look;
  }
  return InvalidArgumentError("expected studio, wood_white, dark_carpet or cluttered");
}

Status ReadSurface(const Reader& r, const YAML::Node& n, const std::string& field,
                   const std::string& base_dir, SurfaceLook* look) {
  if (!n.IsDefined()) return OkStatus();
  VOXCAP_RETURN_IF_ERROR(OnlyKeys(r, n, field, {"pattern", "colour", "scale_m", "variation", "texture"}));
  VOXCAP_RETURN_IF_ERROR(r.Get(n, "pattern", field + ".pattern", &look->pattern));
  if (look->pattern != "tiles" && look->pattern != "planks" && look->pattern != "carpet" &&
      look->pattern != "plain") {
    return r.Error(n["pattern"], field + ".pattern", "expected tiles, planks, carpet or plain");
  }
  if (n["colour"].IsDefined()) {
    Eigen::Vector3f c = look->colour.value_or(Eigen::Vector3f(0.5f, 0.5f, 0.5f));
    VOXCAP_RETURN_IF_ERROR(r.GetColour(n, "colour", field + ".colour", &c));
    look->colour = c;
  }
  VOXCAP_RETURN_IF_ERROR(r.Get(n, "scale_m", field + ".scale_m", &look->scale_m));
  if (!(look->scale_m >= 0.02 && look->scale_m <= 100)) {
    return r.Error(n["scale_m"], field + ".scale_m", "must be in [0.02, 100] m");
  }
  VOXCAP_RETURN_IF_ERROR(r.Get(n, "variation", field + ".variation", &look->variation));
  if (!(look->variation >= 0 && look->variation <= 0.5)) {
    return r.Error(n["variation"], field + ".variation", "must be in [0, 0.5]");
  }
  VOXCAP_RETURN_IF_ERROR(r.Get(n, "texture", field + ".texture", &look->texture));
  if (!look->texture.empty()) {
    const std::string path = Resolve(look->texture, base_dir);
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      return r.Error(n["texture"], field + ".texture", "not a regular file: " + path);
    }
    look->image = cv::imread(path, cv::IMREAD_COLOR);
    if (look->image.empty()) return r.Error(n["texture"], field + ".texture", "cannot read image " + path);
    if (look->image.cols > 8192 || look->image.rows > 8192) {
      return r.Error(n["texture"], field + ".texture", "at most 8192 x 8192 pixels");
    }
  }
  return OkStatus();
}

}  // namespace

std::string DataDir() {
  if (const char* env = std::getenv("VOXCAP_DATA_DIR")) return env;
  return std::string(VOXCAP_SOURCE_DIR) + "/data";
}

Status UseRingOf(int cameras, SceneSpec* scene) {
  if (!scene->ring) return InvalidArgumentError(scene->path + ": camera count needs a ring rig");
  RingSpec ring = *scene->ring;
  ring.cameras = cameras;
  Rig rig = MakeRingRig(ring, scene->seed);
  rig.volume = scene->rig.volume;
  scene->rig = rig;
  scene->ring = ring;
  return OkStatus();
}

Rig MakeRingRig(const RingSpec& ring, uint64_t seed) {
  Rig rig;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-1, 1);
  const double f = 0.5 * ring.width / std::tan(0.5 * ring.hfov_deg * M_PI / 180);
  for (int i = 0; i < ring.cameras; ++i) {
    const double a = 2 * M_PI * i / ring.cameras + M_PI / ring.cameras;
    Camera c;
    c.name = "cam" + std::string(i < 10 ? "0" : "") + std::to_string(i);
    c.width = ring.width;
    c.height = ring.height;
    c.fx = c.fy = f;
    c.cx = 0.5 * ring.width - 0.5;
    c.cy = 0.5 * ring.height - 0.5;
    c.dist = ring.distortion;
    const Eigen::Vector3d centre(ring.radius_m * std::cos(a), ring.radius_m * std::sin(a),
                                 ring.height_m);
    Eigen::Vector3d target = ring.target;
    if (ring.yaw_jitter_deg > 0) {
      const double j = ring.yaw_jitter_deg * M_PI / 180 * jitter(rng);
      target = centre + Eigen::AngleAxisd(j, Eigen::Vector3d::UnitZ()) * (ring.target - centre);
    }
    // OpenCV camera: z forward, x right, y down.
    const Eigen::Vector3d z = (target - centre).normalized();
    const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d world_from_cam;
    world_from_cam << x, y, z;
    c.cam_from_world.linear() = world_from_cam.transpose();
    c.cam_from_world.translation() = -world_from_cam.transpose() * centre;
    rig.cameras.push_back(c);
  }
  return rig;
}

namespace {

StatusOr<SceneSpec> ParseSceneUnguarded(const std::string& text, const std::string& name,
                                        const std::string& base_dir) {
  Reader r(name);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    return InvalidArgumentError(name + ":" + std::to_string(e.mark.line + 1) +
                                ": YAML syntax error: " + e.msg);
  }
  if (!root.IsMap()) return InvalidArgumentError(name + ": a scene must be a YAML mapping");
  SceneSpec s;
  s.path = name;
  VOXCAP_RETURN_IF_ERROR(r.Get(root, "name", "name", &s.name));
  VOXCAP_RETURN_IF_ERROR(r.Get(root, "seed", "seed", &s.seed));
  VOXCAP_RETURN_IF_ERROR(r.Get(root, "fps", "fps", &s.fps));
  if (!(s.fps > 0 && s.fps <= 1000)) return r.Error(root["fps"], "fps", "must be in (0, 1000]");
  if (root["frames"].IsDefined() && root["duration_s"].IsDefined()) {
    return r.Error(root["frames"], "frames", "give frames or duration_s, not both");
  }
  VOXCAP_RETURN_IF_ERROR(r.Get(root, "frames", "frames", &s.num_frames));
  if (root["duration_s"].IsDefined()) {
    double d = 0;
    VOXCAP_RETURN_IF_ERROR(r.Get(root, "duration_s", "duration_s", &d));
    if (!DoubleToInt(std::round(d * s.fps), 1, 1000000, &s.num_frames)) {
      return r.Error(root["duration_s"], "duration_s", "must give 1..1000000 frames at this fps");
    }
  }
  if (s.num_frames < 1 || s.num_frames > 1000000) {
    return r.Error(root["frames"], "frames", "must be between 1 and 1000000");
  }
  VOXCAP_RETURN_IF_ERROR(
      r.Get(root, "background_frames", "background_frames", &s.num_background_frames));
  if (s.num_background_frames < 0 || s.num_background_frames > 10000) {
    return r.Error(root["background_frames"], "background_frames", "must be 0..10000");
  }

  // A background plate brings its own rig (read here; the footage is read by the studio).
  const YAML::Node room = root["room"];
  if (room.IsMap() && room["plate"].IsDefined()) {
    VOXCAP_RETURN_IF_ERROR(r.Get(room, "plate", "room.plate", &s.room.plate));
    s.room.plate = Resolve(s.room.plate, base_dir);
  }
  std::unique_ptr<Dataset> plate;
  if (!s.room.plate.empty()) {
    StatusOr<std::unique_ptr<Dataset>> d = Dataset::Open(s.room.plate);
    if (!d.ok()) return r.Error(room["plate"], "room.plate", d.status().message());
    if ((*d)->num_background_frames() < 1) {
      return r.Error(room["plate"], "room.plate", "the dataset has no background (empty-room) frames");
    }
    plate = std::move(*d);
  }

  // Rig: a file, or a generated ring (or the plate's).
  const YAML::Node rig = root["rig"];
  if (plate && !rig.IsDefined()) {
    s.rig = plate->rig();
  } else if (!rig.IsMap()) {
    return r.Error(rig, "rig", "missing: give rig.file or rig.ring");
  } else if (plate) {
    return r.Error(rig, "rig", "a background plate brings its rig: leave rig out");
  } else if (rig["file"].IsDefined()) {
    std::string file;
    VOXCAP_RETURN_IF_ERROR(r.Get(rig, "file", "rig.file", &file));
    VOXCAP_ASSIGN_OR_RETURN(s.rig, ReadRig(Resolve(file, base_dir)));
  } else if (rig["ring"].IsDefined()) {
    const YAML::Node n = rig["ring"];
    RingSpec ring;
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "cameras", "rig.ring.cameras", &ring.cameras));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "radius_m", "rig.ring.radius_m", &ring.radius_m));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "height_m", "rig.ring.height_m", &ring.height_m));
    VOXCAP_RETURN_IF_ERROR(r.GetVec<3>(n, "target", "rig.ring.target", &ring.target));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "width", "rig.ring.width", &ring.width));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "height", "rig.ring.height", &ring.height));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "hfov_deg", "rig.ring.hfov_deg", &ring.hfov_deg));
    VOXCAP_RETURN_IF_ERROR(
        r.Get(n, "yaw_jitter_deg", "rig.ring.yaw_jitter_deg", &ring.yaw_jitter_deg));
    if (n["distortion"].IsDefined()) {
      Eigen::Matrix<double, 5, 1> d = Eigen::Matrix<double, 5, 1>::Zero();
      VOXCAP_RETURN_IF_ERROR(r.GetVec<5>(n, "distortion", "rig.ring.distortion", &d));
      for (int i = 0; i < 5; ++i) ring.distortion[i] = d[i];
    }
    if (ring.cameras < 1 || ring.cameras > 64) {
      return r.Error(n["cameras"], "rig.ring.cameras", "must be 1..64");
    }
    if (ring.width < 16 || ring.height < 16 || ring.width > 8192 || ring.height > 8192) {
      return r.Error(n, "rig.ring.width/height", "image size must be 16..8192 pixels");
    }
    if (!(ring.hfov_deg > 5 && ring.hfov_deg < 170)) {
      return r.Error(n["hfov_deg"], "rig.ring.hfov_deg", "must be in (5, 170)");
    }
    if (!(ring.radius_m > 0.5)) return r.Error(n["radius_m"], "rig.ring.radius_m", "must be > 0.5");
    s.ring = ring;
    s.rig = MakeRingRig(ring, s.seed);
  } else {
    return r.Error(rig, "rig", "give rig.file or rig.ring");
  }

  // Volume: from the scene, else from the rig file, else a default box.
  const YAML::Node vol = root["volume"];
  if (vol.IsDefined()) {
    Volume v;
    VOXCAP_RETURN_IF_ERROR(r.GetVec<3>(vol, "min_corner", "volume.min_corner", &v.min_corner));
    VOXCAP_RETURN_IF_ERROR(r.Get(vol, "voxel_size_m", "volume.voxel_size_m", &v.voxel_size));
    if (!(v.voxel_size > 0) || !std::isfinite(v.voxel_size)) {
      return r.Error(vol["voxel_size_m"], "volume.voxel_size_m", "must be a positive number of metres");
    }
    if (vol["dims"].IsDefined()) {
      Eigen::Vector3d d;
      VOXCAP_RETURN_IF_ERROR(r.GetVec<3>(vol, "dims", "volume.dims", &d));
      for (int i = 0; i < 3; ++i) {
        if (!DoubleToInt(std::round(d[i]), 1, kMaxDim, &v.dims[i])) {
          return r.Error(vol["dims"], "volume.dims", "each must be 1.." + std::to_string(kMaxDim));
        }
      }
    } else if (vol["max_corner"].IsDefined()) {
      Eigen::Vector3d mx;
      VOXCAP_RETURN_IF_ERROR(r.GetVec<3>(vol, "max_corner", "volume.max_corner", &mx));
      for (int i = 0; i < 3; ++i) {
        const double n = std::ceil((mx[i] - v.min_corner[i]) / v.voxel_size);
        if (!DoubleToInt(n, 1, kMaxDim, &v.dims[i])) {
          return r.Error(vol["max_corner"], "volume.max_corner",
                         "must lie above min_corner, within " + std::to_string(kMaxDim) + " voxels");
        }
      }
    } else {
      return r.Error(vol, "volume", "give dims or max_corner");
    }
    Status st = v.Check();
    if (!st.ok()) return st.WithPrefix(name);
    s.rig.volume = v;
  } else if (!s.rig.volume) {
    s.rig.volume = Volume{{-2, -2, 0}, 0.03, {134, 134, 70}};
  }

  if (room.IsDefined()) {
    VOXCAP_RETURN_IF_ERROR(
        OnlyKeys(r, room, "room", {"size", "look", "floor", "walls", "posters_m", "plate"}));
    VOXCAP_RETURN_IF_ERROR(r.GetVec<3>(room, "size", "room.size", &s.room_size));
    if (plate) {
      for (const char* k : {"look", "floor", "walls", "posters_m"}) {
        if (room[k].IsDefined()) {
          return r.Error(room[k], std::string("room.") + k, "a background plate is the room: leave it out");
        }
      }
    }
    std::string look;
    VOXCAP_RETURN_IF_ERROR(r.Get(room, "look", "room.look", &look));
    if (!look.empty()) {
      StatusOr<RoomLook> preset = RoomPreset(look);
      if (!preset.ok()) return r.Error(room["look"], "room.look", preset.status().message());
      s.room = std::move(*preset);
    }
    VOXCAP_RETURN_IF_ERROR(ReadSurface(r, room["floor"], "room.floor", base_dir, &s.room.floor));
    VOXCAP_RETURN_IF_ERROR(ReadSurface(r, room["walls"], "room.walls", base_dir, &s.room.walls));
    VOXCAP_RETURN_IF_ERROR(r.Get(room, "posters_m", "room.posters_m", &s.room.poster_spacing_m));
    if (!(s.room.poster_spacing_m == 0 || (s.room.poster_spacing_m >= 0.5 && s.room.poster_spacing_m <= 100))) {
      return r.Error(room["posters_m"], "room.posters_m", "must be 0 (none) or in [0.5, 100] m");
    }
  }
  if (s.ring && !(room.IsDefined() && room["size"].IsDefined())) {
    const double side = 2 * s.ring->radius_m + 2.0;
    s.room_size = {side, side, std::max(3.2, s.ring->height_m + 0.6)};
  }
  if ((s.room_size.array() < 1).any()) return r.Error(room, "room.size", "must be >= 1 m");

  const YAML::Node people = root["people"];
  if (people.IsDefined() && !people.IsSequence()) {
    return r.Error(people, "people", "must be a list");
  }
  for (size_t i = 0; people.IsDefined() && i < people.size(); ++i) {
    const YAML::Node n = people[i];
    const std::string f = "people[" + std::to_string(i) + "].";
    PersonSpec p;
    p.name = "person" + std::to_string(i + 1);
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "name", f + "name", &p.name));
    std::string bvh;
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "bvh", f + "bvh", &bvh));
    if (bvh.empty()) return r.Error(n, f + "bvh", "missing");
    p.bvh = Resolve(bvh, base_dir);
    if (!fs::exists(p.bvh)) return r.Error(n["bvh"], f + "bvh", "file not found: " + p.bvh);
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "unit_m", f + "unit_m", &p.mocap.unit_m));
    Eigen::Vector2d pos = p.position;
    VOXCAP_RETURN_IF_ERROR(r.GetVec<2>(n, "position", f + "position", &pos));
    p.position = pos;
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "heading_deg", f + "heading_deg", &p.heading_deg));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "time_offset_s", f + "time_offset_s", &p.time_offset_s));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "speed", f + "speed", &p.speed));
    if (!(p.speed > 0 && p.speed < 100)) return r.Error(n["speed"], f + "speed", "must be > 0");
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "loop", f + "loop", &p.loop));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "keep_world", f + "keep_world", &p.keep_world));
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "elevation_m", f + "elevation_m", &p.elevation_m));
    if (!(std::abs(p.elevation_m) <= 3)) {
      return r.Error(n["elevation_m"], f + "elevation_m", "must be within +-3 m");
    }
    std::string build = "average";
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "build", f + "build", &build));
    StatusOr<Build> b = ParseBuild(build);
    if (!b.ok()) return r.Error(n["build"], f + "build", b.status().message());
    p.build = *b;
    VOXCAP_RETURN_IF_ERROR(r.Get(n, "height_m", f + "height_m", &p.height_m));
    if (p.height_m != 0 && !(p.height_m > 0.8 && p.height_m < 2.5)) {
      return r.Error(n["height_m"], f + "height_m", "must be 0 (clip height) or 0.8..2.5 m");
    }
    if (n["present"].IsDefined()) {
      Eigen::Vector2d pr;
      VOXCAP_RETURN_IF_ERROR(r.GetVec<2>(n, "present", f + "present", &pr));
      p.enter_s = pr[0];
      p.leave_s = pr[1];
    }
    const YAML::Node c = n["clothing"];
    if (c.IsDefined()) {
      VOXCAP_RETURN_IF_ERROR(r.GetColour(c, "skin", f + "clothing.skin", &p.clothing.skin));
      VOXCAP_RETURN_IF_ERROR(r.GetColour(c, "hair", f + "clothing.hair", &p.clothing.hair));
      VOXCAP_RETURN_IF_ERROR(r.GetColour(c, "shirt", f + "clothing.shirt", &p.clothing.shirt));
      VOXCAP_RETURN_IF_ERROR(r.GetColour(c, "pants", f + "clothing.pants", &p.clothing.pants));
      VOXCAP_RETURN_IF_ERROR(r.GetColour(c, "shoes", f + "clothing.shoes", &p.clothing.shoes));
      VOXCAP_RETURN_IF_ERROR(
          r.Get(c, "long_sleeves", f + "clothing.long_sleeves", &p.clothing.long_sleeves));
    }
    s.people.push_back(std::move(p));
  }
  if (s.people.size() > 250) return r.Error(people, "people", "at most 250 people");

  const YAML::Node light = root["lighting"];
  if (light.IsDefined()) {
    VOXCAP_RETURN_IF_ERROR(r.Get(light, "drift", "lighting.drift", &s.light_drift));
    VOXCAP_RETURN_IF_ERROR(r.Get(light, "period_s", "lighting.period_s", &s.light_period_s));
    VOXCAP_RETURN_IF_ERROR(r.GetVec<3>(light, "direction", "lighting.direction", &s.light_dir));
    VOXCAP_RETURN_IF_ERROR(r.Get(light, "ambient", "lighting.ambient", &s.ambient));
  }
  if (!(s.light_drift >= 0 && s.light_drift < 0.9)) {
    return r.Error(light["drift"], "lighting.drift", "must be in [0, 0.9)");
  }
  if (!(s.light_period_s > 0)) return r.Error(light, "lighting.period_s", "must be > 0");
  if (!(s.light_dir.z() < -0.1)) {
    return r.Error(light, "lighting.direction", "the light must shine downwards (z < 0)");
  }
  s.light_dir.normalize();
  const YAML::Node shadows = root["shadows"];
  if (shadows.IsDefined()) {
    VOXCAP_RETURN_IF_ERROR(r.Get(shadows, "strength", "shadows.strength", &s.shadow_strength));
    VOXCAP_RETURN_IF_ERROR(r.Get(shadows, "softness_m", "shadows.softness_m",
                                 &s.shadow_softness_m));
  }
  if (!(s.shadow_strength >= 0 && s.shadow_strength <= 1)) {
    return r.Error(shadows["strength"], "shadows.strength", "must be in [0, 1]");
  }
  VOXCAP_RETURN_IF_ERROR(r.Get(root, "noise_sigma", "noise_sigma", &s.noise_sigma));
  if (!(s.noise_sigma >= 0 && s.noise_sigma < 64)) {
    return r.Error(root["noise_sigma"], "noise_sigma", "must be in [0, 64)");
  }
  VOXCAP_RETURN_IF_ERROR(r.Get(root, "jpeg_quality", "jpeg_quality", &s.jpeg_quality));
  if (s.jpeg_quality < 1 || s.jpeg_quality > 100) {
    return r.Error(root["jpeg_quality"], "jpeg_quality", "must be 1..100");
  }
  for (const auto& kv : root) {
    static const char* kKnown[] = {"name",   "seed",    "fps",      "frames",     "duration_s",
                                   "background_frames", "rig", "volume", "room", "people",
                                   "lighting", "shadows", "noise_sigma", "jpeg_quality"};
    const std::string key = kv.first.as<std::string>();
    bool known = false;
    for (const char* k : kKnown) known |= key == k;
    if (!known) return r.Error(kv.first, key, "unknown scene field");
  }
  return s;
}

}  // namespace

StatusOr<SceneSpec> ParseScene(const std::string& text, const std::string& name,
                               const std::string& base_dir) {
  // yaml-cpp throws from places the field readers cannot guard (a subscript
  // on a scalar where a mapping was expected): no input escapes as one.
  try {
    return ParseSceneUnguarded(text, name, base_dir);
  } catch (const YAML::Exception& e) {
    return InvalidArgumentError(name + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  } catch (const std::exception& e) {
    return InvalidArgumentError(name + ": " + e.what());
  }
}

StatusOr<SceneSpec> LoadScene(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFoundError(path + ": cannot open scene file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseScene(ss.str(), path, fs::path(path).parent_path().string());
}

}  // namespace voxcap
