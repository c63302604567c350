#include "sim/codebook_builder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <random>

#include <opencv2/imgproc.hpp>
#include <tbb/parallel_for.h>

#include "pipeline/pose/ann.h"
#include "sim/scene.h"

namespace voxcap {

BodyPoints CanonicalPose(const BodyPoints& p, double clip_height_m, double reference_height_m) {
  const Eigen::Vector3d f = FacingDirection(p);
  const double yaw = std::atan2(f.y(), f.x());
  const Eigen::Matrix3d r = Eigen::AngleAxisd(-yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const double s = clip_height_m > 0 ? reference_height_m / clip_height_m : 1.0;
  const Eigen::Vector3d origin(p[kPelvis].x(), p[kPelvis].y(), 0);
  BodyPoints out;
  for (int i = 0; i < kNumBodyPoints; ++i) out[i] = s * (r * (p[i] - origin));
  return out;
}

BodyPoints MirrorPose(const BodyPoints& p) {
  auto mirror = [](int i) {
    if (i < kNumJoints) return JointMirror(i);
    switch (i) {
      case kLToe: return static_cast<int>(kRToe);
      case kRToe: return static_cast<int>(kLToe);
      case kLHandTip: return static_cast<int>(kRHandTip);
      case kRHandTip: return static_cast<int>(kLHandTip);
      default: return i;
    }
  };
  BodyPoints out;
  for (int i = 0; i < kNumBodyPoints; ++i) {
    out[mirror(i)] = p[i];
    out[mirror(i)].y() = -p[i].y();
  }
  return out;
}

namespace {

struct Grid {
  Eigen::Vector3f origin;  // centre of voxel (0,0,0)
  int nx = 0, ny = 0, nz = 0;
  float voxel = 0;
  std::vector<uint8_t> occ;
  Eigen::Vector3f Centre(int x, int y, int z) const {
    return origin + voxel * Eigen::Vector3f(x, y, z);
  }
};

Grid BodyGrid(const std::vector<Capsule>& body, float voxel, const Eigen::Vector3f& offset,
              float margin) {
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e9f), hi = -lo;
  for (const Capsule& c : body) {
    lo = lo.cwiseMin(c.a.cwiseMin(c.b) - Eigen::Vector3f::Constant(c.radius));
    hi = hi.cwiseMax(c.a.cwiseMax(c.b) + Eigen::Vector3f::Constant(c.radius));
  }
  lo -= Eigen::Vector3f::Constant(margin);
  hi += Eigen::Vector3f::Constant(margin);
  Grid g;
  g.voxel = voxel;
  // Grid points at offset + k * voxel.
  for (int a = 0; a < 3; ++a) lo[a] = offset[a] + voxel * std::floor((lo[a] - offset[a]) / voxel);
  g.origin = lo;
  g.nx = static_cast<int>(std::ceil((hi.x() - lo.x()) / voxel)) + 1;
  g.ny = static_cast<int>(std::ceil((hi.y() - lo.y()) / voxel)) + 1;
  g.nz = static_cast<int>(std::ceil((hi.z() - lo.z()) / voxel)) + 1;
  g.occ.assign(size_t(g.nx) * g.ny * g.nz, 0);
  return g;
}

void FillSolid(const std::vector<Capsule>& body, Grid* g) {
  // Per capsule, only the voxels of its bounding box are tested.
  for (const Capsule& c : body) {
    const Eigen::Vector3f lo = c.a.cwiseMin(c.b) - Eigen::Vector3f::Constant(c.radius);
    const Eigen::Vector3f hi = c.a.cwiseMax(c.b) + Eigen::Vector3f::Constant(c.radius);
    const Eigen::Vector3i i0 = ((lo - g->origin) / g->voxel).array().ceil().cast<int>().max(0);
    const Eigen::Vector3i i1 = ((hi - g->origin) / g->voxel)
                                   .array()
                                   .floor()
                                   .cast<int>()
                                   .min(Eigen::Array3i(g->nx - 1, g->ny - 1, g->nz - 1));
    for (int z = i0.z(); z <= i1.z(); ++z)
      for (int y = i0.y(); y <= i1.y(); ++y)
        for (int x = i0.x(); x <= i1.x(); ++x) {
          uint8_t& o = g->occ[(size_t(z) * g->ny + y) * g->nx + x];
          if (!o && CapsuleDepth(c, g->Centre(x, y, z)) > 0) o = 1;
        }
  }
}

std::vector<Eigen::Vector3f> Points(const Grid& g) {
  std::vector<Eigen::Vector3f> out;
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x)
        if (g.occ[(size_t(z) * g.ny + y) * g.nx + x]) out.push_back(g.Centre(x, y, z));
  return out;
}

}  // namespace

std::vector<Eigen::Vector3f> VoxelizeBody(const std::vector<Capsule>& body, float voxel_size_m,
                                          const Eigen::Vector3f& offset) {
  Grid g = BodyGrid(body, voxel_size_m, offset, 0);
  FillSolid(body, &g);
  return Points(g);
}

