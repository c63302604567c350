// Unit tests of the pose stage's parts: the cylindrical feature, the codebook
// file and index, the Viterbi decoder, what the estimator reports of a fit. (The refinement and the builder are
// tested against studio bodies in codebook_test and refine_test.)
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/geometry/test_ring.h"
#include "pipeline/pose/codebook.h"
#include "pipeline/pose/decoder.h"
#include "pipeline/pose/distance_field.h"
#include "pipeline/pose/estimator.h"
#include "pipeline/pose/feature.h"
#include "pipeline/pose/silhouette.h"

namespace voxcap {
namespace {

// The silhouette rays of a voxelized box seen by a camera 3 m away: every
// ray grazes the box (passes within a voxel of its surface, never through
// its middle), the outline is spread round the box, and a view that sees
// nothing gives no ray.
TEST(Silhouette, RaysGrazeTheOutline) {
  const double voxel = 0.03;
  const Eigen::Vector3d lo(-0.2, -0.15, 0.0), hi(0.2, 0.15, 1.2);
  std::vector<Eigen::Vector3d> box;
  for (double z = lo.z() + voxel / 2; z < hi.z(); z += voxel)
    for (double y = lo.y() + voxel / 2; y < hi.y(); y += voxel)
      for (double x = lo.x() + voxel / 2; x < hi.x(); x += voxel) box.emplace_back(x, y, z);
  Camera cam = TestCamera(640, 480, 500, -0.2, 0.05);
  // At (3, 0, 0.6) looking along -x: camera x = world -y, y = world -z, z = world -x.
  Eigen::Matrix3d r;
  r << 0, -1, 0, 0, 0, -1, -1, 0, 0;
  cam.cam_from_world.linear() = r;
  cam.cam_from_world.translation() = -r * Eigen::Vector3d(3, 0, 0.6);
  Camera away = cam;  // looking the other way
  away.cam_from_world.linear() = -r;
  away.cam_from_world.linear().row(1) = r.row(1);
  away.cam_from_world.translation() = -away.cam_from_world.linear() * Eigen::Vector3d(3, 0, 0.6);
  std::vector<SilhouetteRay> rays;
  const std::vector<Camera> cams = {cam, away};
  SilhouetteRays(box, voxel, cams, 40, &rays);
  ASSERT_EQ(rays.size(), 40u);
  int left = 0, right = 0, top = 0;
  for (const SilhouetteRay& ray : rays) {
    EXPECT_EQ(ray.view, 0);
    EXPECT_NEAR(ray.direction.norm(), 1.0, 1e-9);
    EXPECT_NEAR((ray.origin - Eigen::Vector3d(3, 0, 0.6)).norm(), 0, 1e-9);
    // The ray's closest approach to the box's vertical mid-plane x = 0 (its
    // outline is the front face's edge, nearer: x = 0.2).
    const double t = (0.2 - ray.origin.x()) / ray.direction.x();
    const Eigen::Vector3d at = ray.origin + t * ray.direction;
    const double outside = std::max({std::abs(at.y()) - 0.15, at.z() - 1.2, -at.z()});
    // Grazing: not more than a voxel outside the face's edge nor inside it.
    EXPECT_LT(std::abs(outside), 1.2 * voxel) << at.transpose();
    left += at.y() < -0.1;
    right += at.y() > 0.1;
    top += at.z() > 1.15;
  }
  EXPECT_GT(left, 5);
  EXPECT_GT(right, 5);
  EXPECT_GT(top, 1);
  // The segment distance: a ray along the box's top edge line.
  SilhouetteRay ray{{0, -5, 1}, {0, 1, 0}, 0};
  const double A[3] = {0, 0, 0}, B[3] = {0, 0, 2};
  double s, e[3];
  EXPECT_NEAR(RaySegmentDistance(ray, A, B, &s, e), 0, 1e-5);
  EXPECT_NEAR(s, 0.5, 1e-9);
  const double C[3] = {1, 3, 3}, D[3] = {2, -1, 4};  // beyond the ray's height: the end C is nearest
  EXPECT_NEAR(RaySegmentDistance(ray, C, D, &s, e), std::sqrt(1.0 + 4.0), 1e-6);
  EXPECT_NEAR(s, 0.0, 1e-9);
  // The fit's derivatives of the distance (refine.cc): d / dA = e / d (1 - s),
  // d / dB = e / d s, against central differences, for random rays and
  // segments (the clamped ends included).
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 200; ++trial) {
    SilhouetteRay r{{u(rng), u(rng), u(rng)}, Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized(), 0};
    double P[6];
    for (double& x : P) x = 2 * u(rng);
    double s0, e0[3];
    const double d0 = RaySegmentDistance(r, P, P + 3, &s0, e0);
    if (d0 < 1e-3) continue;
    for (int k = 0; k < 6; ++k) {
      double Q[6], R[6], sq, eq[3];
      std::copy(P, P + 6, Q);
      std::copy(P, P + 6, R);
      Q[k] += 1e-6;
      R[k] -= 1e-6;
      const double numeric = (RaySegmentDistance(r, Q, Q + 3, &sq, eq) - RaySegmentDistance(r, R, R + 3, &sq, eq)) / 2e-6;
      const double analytic = e0[k % 3] / d0 * (k < 3 ? 1 - s0 : s0);
      EXPECT_NEAR(numeric, analytic, 1e-4) << "trial " << trial << " coordinate " << k;
    }
  }
  // Nothing to see, or nothing asked for: no rays.
  SilhouetteRays({}, voxel, cams, 40, &rays);
  EXPECT_TRUE(rays.empty());
  SilhouetteRays(box, voxel, cams, 0, &rays);
  EXPECT_TRUE(rays.empty());
}

// The distance field against brute force: every grid point's distance to
// the nearest voxel centre, for a dense blob, scattered voxels (most lines
// of the box hold none) and a single voxel.
TEST(DistanceField, MatchesBruteForce) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> cell(0, 19);
  const float voxel = 0.03f;
  std::vector<std::vector<Eigen::Vector3f>> sets(3);
  for (int x = 4; x < 12; ++x)
    for (int y = 6; y < 10; ++y)
      for (int z = 0; z < 30; ++z)
        if ((x + y + z) % 5) sets[0].push_back(voxel * Eigen::Vector3f(x, y, z));
  for (int k = 0; k < 25; ++k) sets[1].push_back(voxel * Eigen::Vector3f(cell(rng), cell(rng), 2 * cell(rng)));
  sets[2].push_back(Eigen::Vector3f(0.3f, -0.2f, 1.0f));
  for (const auto& vox : sets) {
    DistanceField df;
    BuildField(vox, voxel, 0.09f, &df);
    ASSERT_EQ(df.d.size(), size_t(df.nx) * df.ny * df.nz);
    double worst = 0;
    for (int z = 0; z < df.nz; ++z)
      for (int y = 0; y < df.ny; ++y)
        for (int x = 0; x < df.nx; ++x) {
          const Eigen::Vector3f p = df.origin + voxel * Eigen::Vector3f(x, y, z);
          float best = std::numeric_limits<float>::infinity();
          for (const Eigen::Vector3f& v : vox) best = std::min(best, (p - v).norm());
          worst = std::max(worst, double(std::abs(df.At(x, y, z) - best)));
        }
    EXPECT_LT(worst, 1e-5) << vox.size() << " voxels";
  }
}

