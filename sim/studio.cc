#include "sim/studio.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <tbb/parallel_for.h>

#include "io/dataset.h"

namespace voxcap {
namespace {

// ---------- procedural textures (deterministic, no image files needed) ----------

inline uint32_t HashU(int32_t x, int32_t y, uint32_t seed) {
  uint32_t h = static_cast<uint32_t>(x) * 0x8da6b343u ^ static_cast<uint32_t>(y) * 0xd8163841u ^
               seed * 0xcb1ab31fu;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return h;
}
inline float Hash01(int32_t x, int32_t y, uint32_t seed) {
  return (HashU(x, y, seed) & 0xffffff) / 16777216.0f;
}
float ValueNoise(float x, float y, uint32_t seed) {
  const float fx = std::floor(x), fy = std::floor(y);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  float u = x - fx, v = y - fy;
  u = u * u * (3 - 2 * u);
  v = v * v * (3 - 2 * v);
  const float a = Hash01(ix, iy, seed), b = Hash01(ix + 1, iy, seed);
  const float c = Hash01(ix, iy + 1, seed), d = Hash01(ix + 1, iy + 1, seed);
  return (a * (1 - u) + b * u) * (1 - v) + (c * (1 - u) + d * u) * v;
}
float Fbm(float x, float y, uint32_t seed) {
  float sum = 0, amp = 0.5f, f = 1;
  for (int o = 0; o < 4; ++o) {
    sum += amp * ValueNoise(x * f, y * f, seed + o);
    amp *= 0.5f;
    f *= 2.03f;
  }
  return sum;  // ~[0, 0.94]
}

// The texture's colour at surface point (a, b): tiled every scale_m along a
// (and the image's aspect along b), nearest pixel.
Eigen::Vector3f TextureAt(const SurfaceLook& look, float a, float b) {
  const cv::Mat& img = look.image;
  const float w = static_cast<float>(look.scale_m);
  const float h = w * static_cast<float>(img.rows) / static_cast<float>(img.cols);
  const float fu = a / w - std::floor(a / w), fv = b / h - std::floor(b / h);
  const int x = std::min(img.cols - 1, static_cast<int>(fu * img.cols));
  const int y = std::min(img.rows - 1, static_cast<int>((1 - fv) * img.rows));
  const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
  return Eigen::Vector3f(p[2], p[1], p[0]) / 255.0f;
}

// A surface's albedo at (a, b) from its pattern around `base`; `seam` is the
// colour of grout and board joints, `seed` varies the noise between surfaces.
Eigen::Vector3f PatternAt(const SurfaceLook& look, const Eigen::Vector3f& base, const Eigen::Vector3f& seam,
                          float a, float b, uint32_t seed) {
  if (!look.image.empty()) return TextureAt(look, a, b);
  const float v = static_cast<float>(look.variation);
  const float size = static_cast<float>(look.scale_m);
  if (look.pattern == "tiles") {
    // Square tiles with grout lines, a tint per tile and a fine mottle.
    const float tx = a / size, ty = b / size;
    const int ix = static_cast<int>(std::floor(tx)), iy = static_cast<int>(std::floor(ty));
    const float gx = std::min(tx - ix, ix + 1 - tx) * size, gy = std::min(ty - iy, iy + 1 - ty) * size;
    if (gx < 0.006f || gy < 0.006f) return seam;
    const float tint = (1 - v) + 2 * v * Hash01(ix, iy, 17 + seed);
    const float mottle = 0.85f + 0.3f * Fbm(a * 12, b * 12, 5 + seed);
    return base * tint * mottle;
  }
  if (look.pattern == "planks") {
    // Boards a sixth of their length wide, rows staggered, a tint per board
    // and grain along it.
    const float width = size / 6;
    const int row = static_cast<int>(std::floor(b / width));
    const float shifted = a + size * Hash01(row, 3, seed);
    const int col = static_cast<int>(std::floor(shifted / size));
    const float along = std::min(shifted / size - col, col + 1 - shifted / size) * size;
    const float across = std::min(b / width - row, row + 1 - b / width) * width;
    if (along < 0.004f || across < 0.003f) return seam;
    const float tint = (1 - v) + 2 * v * Hash01(col, row, 23 + seed);
    const float grain = 0.85f + 0.3f * Fbm(a * 2.5f, b * 60, 9 + seed);
    return base * tint * grain;
  }
  if (look.pattern == "carpet") {
    // Pile speckle at 4 mm with a soft mottle; no seams.
    const float speckle = (1 - v) + 2 * v * Hash01(static_cast<int>(std::floor(a / 0.004f)),
                                                   static_cast<int>(std::floor(b / 0.004f)), 31 + seed);
    return base * speckle * (0.92f + 0.16f * Fbm(a * 3, b * 3, 11 + seed));
  }
  // plain: paint with a broad mottle.
  return base * ((1 - v) + 2 * v * Fbm(a * 6, b * 6, 40 + seed));
}

Eigen::Vector3f FloorAlbedo(const RoomLook& room, float x, float y) {
  // The default is neutral grey stone: a capture room is chosen to contrast
  // with skin and clothing (scenes may make it otherwise: room.look).
  const Eigen::Vector3f base = room.floor.colour.value_or(Eigen::Vector3f(0.50f, 0.50f, 0.53f));
  const Eigen::Vector3f seam = room.floor.colour ? Eigen::Vector3f(0.6f * base) : Eigen::Vector3f(0.30f, 0.29f, 0.27f);
  return PatternAt(room.floor, base, seam, x, y, 0);
}

Eigen::Vector3f WallAlbedo(const RoomLook& room, int wall, float u, float z) {
  static const Eigen::Vector3f kPaint[4] = {
      {0.62f, 0.68f, 0.66f}, {0.66f, 0.68f, 0.72f}, {0.60f, 0.65f, 0.74f}, {0.70f, 0.71f, 0.72f}};
  if (z < 0.12f) return {0.25f, 0.18f, 0.12f};  // baseboard
  if (std::abs(z - 1.0f) < 0.025f) return {0.45f, 0.36f, 0.28f};  // chair rail
  // Posters: one every poster_spacing_m along the wall, each its own colour
  // and pattern (0.75 m wide at the default 2.1 m spacing, narrower when closer).
  const float period = static_cast<float>(room.poster_spacing_m);
  if (period > 0) {
    const float k = std::min(1.0f, period / 2.1f);
    const int n = static_cast<int>(std::floor(u / period));
    const float lu = u - n * period;
    const float left = 0.5f * k, right = 1.25f * k;
    if (lu > left && lu < right && z > 1.25f && z < 2.0f) {
      const uint32_t h = HashU(n, wall, 99);
      Eigen::Vector3f c(0.2f + 0.6f * ((h & 255) / 255.f), 0.2f + 0.6f * (((h >> 8) & 255) / 255.f),
                        0.2f + 0.6f * (((h >> 16) & 255) / 255.f));
      const bool stripe = static_cast<int>(std::floor((z - 1.25f) / 0.09f)) % 2 == 0;
      if (lu < left + 0.04f || lu > right - 0.04f || z < 1.29f || z > 1.96f) return {0.9f, 0.9f, 0.88f};  // frame
      return stripe ? c : Eigen::Vector3f(0.85f * c.y(), 0.85f * c.z(), 0.85f * c.x());
    }
  }
  const Eigen::Vector3f base = room.walls.colour.value_or(kPaint[wall & 3]);
  return PatternAt(room.walls, base, 0.6f * base, u, z, static_cast<uint32_t>(wall));
}

// Standard normal samples; noise indexes this with a fast RNG (a Box-Muller per
// pixel and channel would cost more than the rest of the render).
const std::vector<float>& GaussTable() {
  static const std::vector<float> table = [] {
    std::mt19937 rng(12345);
    std::normal_distribution<float> n(0, 1);
    std::vector<float> t(1 << 16);
    for (float& v : t) v = n(rng);
    return t;
  }();
  return table;
}

inline uint64_t SplitMix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

inline float Smoothstep(float e0, float e1, float x) {
  const float t = std::clamp((x - e0) / (e1 - e0), 0.0f, 1.0f);
  return t * t * (3 - 2 * t);
}

float SegmentDistance2D(const Eigen::Vector2f& p, const Eigen::Vector2f& a,
                        const Eigen::Vector2f& b) {
  const Eigen::Vector2f ab = b - a;
  const float l2 = ab.squaredNorm();
  const float t = l2 > 0 ? std::clamp((p - a).dot(ab) / l2, 0.0f, 1.0f) : 0.0f;
  return (p - (a + t * ab)).norm();
}

}  // namespace

// Bilinear between the cell centres: a nearest-cell lookup drew the
// penumbra as a staircase of 2 cm steps, which real shadows do not have.
float FloorShadow::At(float x, float y) const {
  if (nx <= 0 || ny <= 0) return 1.0f;
  const float fx = (x - origin.x()) / cell - 0.5f, fy = (y - origin.y()) / cell - 0.5f;
  if (!(fx > -1.0f && fy > -1.0f && fx < nx && fy < ny)) return 1.0f;
  const int i0 = static_cast<int>(std::floor(fx)), j0 = static_cast<int>(std::floor(fy));
  const float u = fx - i0, v = fy - j0;
  auto at = [&](int i, int j) {
    return (i < 0 || j < 0 || i >= nx || j >= ny) ? 1.0f : shade[static_cast<size_t>(j) * nx + i];
  };
  return (at(i0, j0) * (1 - u) + at(i0 + 1, j0) * u) * (1 - v) +
         (at(i0, j0 + 1) * (1 - u) + at(i0 + 1, j0 + 1) * u) * v;
}

// Everything about one camera that does not change between frames.
struct Studio::ViewCache {
  int w = 0, h = 0;
  Eigen::Vector3f centre;
  std::vector<Eigen::Vector3f> rays;       // unit world direction per pixel
  std::vector<Eigen::Vector3f> base;       // lit room colour per pixel (before gain)
  std::vector<Eigen::Vector2f> floor_xy;   // floor point per pixel; NaN if not floor
};

Studio::~Studio() = default;

StatusOr<std::unique_ptr<Studio>> Studio::Create(const SceneSpec& scene) {
  std::unique_ptr<Studio> s(new Studio());
  s->scene_ = scene;
  VOXCAP_RETURN_IF_ERROR(scene.rig.Check().WithPrefix(scene.path + ": rig"));
  if (!scene.rig.volume) return InvalidArgumentError(scene.path + ": no volume");
  for (const PersonSpec& p : scene.people) {
    StatusOr<MocapClip> clip = LoadMocapClip(p.bvh, p.mocap);
    if (!clip.ok()) return clip.status().WithPrefix(scene.path + ": person '" + p.name + "'");
    s->clips_.push_back(std::move(*clip));
  }
  for (size_t i = 0; i < scene.people.size(); ++i) {
    const PersonSpec& p = scene.people[i];
    const MocapClip& clip = s->clips_[i];
    double t0 = p.time_offset_s;
    if (p.loop && clip.Duration() > 0) t0 = std::fmod(std::fmod(t0, clip.Duration()) + clip.Duration(), clip.Duration());
    const BodyPoints b0 = clip.Sample(t0);
    const Eigen::Vector3d f0 = FacingDirection(b0);
    const double scale = p.height_m > 0 ? p.height_m / clip.height_m : 1.0;
    Eigen::Affine3d t = Eigen::Affine3d::Identity();
    t.translate(Eigen::Vector3d(0, 0, p.elevation_m));
    if (p.keep_world) {
      // Shift, turn about the origin, rescale about the first pelvis position.
      const Eigen::Vector3d pelvis(b0[kPelvis].x(), b0[kPelvis].y(), 0);
      t.translate(Eigen::Vector3d(p.position.x(), p.position.y(), 0));
      t.rotate(Eigen::AngleAxisd(p.heading_deg * M_PI / 180, Eigen::Vector3d::UnitZ()));
      t.translate(pelvis);
      t.scale(scale);
      t.translate(-pelvis);
    } else {
      const double yaw = p.heading_deg * M_PI / 180 - std::atan2(f0.y(), f0.x());
      t.translate(Eigen::Vector3d(p.position.x(), p.position.y(), 0));
      t.rotate(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
      t.scale(scale);
      t.translate(Eigen::Vector3d(-b0[kPelvis].x(), -b0[kPelvis].y(), 0));
    }
    s->placement_.push_back(t);
    s->scale_.push_back(scale);
  }

  if (!scene.room.plate.empty()) {
    VOXCAP_RETURN_IF_ERROR(s->LoadPlate().WithPrefix(scene.path + ": room.plate"));
  }
  // Static room per view: ray per pixel (lens distortion included), first hit
  // with the room box, its texture and its light.
  const Eigen::Vector3f light = scene.light_dir.cast<float>();
  const float ambient = static_cast<float>(scene.ambient);
  const float hx = static_cast<float>(scene.room_size.x() / 2);
  const float hy = static_cast<float>(scene.room_size.y() / 2);
  const float hz = static_cast<float>(scene.room_size.z());
  for (const Camera& cam : scene.rig.cameras) {
    auto vc = std::make_unique<ViewCache>();
    vc->w = cam.width;
    vc->h = cam.height;
    vc->centre = cam.CenterWorld().cast<float>();
    const size_t n = static_cast<size_t>(cam.width) * cam.height;
    vc->rays.resize(n);
    vc->base.resize(n);
    vc->floor_xy.resize(n);
    const Eigen::Vector3f o = vc->centre;
    tbb::parallel_for(0, cam.height, [&](int y) {
      for (int x = 0; x < cam.width; ++x) {
        const size_t i = static_cast<size_t>(y) * cam.width + x;
        const Eigen::Vector3f d = cam.RayWorld(Eigen::Vector2d(x, y)).cast<float>();
        vc->rays[i] = d;
        vc->floor_xy[i] = Eigen::Vector2f(NAN, NAN);
        // Nearest of the six faces whose hit point lies on the face.
        float best = std::numeric_limits<float>::infinity();
        int face = -1;
        const float planes[6] = {0, hz, -hx, hx, -hy, hy};
        const int axis[6] = {2, 2, 0, 0, 1, 1};
        for (int f = 0; f < 6; ++f) {
          const float dd = d[axis[f]];
          if (std::abs(dd) < 1e-9f) continue;
          const float t = (planes[f] - o[axis[f]]) / dd;
          if (!(t > 1e-4f) || t >= best) continue;
          const Eigen::Vector3f p = o + t * d;
          if (std::abs(p.x()) > hx + 1e-3f || std::abs(p.y()) > hy + 1e-3f || p.z() < -1e-3f ||
              p.z() > hz + 1e-3f) {
            continue;
          }
          best = t;
          face = f;
        }
        Eigen::Vector3f colour(0.5f, 0.5f, 0.5f);
        if (face >= 0) {
          const Eigen::Vector3f p = o + best * d;
          if (face == 0) {
            vc->floor_xy[i] = p.head<2>();
            colour = FloorAlbedo(scene.room, p.x(), p.y()) * (ambient + (1 - ambient) * -light.z());
          } else if (face == 1) {
            colour = Eigen::Vector3f(0.80f, 0.80f, 0.78f) * 0.85f;
          } else {
            const int wall = face - 2;
            const float u = axis[face] == 0 ? p.y() : p.x();
            Eigen::Vector3f normal = Eigen::Vector3f::Zero();
            normal[axis[face]] = planes[face] > 0 ? -1.0f : 1.0f;  // into the room
            const float diffuse = std::max(0.0f, -normal.dot(light));
            colour = WallAlbedo(scene.room, wall, u, p.z()) * (ambient + 0.25f + (1 - ambient) * diffuse);
          }
        }
        vc->base[i] = colour;
      }
    });
    s->views_.push_back(std::move(vc));
  }
  return s;
}

Status Studio::LoadPlate() {
  VOXCAP_ASSIGN_OR_RETURN(std::unique_ptr<Dataset> d, Dataset::Open(scene_.room.plate));
  if (d->num_views() != num_views()) {
    return InvalidArgumentError("the plate has " + std::to_string(d->num_views()) + " views, the rig " +
                                std::to_string(num_views()));
  }
  // Only the footage the scene plays is kept (in memory: a few MB a frame set).
  const int wanted = scene_.num_background_frames + scene_.num_frames;
  const int count = std::min(wanted, d->num_background_frames());
  if (count < 1) return InvalidArgumentError("the plate has no background frames");
  plate_.resize(static_cast<size_t>(count));
  for (int k = 0; k < count; ++k) {
    VOXCAP_RETURN_IF_ERROR(d->ReadBackground(k, &plate_[k]));
    for (int v = 0; v < num_views(); ++v) {
      const Camera& cam = scene_.rig.cameras[v];
      const cv::Mat& m = plate_[k][v];
      if (m.type() != CV_8UC3 || m.cols != cam.width || m.rows != cam.height) {
        return InvalidArgumentError("background frame " + std::to_string(k) + " of view " +
                                    std::to_string(v) + " is " + std::to_string(m.cols) + "x" +
                                    std::to_string(m.rows) + ", the camera " + std::to_string(cam.width) +
                                    "x" + std::to_string(cam.height));
      }
    }
  }
  return OkStatus();
}

const cv::Mat& Studio::Plate(int i, int view) const {
  const int n = static_cast<int>(plate_.size());
  int k = 0;
  if (n > 1) {
    const int period = 2 * (n - 1);
    k = i % period;
    if (k < 0) k += period;
    if (k >= n) k = period - k;
  }
  return plate_[static_cast<size_t>(k)][static_cast<size_t>(view)];
}

double Studio::Gain(double t) const {
  return 1.0 + scene_.light_drift * std::sin(2 * M_PI * t / scene_.light_period_s);
}

FrameTruth Studio::Truth(int frame) const {
  FrameTruth truth;
  truth.frame = frame;
  truth.time_s = frame / scene_.fps;
  truth.timestamp_us = std::llround(truth.time_s * 1e6);
  for (size_t i = 0; i < scene_.people.size(); ++i) {
    const PersonSpec& p = scene_.people[i];
    if (truth.time_s < p.enter_s || truth.time_s >= p.leave_s) continue;
    const MocapClip& clip = clips_[i];
    double tc = p.time_offset_s + truth.time_s * p.speed;
    if (p.loop && clip.Duration() > 0) {
      tc = std::fmod(std::fmod(tc, clip.Duration()) + clip.Duration(), clip.Duration());
    }
    PersonTruth person;
    person.id = static_cast<int>(i) + 1;
    const BodyPoints local = clip.Sample(tc);
    for (int k = 0; k < kNumBodyPoints; ++k) person.points[k] = placement_[i] * local[k];
    BodyShape shape;
    shape.build = p.build;
    shape.height_m = clip.height_m * scale_[i];
    person.body = BuildBody(person.points, shape);
    truth.people.push_back(std::move(person));
  }

  // Soft shadows: each capsule projected along the light onto the floor; the
  // penumbra widens and the shadow fades with the capsule's height.
  auto shadow = std::make_shared<FloorShadow>();
  const Eigen::Vector3f light = scene_.light_dir.cast<float>();
  const float soft = static_cast<float>(scene_.shadow_softness_m);
  Eigen::Vector2f lo(1e9f, 1e9f), hi(-1e9f, -1e9f);
  struct Proj {
    Eigen::Vector2f a, b;
    float r, w, strength;
  };
  std::vector<Proj> proj;
  for (const PersonTruth& p : truth.people) {
    for (const Capsule& c : p.body) {
      auto onto_floor = [&](const Eigen::Vector3f& q) -> Eigen::Vector2f {
        return (q - (std::max(q.z(), 0.0f) / light.z()) * light).head<2>();
      };
      const float h = std::max(0.0f, 0.5f * (c.a.z() + c.b.z()));
      Proj pr{onto_floor(c.a), onto_floor(c.b), c.radius, 0.02f + soft * std::min(h, 2.0f) / 2,
              std::exp(-0.35f * h)};
      const float m = pr.r + pr.w;
      lo = lo.cwiseMin(pr.a.cwiseMin(pr.b) - Eigen::Vector2f(m, m));
      hi = hi.cwiseMax(pr.a.cwiseMax(pr.b) + Eigen::Vector2f(m, m));
      proj.push_back(pr);
    }
  }
  if (!proj.empty()) {
    shadow->origin = lo;
    shadow->nx = static_cast<int>(std::ceil((hi.x() - lo.x()) / shadow->cell)) + 1;
    shadow->ny = static_cast<int>(std::ceil((hi.y() - lo.y()) / shadow->cell)) + 1;
    std::vector<float> light_left(static_cast<size_t>(shadow->nx) * shadow->ny, 1.0f);
    for (const Proj& pr : proj) {
      const float m = pr.r + pr.w;
      const Eigen::Vector2f a = pr.a.cwiseMin(pr.b) - Eigen::Vector2f(m, m) - lo;
      const Eigen::Vector2f b = pr.a.cwiseMax(pr.b) + Eigen::Vector2f(m, m) - lo;
      const int i0 = std::max(0, static_cast<int>(a.x() / shadow->cell));
      const int j0 = std::max(0, static_cast<int>(a.y() / shadow->cell));
      const int i1 = std::min(shadow->nx - 1, static_cast<int>(b.x() / shadow->cell) + 1);
      const int j1 = std::min(shadow->ny - 1, static_cast<int>(b.y() / shadow->cell) + 1);
      for (int j = j0; j <= j1; ++j) {
        for (int i = i0; i <= i1; ++i) {
          const Eigen::Vector2f q = lo + Eigen::Vector2f((i + 0.5f) * shadow->cell,
                                                         (j + 0.5f) * shadow->cell);
          const float d = SegmentDistance2D(q, pr.a, pr.b);
          const float occ = (1 - Smoothstep(pr.r - pr.w, pr.r + pr.w, d)) * pr.strength;
          light_left[static_cast<size_t>(j) * shadow->nx + i] *= 1 - occ;
        }
      }
    }
    shadow->shade.resize(light_left.size());
    const float k = static_cast<float>(scene_.shadow_strength);
    for (size_t i = 0; i < light_left.size(); ++i) shadow->shade[i] = 1 - k * (1 - light_left[i]);
  }
  truth.shadow = std::move(shadow);
  return truth;
}

void Studio::RenderView(const FrameTruth& truth, int view, cv::Mat* bgr, cv::Mat* ids) const {
  const uint64_t seed = SplitMix(scene_.seed ^ SplitMix(truth.frame * 131 + view + 1));
  Render(truth, truth.time_s, seed, view, scene_.num_background_frames + truth.frame, bgr, ids);
}

void Studio::RenderBackground(int k, int view, cv::Mat* bgr) const {
  FrameTruth empty;
  empty.frame = -1 - k;
  const double t = -(scene_.num_background_frames - k) / scene_.fps;
  const uint64_t seed = SplitMix(scene_.seed ^ SplitMix(0xb9ull << 40 | (k * 131 + view + 1)));
  Render(empty, t, seed, view, k, bgr, nullptr);
}

void Studio::Render(const FrameTruth& truth, double t, uint64_t noise_seed, int view,
                    int plate_index, cv::Mat* bgr, cv::Mat* ids) const {
  const ViewCache& vc = *views_[view];
  const Camera& cam = scene_.rig.cameras[view];
  const int w = vc.w, h = vc.h;
  bgr->create(h, w, CV_8UC3);
  if (ids) {
    ids->create(h, w, CV_8UC1);
    ids->setTo(0);
  }
  // People: per capsule, rays inside its projected bounding box only.
  thread_local std::vector<float> depth;
  thread_local std::vector<int32_t> hit;  // person << 8 | capsule, -1 = none
  depth.assign(static_cast<size_t>(w) * h, std::numeric_limits<float>::infinity());
  hit.assign(static_cast<size_t>(w) * h, -1);
  for (size_t pi = 0; pi < truth.people.size(); ++pi) {
    const std::vector<Capsule>& body = truth.people[pi].body;
    for (size_t ci = 0; ci < body.size(); ++ci) {
      const Capsule& c = body[ci];
      const Eigen::Vector3f lo = c.a.cwiseMin(c.b).array() - c.radius;
      const Eigen::Vector3f hi = c.a.cwiseMax(c.b).array() + c.radius;
      double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
      bool behind = false, any_front = false;
      // A 3x3x3 lattice on the box: with lens distortion the box's edges bow, so
      // corners alone could miss the outermost pixels.
      for (int k = 0; k < 27; ++k) {
        const Eigen::Vector3f f(0.5f * (k % 3), 0.5f * ((k / 3) % 3), 0.5f * (k / 9));
        const Eigen::Vector3d q = (lo.array() + f.array() * (hi - lo).array()).matrix().cast<double>();
        const Eigen::Vector3d qc = cam.cam_from_world * q;
        if (qc.z() < 0.05) {
          behind = true;
          continue;
        }
        any_front = true;
        Eigen::Vector2d px;
        cam.ProjectCam(qc, &px);
        x0 = std::min(x0, px.x());
        y0 = std::min(y0, px.y());
        x1 = std::max(x1, px.x());
        y1 = std::max(y1, px.y());
      }
      if (!any_front) continue;
      int bx0, by0, bx1, by1;
      if (behind) {
        bx0 = 0, by0 = 0, bx1 = w - 1, by1 = h - 1;
      } else {
        bx0 = std::max(0, static_cast<int>(std::floor(x0)) - 2);
        by0 = std::max(0, static_cast<int>(std::floor(y0)) - 2);
        bx1 = std::min(w - 1, static_cast<int>(std::ceil(x1)) + 2);
        by1 = std::min(h - 1, static_cast<int>(std::ceil(y1)) + 2);
      }
      if (bx0 > bx1 || by0 > by1) continue;
      // Bounding-sphere reject: the screen box of a slanted limb is mostly
      // empty, and one dot product per pixel skips the exact test there.
      const Eigen::Vector3f oc = 0.5f * (c.a + c.b) - vc.centre;
      const float bound = 0.5f * (c.b - c.a).norm() + c.radius;
      const float oc2 = oc.squaredNorm(), bound2 = bound * bound;
      for (int y = by0; y <= by1; ++y) {
        for (int x = bx0; x <= bx1; ++x) {
          const size_t i = static_cast<size_t>(y) * w + x;
          const float along = oc.dot(vc.rays[i]);
          if (oc2 - along * along > bound2) continue;
          const float tt = IntersectCapsule(c, vc.centre, vc.rays[i]);
          if (tt > 0 && tt < depth[i]) {
            depth[i] = tt;
            hit[i] = static_cast<int32_t>(pi << 8 | ci);
          }
        }
      }
    }
  }

  const float gain = static_cast<float>(Gain(t));
  const Eigen::Vector3f light = scene_.light_dir.cast<float>();
  const float ambient = static_cast<float>(scene_.ambient);
  const float sigma = static_cast<float>(scene_.noise_sigma);
  const std::vector<float>& gauss = GaussTable();
  const FloorShadow* shadow = truth.shadow.get();
  // Shadow box in floor coordinates; empty when there is no shadow. NaN floor
  // coordinates (walls, ceiling) fail every comparison.
  float sx0 = 1, sx1 = 0, sy0 = 1, sy1 = 0;
  if (shadow && shadow->nx > 0) {
    sx0 = shadow->origin.x();
    sy0 = shadow->origin.y();
    sx1 = sx0 + shadow->nx * shadow->cell * 0.9999f;
    sy1 = sy0 + shadow->ny * shadow->cell * 0.9999f;
  }
  const cv::Mat* plate = plate_.empty() ? nullptr : &Plate(plate_index, view);
  uint64_t rng = noise_seed | 1;
  for (int y = 0; y < h; ++y) {
    uint8_t* out = bgr->ptr<uint8_t>(y);
    const uint8_t* plate_row = plate ? plate->ptr<uint8_t>(y) : nullptr;
    uint8_t* id_row = ids ? ids->ptr<uint8_t>(y) : nullptr;
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      Eigen::Vector3f c;
      const int32_t hv = hit[i];
      if (hv >= 0) {
        const PersonTruth& person = truth.people[hv >> 8];
        const Capsule& cap = person.body[hv & 255];
        const Eigen::Vector3f p = vc.centre + depth[i] * vc.rays[i];
        const Eigen::Vector3f n = CapsuleNormal(cap, p);
        const float diffuse = std::max(0.0f, -n.dot(light));
        // A faint fabric/skin texture so people are not flat colour.
        const float tex = 0.93f + 0.14f * ValueNoise(p.x() * 40 + p.z() * 7, p.y() * 40 + p.z() * 31,
                                                      static_cast<uint32_t>(person.id));
        c = scene_.people[person.id - 1].clothing.PartColour(cap.part) *
            (ambient + (1 - ambient) * diffuse) * tex;
        if (id_row) id_row[x] = static_cast<uint8_t>(person.id);
      } else {
        // The room: rendered, or the real footage (which has its own noise).
        c = plate_row ? Eigen::Vector3f(plate_row[3 * x + 2], plate_row[3 * x + 1], plate_row[3 * x]) / 255.0f
                      : vc.base[i];
        const Eigen::Vector2f& f = vc.floor_xy[i];
        // Floor pixels outside the shadow's box (most of them) skip the lookup.
        if (f.x() >= sx0 && f.x() < sx1 && f.y() >= sy0 && f.y() < sy1) c *= shadow->At(f.x(), f.y());
      }
      c *= gain * 255.0f;
      if (sigma > 0 && (!plate_row || hv >= 0)) {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        c.x() += sigma * gauss[rng & 0xffff];
        c.y() += sigma * gauss[(rng >> 16) & 0xffff];
        c.z() += sigma * gauss[(rng >> 32) & 0xffff];
      }
      out[3 * x + 0] = static_cast<uint8_t>(std::clamp(c.z() + 0.5f, 0.0f, 255.0f));
      out[3 * x + 1] = static_cast<uint8_t>(std::clamp(c.y() + 0.5f, 0.0f, 255.0f));
      out[3 * x + 2] = static_cast<uint8_t>(std::clamp(c.x() + 0.5f, 0.0f, 255.0f));
    }
  }
}

VoxelTruth Studio::Voxels(const FrameTruth& truth) const {
  const Volume& vol = volume();
  VoxelTruth out;
  out.labels.assign(vol.NumVoxels(), 0);
  out.per_person.resize(truth.people.size());
  thread_local std::vector<float> best;
  best.assign(vol.NumVoxels(), 0.0f);
  const float vs = static_cast<float>(vol.voxel_size);
  const Eigen::Vector3f mn = vol.min_corner.cast<float>();
  for (size_t pi = 0; pi < truth.people.size(); ++pi) {
    for (const Capsule& c : truth.people[pi].body) {
      const Eigen::Vector3f lo = c.a.cwiseMin(c.b).array() - c.radius;
      const Eigen::Vector3f hi = c.a.cwiseMax(c.b).array() + c.radius;
      Eigen::Vector3i i0, i1;
      for (int k = 0; k < 3; ++k) {
        i0[k] = std::max(0, static_cast<int>(std::floor((lo[k] - mn[k]) / vs - 0.5f)));
        i1[k] = std::min(vol.dims[k] - 1, static_cast<int>(std::ceil((hi[k] - mn[k]) / vs - 0.5f)));
      }
      for (int z = i0.z(); z <= i1.z(); ++z) {
        for (int y = i0.y(); y <= i1.y(); ++y) {
          for (int x = i0.x(); x <= i1.x(); ++x) {
            const Eigen::Vector3f p = mn + vs * Eigen::Vector3f(x + 0.5f, y + 0.5f, z + 0.5f);
            const float d = CapsuleDepth(c, p);
            if (d <= 0) continue;
            const int64_t idx = vol.Index(x, y, z);
            if (d > best[idx]) {
              best[idx] = d;
              out.labels[idx] = static_cast<uint8_t>(truth.people[pi].id);
            }
          }
        }
      }
    }
  }
  std::vector<int> index_of_id(256, -1);
  for (size_t pi = 0; pi < truth.people.size(); ++pi) index_of_id[truth.people[pi].id] = pi;
  for (int64_t i = 0; i < vol.NumVoxels(); ++i) {
    if (out.labels[i]) out.per_person[index_of_id[out.labels[i]]].push_back(static_cast<uint32_t>(i));
  }
  return out;
}

}  // namespace voxcap