std::vector<Eigen::Vector3f> VoxelizeBodyHull(const std::vector<Capsule>& body,
                                              float voxel_size_m, const Eigen::Vector3f& offset,
                                              int cameras) {
  // The studio's default ring (scenes/two_people.yaml), pinhole, aimed at the
  // body's hips; silhouettes are drawn as the union of spheres along each
  // capsule (exact for a capsule's outline up to perspective).
  RingSpec ring;
  ring.cameras = cameras;
  ring.radius_m = 4.2;
  ring.target = {0, 0, 0.9};
  const Rig rig = MakeRingRig(ring, 1);
  Grid g = BodyGrid(body, voxel_size_m, offset, 0.2f);  // hulls of one body stay within 0.2 m of it
  FillSolid(body, &g);
  std::vector<cv::Mat> sil;
  for (const Camera& cam : rig.cameras) {
    cv::Mat m(cam.height, cam.width, CV_8U, cv::Scalar(0));
    for (const Capsule& c : body) {
      const float len = (c.b - c.a).norm();
      const int steps = std::max(1, static_cast<int>(std::ceil(len / (0.5f * c.radius))));
      for (int s = 0; s <= steps; ++s) {
        const Eigen::Vector3d p = (c.a + (c.b - c.a) * (float(s) / steps)).cast<double>();
        const Eigen::Vector3d pc = cam.cam_from_world * p;
        Eigen::Vector2d px;
        if (pc.z() <= 0.1 || !cam.ProjectCam(pc, &px)) continue;
        const double r = cam.fx * c.radius / pc.z();
        cv::circle(m, cv::Point2d(px.x(), px.y()), std::max(1, static_cast<int>(std::lround(r))),
                   cv::Scalar(255), cv::FILLED);
      }
    }
    sil.push_back(m);
  }
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x) {
        uint8_t& o = g.occ[(size_t(z) * g.ny + y) * g.nx + x];
        if (o) continue;
        const Eigen::Vector3d p = g.Centre(x, y, z).cast<double>();
        bool in = true;
        for (size_t c = 0; c < rig.cameras.size() && in; ++c) {
          Eigen::Vector2d px;
          if (!rig.cameras[c].Project(p, &px) || !rig.cameras[c].InImage(px)) {
            in = false;
            break;
          }
          in = sil[c].at<uint8_t>(static_cast<int>(px.y()), static_cast<int>(px.x())) != 0;
        }
        if (in) o = 1;
      }
  return Points(g);
}

namespace {

struct Sample {
  BodyPoints pose;  // canonical
  int clip = 0;
  int frame = 0;    // sample index within the clip (at sample_fps)
  int sequence = 0; // clip * 2 + mirrored
};

}  // namespace