constexpr float kPi = std::numbers::pi_v<float>;

// Points at angle-bin centres (+-4 degrees), so turning by whole bins moves
// every point exactly one bin per 20 degrees.
std::vector<Eigen::Vector3f> RandomBody(std::mt19937* rng, float turn_rad) {
  std::uniform_int_distribution<int> bin(0, kAngleBins - 1);
  std::uniform_real_distribution<float> jitter(-4 * kPi / 180, 4 * kPi / 180), r(0.02f, 0.6f),
      z(0.01f, 1.74f);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 3000; ++i) {
    const float a = (bin(*rng) + 0.5f) * 2 * kPi / kAngleBins + jitter(*rng) + turn_rad;
    const float rr = r(*rng);
    pts.emplace_back(1.0f + rr * std::cos(a), -2.0f + rr * std::sin(a), z(*rng));
  }
  return pts;
}

TEST(Feature, NormalisedSquareRootedHistogram) {
  std::mt19937 rng(1);
  CylinderFeature f;
  ComputeCylinderFeature(RandomBody(&rng, 0), 0, 1.75f, &f);
  double sum = 0;
  for (float v : f.values) sum += double(v) * v;
  EXPECT_NEAR(sum, 1.0, 1e-5);
  EXPECT_EQ(f.voxels, 3000);
  // Self Bhattacharyya coefficient is 1.
  EXPECT_NEAR(ShiftedBc(f.values.data(), f.values.data(), 0), 1.0f, 1e-5f);
  CylinderFeature empty;
  ComputeCylinderFeature({}, 0, 1.75f, &empty);
  for (float v : empty.values) EXPECT_EQ(v, 0.0f);
}