StatusOr<std::unique_ptr<Codebook>> BuildCodebook(const CodebookBuildOptions& o,
                                                  const BuildProgress& progress,
                                                  CodebookBuildStats* stats) {
  const auto t0 = std::chrono::steady_clock::now();
  if (o.clips.empty()) return InvalidArgumentError("codebook: no clips given");
  if (!(o.sample_fps > 0) || !(o.voxel_size_m > 0.005f) || o.dedup_m < 0 ||
      o.transition_span < 1)
    return InvalidArgumentError("codebook: sample_fps, voxel_size_m (> 5 mm), dedup_m >= 0 and "
                                "transition_span >= 1 are required");
  CodebookInfo info;
  info.voxel_size_m = o.voxel_size_m;
  info.render = o.render;
  const double h0 = info.reference_height_m;

  // The same clips give the same codebook whatever folders they sit in and
  // in whatever order they are named: merging keeps the first of two close
  // poses, and the index is built in entry order, so the order matters (two
  // orders of one 62-clip set moved single clips' errors by up to 86 mm;
  // docs/pose.md). Sorted by file name, then by path.
  std::vector<std::string> paths = o.clips;
  std::sort(paths.begin(), paths.end(), [](const std::string& a, const std::string& b) {
    const std::string fa = std::filesystem::path(a).filename().string();
    const std::string fb = std::filesystem::path(b).filename().string();
    return fa != fb ? fa < fb : a < b;
  });
  // 1. Sample every clip (clips load in parallel).
  std::vector<MocapClip> clips(paths.size());
  std::vector<Status> errors(paths.size());
  tbb::parallel_for(size_t(0), paths.size(), [&](size_t i) {
    StatusOr<MocapClip> c = LoadMocapClip(paths[i], {});
    if (c.ok()) clips[i] = std::move(*c);
    else errors[i] = c.status();
  });
  for (const Status& s : errors) VOXCAP_RETURN_IF_ERROR(s);
  std::vector<Sample> samples;
  for (size_t c = 0; c < clips.size(); ++c) {
    info.clips.push_back(std::filesystem::path(paths[c]).filename().string());
    const int n = static_cast<int>(std::floor(clips[c].Duration() * o.sample_fps)) + 1;
    for (int mirrored = 0; mirrored < (o.mirror ? 2 : 1); ++mirrored)
      for (int f = 0; f < n; ++f) {
        BodyPoints p = CanonicalPose(clips[c].Sample(f / o.sample_fps), clips[c].height_m, h0);
        if (mirrored) p = MirrorPose(p);
        samples.push_back({p, static_cast<int>(c), f, static_cast<int>(2 * c + mirrored)});
      }
    if (progress) progress("sampling", c + 1, clips.size());
  }
  const int64_t ns = static_cast<int64_t>(samples.size());

  // 2. Near-duplicates: nearest kept pose by joint vector (hnswlib), merged
  // when every joint is within dedup_m.
  std::vector<int> entry_of(ns, -1);
  std::vector<int> kept;  // sample index per entry
  {
    constexpr int kDims = kNumJoints * 3;
    AnnIndex index(kDims, ns, AnnOptions{12, 40, 16});
    std::vector<std::pair<float, int64_t>> hits;
    const float d2max = static_cast<float>(o.dedup_m * o.dedup_m);
    std::vector<float> v(kDims);
    for (int64_t i = 0; i < ns; ++i) {
      // Canonical joints (height above the floor included: a posture in the
      // air votes into other height bins than the same posture standing).
      const BodyPoints& p = samples[i].pose;
      for (int j = 0; j < kNumJoints; ++j)
        for (int a = 0; a < 3; ++a) v[j * 3 + a] = static_cast<float>(p[j][a]);
      int match = -1;
      if (o.dedup_m > 0 && !kept.empty()) {
        index.Search(v.data(), 3, &hits);
        for (const auto& [dist, id] : hits) {
          const int e = static_cast<int>(id);
          const BodyPoints& q = samples[kept[e]].pose;
          float worst = 0;
          for (int j = 0; j < kNumJoints; ++j)
            worst = std::max(worst, static_cast<float>((p[j] - q[j]).squaredNorm()));
          if (worst <= d2max && (match < 0 || e < match)) match = e;
        }
      }
      if (match < 0) {
        match = static_cast<int>(kept.size());
        kept.push_back(static_cast<int>(i));
        index.Add(v.data(), match);
      }
      entry_of[i] = match;
      if (progress && (i % 4096 == 0 || i + 1 == ns)) progress("deduplicating", i + 1, ns);
    }
  }

  // 3. Render and describe every kept pose.
  const int ne = static_cast<int>(kept.size());
  std::vector<CylinderFeature> features(ne);
  std::vector<CanonicalJoints> joints(ne);
  std::atomic<int64_t> rendered{0};
  std::mutex progress_mu;
  tbb::parallel_for(0, ne, [&](int e) {
    const Sample& s = samples[kept[e]];
    std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + e);
    std::uniform_real_distribution<float> u(0, o.voxel_size_m);
    const Eigen::Vector3f offset(u(rng), u(rng), u(rng));
    const std::vector<Capsule> body = BuildBody(s.pose, BodyShape{Build::kAverage, h0});
    std::vector<Eigen::Vector3f> pts;
    if (o.render == CodebookRender::kHull) {
      // A random turn of the body against the ring, undone on the points.
      const float yaw = std::uniform_real_distribution<float>(0, 6.2831853f)(rng);
      const Eigen::Matrix3f r = Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
      std::vector<Capsule> turned = body;
      for (Capsule& c : turned) {
        c.a = r * c.a;
        c.b = r * c.b;
      }
      pts = VoxelizeBodyHull(turned, o.voxel_size_m, offset, o.hull_cameras);
      for (Eigen::Vector3f& p : pts) p = r.transpose() * p;
    } else {
      pts = VoxelizeBody(body, o.voxel_size_m, offset);
    }
    ComputeCylinderFeature(pts, 0.0f, static_cast<float>(h0), &features[e]);
    const Eigen::Vector3f axis(features[e].axis.x(), features[e].axis.y(), 0);
    for (int j = 0; j < kNumJoints; ++j)
      joints[e][j] = (s.pose[j].cast<float>() - axis) / static_cast<float>(h0);
    const int64_t d = ++rendered;
    if (progress && (d % 512 == 0 || d == ne)) {
      std::lock_guard lock(progress_mu);
      progress("rendering", d, ne);
    }
  });

  auto cb = std::make_unique<Codebook>(info);
  for (int e = 0; e < ne; ++e)
    cb->Add(features[e], joints[e], samples[kept[e]].clip, samples[kept[e]].frame);
  for (int64_t i = 0; i < ns; ++i)
    for (int d = 1; d <= o.transition_span && i + d < ns; ++d)
      if (samples[i + d].sequence == samples[i].sequence &&
          entry_of[i] != entry_of[i + d])
        cb->AddTransition(entry_of[i], entry_of[i + d]);
  VOXCAP_RETURN_IF_ERROR(cb->Finalize(o.index, [&](int64_t d, int64_t t) {
    if (progress) progress("indexing", d, t);
  }));
  if (stats) {
    stats->sampled = ns;
    stats->kept = ne;
    stats->seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return cb;
}

}  // namespace voxcap