TEST(Feature, TurningThePersonShiftsTheAngleBins) {
  for (int k : {1, 3, 9, 17}) {
    std::mt19937 a(7), b(7);
    CylinderFeature f0, fk;
    ComputeCylinderFeature(RandomBody(&a, 0), 0, 1.75f, &f0);
    ComputeCylinderFeature(RandomBody(&b, k * 2 * kPi / kAngleBins), 0, 1.75f, &fk);
    // fk's bin (n + k) holds what f0's bin n held.
    EXPECT_NEAR(ShiftedBc(fk.values.data(), f0.values.data(), k), 1.0f, 2e-3f) << k;
    std::vector<uint8_t> q(kFeatureDims);
    for (int i = 0; i < kFeatureDims; ++i) q[i] = static_cast<uint8_t>(std::lround(f0.values[i] * 255));
    int shift = -1;
    const float bc = BestShift(fk.values.data(), q.data(), &shift);
    EXPECT_EQ(shift, k);
    EXPECT_NEAR(bc, ShiftedBc(fk.values.data(), q.data(), k), 1e-5f);
  }
}

TEST(Feature, InvariantDistanceIsALowerBoundAtEveryShift) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0, 1);
  for (int trial = 0; trial < 50; ++trial) {
    float a[kFeatureDims], b[kFeatureDims];
    double sa = 0, sb = 0;
    for (int i = 0; i < kFeatureDims; ++i) {
      a[i] = u(rng) * u(rng);
      b[i] = u(rng) * u(rng);
      sa += a[i] * a[i];
      sb += b[i] * b[i];
    }
    for (int i = 0; i < kFeatureDims; ++i) {
      a[i] /= std::sqrt(sa);
      b[i] /= std::sqrt(sb);
    }
    float ia[kInvariantDims], ib[kInvariantDims];
    InvariantFeature(a, ia);
    InvariantFeature(b, ib);
    double inv = 0;
    for (int i = 0; i < kInvariantDims; ++i) inv += (ia[i] - ib[i]) * (ia[i] - ib[i]);
    for (int s = 0; s < kAngleBins; ++s) {
      // ||a - shift(b)||^2 = 2 - 2 BC.
      const double full = 2 - 2 * ShiftedBc(a, b, s);
      EXPECT_LE(inv, full + 1e-4) << "trial " << trial << " shift " << s;
    }
  }
}

// A codebook of random "poses": entry i has a random histogram and joints
// encoding i; transitions form chains.
std::unique_ptr<Codebook> RandomCodebook(int n, std::vector<CylinderFeature>* features) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0, 1);
  CodebookInfo info;
  info.clips = {"a.bvh", "b.bvh"};
  auto cb = std::make_unique<Codebook>(info);
  for (int i = 0; i < n; ++i) {
    CylinderFeature f;
    double s = 0;
    for (float& v : f.values) {
      v = u(rng) < 0.3f ? u(rng) : 0.0f;
      s += v * v;
    }
    for (float& v : f.values) v /= static_cast<float>(std::sqrt(s));
    CanonicalJoints j;
    for (int k = 0; k < kNumJoints; ++k) j[k] = Eigen::Vector3f(i, k, 0.5f);
    cb->Add(f, j, i % 2, i / 2);
    if (features) features->push_back(f);
    if (i > 0 && i % 10 != 0) cb->AddTransition(i - 1, i);
  }
  return cb;
}

TEST(Codebook, QueryFindsTheEntryAndItsTurn) {
  std::vector<CylinderFeature> fs;
  auto cb = RandomCodebook(3000, &fs);
  ASSERT_TRUE(cb->Finalize({}).ok());
  int found = 0;
  for (int e = 0; e < 3000; e += 37) {
    // The entry turned by 5 bins.
    float q[kFeatureDims];
    for (int ring = 0; ring < kRings; ++ring)
      for (int k = 0; k < kAngleBins; ++k)
        q[ring * kAngleBins + (k + 5) % kAngleBins] = fs[e].values[ring * kAngleBins + k];
    std::vector<PoseCandidate> hits;
    cb->Query(q, {}, &hits);
    ASSERT_FALSE(hits.empty());
    if (hits[0].entry == e) {
      ++found;
      EXPECT_EQ(hits[0].shift, 5);
      EXPECT_GT(hits[0].bc, 0.99f);
    }
    std::vector<PoseCandidate> exact;
    cb->QueryExact(q, 1, &exact);
    EXPECT_EQ(exact[0].entry, e);
  }
  EXPECT_GE(found, 80 * 82 / 100);  // >= 80 % of the 82 queries at rank 1 through the index
  EXPECT_TRUE(cb->HasTransition(4, 5));
  EXPECT_TRUE(cb->HasTransition(5, 5));  // every entry may follow itself
  EXPECT_FALSE(cb->HasTransition(9, 10));
  EXPECT_FALSE(cb->HasTransition(5, 4));
}

class CodebookFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("voxcap_cb_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
    path_ = (dir_ / "cb.vxcb").string();
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
  std::string path_;
};

TEST_F(CodebookFile, RoundTrip) {
  auto cb = RandomCodebook(500, nullptr);
  ASSERT_TRUE(cb->Finalize({}).ok());
  ASSERT_TRUE(cb->Save(path_).ok());
  StatusOr<std::unique_ptr<Codebook>> back = Codebook::Load(path_);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const Codebook& b = **back;
  ASSERT_EQ(b.size(), 500);
  EXPECT_EQ(b.info().clips, cb->info().clips);
  for (int i = 0; i < 500; ++i) {
    EXPECT_EQ(0, std::memcmp(b.Feature(i), cb->Feature(i), kFeatureDims));
    EXPECT_EQ(b.Joints(i)[3], cb->Joints(i)[3]);
    EXPECT_EQ(b.Clip(i), cb->Clip(i));
    EXPECT_EQ(b.Frame(i), cb->Frame(i));
    ASSERT_EQ(b.Successors(i).size(), cb->Successors(i).size());
  }
  std::vector<PoseCandidate> h1, h2;
  float q[kFeatureDims];
  for (int i = 0; i < kFeatureDims; ++i) q[i] = cb->Feature(42)[i] / 255.0f;
  cb->Query(q, {}, &h1);
  b.Query(q, {}, &h2);
  ASSERT_FALSE(h1.empty());
  EXPECT_EQ(h1[0].entry, h2[0].entry);
  // A missing sidecar is rebuilt.
  std::filesystem::remove(path_ + ".hnsw");
  StatusOr<std::unique_ptr<Codebook>> rebuilt = Codebook::Load(path_);
  ASSERT_TRUE(rebuilt.ok());
  EXPECT_TRUE(std::filesystem::exists(path_ + ".hnsw"));
  (*rebuilt)->Query(q, {}, &h2);
  EXPECT_EQ(h2[0].entry, 42);
}

// The index graph is the same every build (IndexOptions::deterministic).
// With deterministic = false the two graphs of this test differed (checked
// once on two cores, not asserted: a race need not show on a busy machine).
TEST_F(CodebookFile, TheIndexIsTheSameEveryBuild) {
  auto index_bytes = [&](bool deterministic) {
    auto cb = RandomCodebook(6000, nullptr);
    IndexOptions o;
    o.deterministic = deterministic;
    EXPECT_TRUE(cb->Finalize(o).ok());
    EXPECT_TRUE(cb->Save(path_).ok());
    std::ifstream f(path_ + ".hnsw", std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  };
  const std::string a = index_bytes(true), b = index_bytes(true);
  ASSERT_GT(a.size(), 6000u);
  EXPECT_TRUE(a == b);
  // Parallel inserts are still an option, and a working index.
  auto cb = RandomCodebook(6000, nullptr);
  IndexOptions o;
  o.deterministic = false;
  ASSERT_TRUE(cb->Finalize(o).ok());
  float q[kFeatureDims];
  for (int i = 0; i < kFeatureDims; ++i) q[i] = cb->Feature(4242)[i] / 255.0f;
  std::vector<PoseCandidate> hits;
  cb->Query(q, {}, &hits);
  ASSERT_FALSE(hits.empty());
  EXPECT_EQ(hits[0].entry, 4242);
}

TEST_F(CodebookFile, DamagedFilesAreRefusedWithTheReason) {
  auto cb = RandomCodebook(200, nullptr);
  ASSERT_TRUE(cb->Finalize({}).ok());
  ASSERT_TRUE(cb->Save(path_).ok());
  std::string bytes;
  {
    std::ifstream in(path_, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto write = [&](const std::string& b) {
    std::ofstream out(path_, std::ios::binary | std::ios::trunc);
    out << b;
  };
  std::string flipped = bytes;
  flipped[flipped.size() / 2] ^= 0x40;
  write(flipped);
  StatusOr<std::unique_ptr<Codebook>> r = Codebook::Load(path_);
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(r.status().message().find("checksum"), std::string::npos);
  write(bytes.substr(0, bytes.size() / 3));
  EXPECT_EQ(Codebook::Load(path_).status().code(), StatusCode::kDataLoss);
  write("not a codebook at all, just text");
  EXPECT_EQ(Codebook::Load(path_).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Codebook::Load((dir_ / "missing.vxcb").string()).status().code(),
            StatusCode::kNotFound);
  // A newer version: refused as a precondition, not as damage.
  std::string newer = bytes;
  newer[8] = 9;  // version field follows the 8-byte magic
  write(newer);
  r = Codebook::Load(path_);
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("version 9"), std::string::npos) << r.status().ToString();
}

TEST(Decoder, ChainsBeatANoisyPerFrameArgmax) {
  // Two chains 0..19 and 100..119. The truth walks chain A; every 4th frame
  // an entry of chain B scores slightly higher on its own.
  CodebookInfo info;
  Codebook cb(info);
  CylinderFeature f;
  f.values[0] = 1;
  CanonicalJoints j{};
  for (int i = 0; i < 200; ++i) cb.Add(f, j, 0, i);
  for (int i = 0; i < 19; ++i) {
    cb.AddTransition(i, i + 1);
    cb.AddTransition(100 + i, 101 + i);
  }
  ASSERT_TRUE(cb.Finalize({}).ok());
  DecodeOptions o;
  o.lag = 2;
  o.successor_sources = 0;
  PoseDecoder dec(&cb, o);
  std::vector<int> decided;
  for (int t = 0; t < 20; ++t) {
    std::vector<PoseCandidate> c = {{t, 0, 0.90f}, {100 + (t * 7) % 20, 0, 0.90f}};
    if (t % 4 == 1) c[1].bc = 0.905f;
    dec.Push(f.values.data(), c);
    PoseCandidate out;
    if (dec.Decided(&out)) decided.push_back(out.entry);
  }
  ASSERT_EQ(decided.size(), 18u);
  for (size_t t = 0; t < decided.size(); ++t) EXPECT_EQ(decided[t], static_cast<int>(t)) << t;
}

TEST(Decoder, HeadingChangesArePenalised) {
  CodebookInfo info;
  Codebook cb(info);
  CylinderFeature f;
  f.values[0] = 1;
  CanonicalJoints j{};
  cb.Add(f, j, 0, 0);
  ASSERT_TRUE(cb.Finalize({}).ok());
  PoseDecoder dec(&cb, {});
  dec.Push(f.values.data(), {{0, 3, 0.95f}});
  // Front-back flip (9 bins) scores a hair better on its own: the path keeps the heading.
  dec.Push(f.values.data(), {{0, 12, 0.951f}, {0, 4, 0.95f}});
  EXPECT_EQ(dec.Best().shift, 4);
  EXPECT_FALSE(DecodeOptions{.lag = -1}.Check().ok());
}

// A fit whose joints all move 1 m from the previous report in 1/30 s.
PersonPose FitOneMetreAway(const JointPositions& previous, float confidence) {
  PersonPose r;
  for (int j = 0; j < kNumJoints; ++j) r.joints[j] = previous[j] + Eigen::Vector3f(1, 0, 0);
  r.confidence.fill(confidence);
  return r;
}

JointPositions Standing() {
  JointPositions p;
  for (int j = 0; j < kNumJoints; ++j) p[j] = Eigen::Vector3f(0.1f * j, 0, 0.1f * j);
  return p;
}

TEST(HoldBack, OffChangesNothing) {
  const JointPositions prev = Standing();
  PersonPose r = FitOneMetreAway(prev, 0.3f);
  const PersonPose fit = r;
  HoldBackJoints(prev, 1 / 30.0f, PoseOptions{}, &r);
  for (int j = 0; j < kNumJoints; ++j) {
    EXPECT_EQ(r.joints[j], fit.joints[j]);
    EXPECT_EQ(r.confidence[j], fit.confidence[j]);
  }
}

TEST(HoldBack, ASpeedLimitHoldsAJumpAndSaysSo) {
  PoseOptions o;
  o.max_joint_speed_m_s = 12;
  const JointPositions prev = Standing();
  PersonPose r = FitOneMetreAway(prev, 1.0f);
  HoldBackJoints(prev, 1 / 30.0f, o, &r);
  for (int j = 0; j < kNumJoints; ++j) {
    EXPECT_NEAR((r.joints[j] - prev[j]).norm(), 0.4f, 1e-5f);  // 12 m/s for 1/30 s
    EXPECT_NEAR(r.joints[j].x() - prev[j].x(), 0.4f, 1e-5f);   // towards the fit
    EXPECT_NEAR(r.confidence[j], 0.4f, 1e-5f);                  // the share of the move made
  }
  // A move within the limit is the fit's, at its confidence.
  PersonPose slow = r;
  for (int j = 0; j < kNumJoints; ++j) slow.joints[j] = prev[j] + Eigen::Vector3f(0, 0.1f, 0);
  slow.confidence.fill(0.9f);
  const PersonPose fit = slow;
  HoldBackJoints(prev, 1 / 30.0f, o, &slow);
  for (int j = 0; j < kNumJoints; ++j) {
    EXPECT_EQ(slow.joints[j], fit.joints[j]);
    EXPECT_FLOAT_EQ(slow.confidence[j], 0.9f);
  }
}

TEST(HoldUnconfident, AJointTheVoxelsDoNotExplainMovesWithThePersonOnly) {
  const JointPositions prev = Standing();
  PersonPose r = FitOneMetreAway(prev, 1.0f);
  r.confidence[kLWrist] = 0;     // not explained: keeps its place on the body
  r.confidence[kRWrist] = 0.5f;  // half explained: half way
  const Eigen::Vector3f walked(0.05f, 0, 0);
  HoldUnconfidentJoints(prev, walked, &r);
  EXPECT_TRUE(r.joints[kLWrist].isApprox(prev[kLWrist] + walked));
  EXPECT_NEAR(r.joints[kRWrist].x() - prev[kRWrist].x(), 0.05f + 0.5f * 0.95f, 1e-6f);
  EXPECT_NEAR(r.joints[kPelvis].x() - prev[kPelvis].x(), 1.0f, 1e-6f);  // explained: the fit
  EXPECT_FLOAT_EQ(r.confidence[kLWrist], 0);  // and says how little it knows
  EXPECT_FLOAT_EQ(r.confidence[kRWrist], 0.5f);
}

TEST(HoldBack, OptionsAreChecked) {
  PoseOptions o;
  o.max_joint_speed_m_s = -1;
  EXPECT_FALSE(o.Check().ok());
  o.max_joint_speed_m_s = std::numeric_limits<float>::infinity();
  EXPECT_FALSE(o.Check().ok());
  o.max_joint_speed_m_s = 12;
  EXPECT_TRUE(o.Check().ok());
}

// A crude voxel body at 30 mm: a 0.3 x 0.2 m trunk up to 1.45 m, a round
// head of radius 0.1 m up to 1.75 m, and optionally a 0.06 m forearm raised
// to 2.2 m.
std::vector<Eigen::Vector3f> Body(bool raised_arm, float voxel = 0.03f) {
  std::vector<Eigen::Vector3f> v;
  auto box = [&](Eigen::Vector3f lo, Eigen::Vector3f hi) {
    for (float z = lo.z(); z < hi.z(); z += voxel)
      for (float y = lo.y(); y < hi.y(); y += voxel)
        for (float x = lo.x(); x < hi.x(); x += voxel) v.emplace_back(x, y, z);
  };
  box({-0.15f, -0.10f, 0.015f}, {0.15f, 0.10f, 1.45f});
  for (float z = 1.455f; z < 1.75f; z += voxel)
    for (float y = -0.1f; y < 0.1f; y += voxel)
      for (float x = -0.1f; x < 0.1f; x += voxel)
        if (Eigen::Vector3f(x, y, z - 1.65f).norm() <= 0.1f) v.emplace_back(x, y, z);
  if (raised_arm) box({0.2f, -0.03f, 1.2f}, {0.26f, 0.03f, 2.19f});
  return v;
}

float Top(const std::vector<Eigen::Vector3f>& v, float voxel) {
  float top = -1;
  for (const Eigen::Vector3f& p : v) top = std::max(top, p.z() + voxel / 2);
  return top;
}

TEST(HeadTop, ARaisedHandDoesNotMakeThePersonTaller) {
  const PoseOptions o;
  const std::vector<Eigen::Vector3f> down = Body(false), up = Body(true);
  const float down_top = Top(down, 0.03f), up_top = Top(up, 0.03f);
  EXPECT_GT(up_top, down_top + 0.4f);
  // Arms down: the hull's top is the head's.
  EXPECT_FLOAT_EQ(HeadTopZ(down, 0.03f, down_top, o), down_top);
  // Arm up: at most the crown allowance above the head's top, not the hand's.
  EXPECT_GE(HeadTopZ(up, 0.03f, up_top, o), down_top);
  EXPECT_LE(HeadTopZ(up, 0.03f, up_top, o), down_top + o.head_crown_m + 1e-4f);
  // Off: the hull's top.
  PoseOptions off;
  off.head_area_m2 = 0;
  EXPECT_FLOAT_EQ(HeadTopZ(up, 0.03f, up_top, off), up_top);
}

TEST(HeadTop, TwoRaisedHandsAreTwoBlobsNotAHead) {
  std::vector<Eigen::Vector3f> v = Body(false);
  const float head = Top(v, 0.03f);
  for (float x : {-0.26f, 0.2f})
    for (float z = 1.2f; z < 2.19f; z += 0.03f)
      for (float y = -0.03f; y < 0.03f; y += 0.03f)
        for (float dx = 0; dx < 0.06f; dx += 0.03f) v.emplace_back(x + dx, y, z);
  EXPECT_GE(HeadTopZ(v, 0.03f, Top(v, 0.03f), PoseOptions{}), head);
  EXPECT_LE(HeadTopZ(v, 0.03f, Top(v, 0.03f), PoseOptions{}), head + PoseOptions{}.head_crown_m + 1e-4f);
}

TEST(HeadTop, NoSliceWideEnoughKeepsTheHullTop) {
  std::vector<Eigen::Vector3f> pole;
  for (float z = 0.015f; z < 2.0f; z += 0.03f) pole.emplace_back(0, 0, z);
  EXPECT_FLOAT_EQ(HeadTopZ(pole, 0.03f, 2.0f, PoseOptions{}), 2.0f);
  EXPECT_FLOAT_EQ(HeadTopZ({}, 0.03f, 1.7f, PoseOptions{}), 1.7f);
}

}  // namespace
}  // namespace voxcap
