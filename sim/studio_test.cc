#include "sim/studio.h"

#include "io/dataset.h"

#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace voxcap {
namespace {

const char* kScene = R"(
name: test_two_people
seed: 3
fps: 30
frames: 12
background_frames: 3
rig:
  ring: {cameras: 4, radius_m: 4.0, height_m: 2.5, width: 320, height: 240, hfov_deg: 70,
         distortion: [-0.15, 0.04, 0.0005, -0.0003, 0.0]}
volume: {min_corner: [-2, -2, 0], voxel_size_m: 0.04, dims: [100, 100, 52]}
people:
  - bvh: mocap/cmu/131_01.bvh
    position: [-0.6, 0.2]
    heading_deg: 0
    time_offset_s: 1.5
    height_m: 1.75
  - bvh: mocap/cmu/002_01.bvh
    position: [0.7, -0.3]
    heading_deg: 120
    build: heavy
    clothing: {shirt: [0.8, 0.2, 0.2], pants: [0.1, 0.2, 0.5], long_sleeves: true}
lighting: {drift: 0.25, period_s: 2}
shadows: {strength: 0.5}
noise_sigma: 3
)";

class StudioTest : public ::testing::Test {
 protected:
  void SetUp() override {
    StatusOr<SceneSpec> scene = ParseScene(kScene, "test.yaml", ".");
    ASSERT_TRUE(scene.ok()) << scene.status().ToString();
    StatusOr<std::unique_ptr<Studio>> s = Studio::Create(*scene);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    studio_ = std::move(*s);
  }
  std::unique_ptr<Studio> studio_;
};

// Does any capsule of another person cut the segment camera -> point?
bool OccludedByOthers(const FrameTruth& t, int person, const Eigen::Vector3f& cam,
                      const Eigen::Vector3f& p) {
  const Eigen::Vector3f d = (p - cam).normalized();
  const float dist = (p - cam).norm();
  for (const PersonTruth& q : t.people) {
    if (q.id == person) continue;
    for (const Capsule& c : q.body) {
      const float hit = IntersectCapsule(c, cam, d);
      if (hit > 0 && hit < dist) return true;
    }
  }
  return false;
}

TEST_F(StudioTest, JointsLieInsideTheirPersonsMaskWhenNotOccluded) {
  int checked = 0;
  for (int f = 0; f < studio_->num_frames(); f += 3) {
    const FrameTruth t = studio_->Truth(f);
    ASSERT_EQ(t.people.size(), 2u);
    for (int v = 0; v < studio_->num_views(); ++v) {
      cv::Mat bgr, ids;
      studio_->RenderView(t, v, &bgr, &ids);
      const Camera& cam = studio_->rig().cameras[v];
      const Eigen::Vector3f centre = cam.CenterWorld().cast<float>();
      for (const PersonTruth& p : t.people) {
        for (int j = 0; j < kNumJoints; ++j) {
          Eigen::Vector2d px;
          if (!cam.Project(p.points[j], &px) || !cam.InImage(px)) continue;
          if (OccludedByOthers(t, p.id, centre, p.points[j].cast<float>())) continue;
          const int x = static_cast<int>(std::lround(px.x()));
          const int y = static_cast<int>(std::lround(px.y()));
          EXPECT_EQ(ids.at<uint8_t>(y, x), p.id)
              << "frame " << f << " view " << v << " joint " << JointName(j);
          ++checked;
        }
      }
    }
  }
  EXPECT_GT(checked, 400);
}

TEST_F(StudioTest, EveryTruthVoxelProjectsIntoForeground) {
  const Volume& vol = studio_->volume();
  for (int f : {0, 7}) {
    const FrameTruth t = studio_->Truth(f);
    const VoxelTruth vox = studio_->Voxels(t);
    size_t total = 0;
    for (size_t p = 0; p < vox.per_person.size(); ++p) {
      // A 1.75 m person is ~0.07 m^3: at 4 cm that is on the order of 1000 voxels.
      EXPECT_GT(vox.per_person[p].size(), 500u);
      EXPECT_LT(vox.per_person[p].size(), 3000u);
      total += vox.per_person[p].size();
    }
    for (int v = 0; v < studio_->num_views(); ++v) {
      cv::Mat bgr, ids;
      studio_->RenderView(t, v, &bgr, &ids);
      const Camera& cam = studio_->rig().cameras[v];
      size_t inside = 0, exact = 0, missed = 0;
      for (const auto& list : vox.per_person) {
        for (uint32_t idx : list) {
          Eigen::Vector2d px;
          if (!cam.Project(vol.Center(idx), &px) || !cam.InImage(px)) continue;
          ++inside;
          const int x = static_cast<int>(std::lround(px.x()));
          const int y = static_cast<int>(std::lround(px.y()));
          if (ids.at<uint8_t>(y, x) != 0) {
            ++exact;
            continue;
          }
          // The mask samples pixel centres; a voxel centre just inside the body
          // can project up to half a pixel from the nearest foreground centre.
          bool near = false;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              const int xx = std::clamp(x + dx, 0, cam.width - 1);
              const int yy = std::clamp(y + dy, 0, cam.height - 1);
              near |= ids.at<uint8_t>(yy, xx) != 0;
            }
          missed += !near;
        }
      }
      EXPECT_EQ(missed, 0u) << "view " << v;
      EXPECT_GT(static_cast<double>(exact) / inside, 0.985) << "view " << v;
      EXPECT_GT(inside, total / 2);
    }
  }
}

TEST_F(StudioTest, MasksAreOcclusionCorrect) {
  // Brute-force the nearest body along sample rays and compare with the mask.
  const FrameTruth t = studio_->Truth(5);
  for (int v = 0; v < studio_->num_views(); ++v) {
    cv::Mat bgr, ids;
    studio_->RenderView(t, v, &bgr, &ids);
    const Camera& cam = studio_->rig().cameras[v];
    const Eigen::Vector3f o = cam.CenterWorld().cast<float>();
    int fg = 0;
    for (int y = 0; y < cam.height; y += 2) {
      for (int x = 0; x < cam.width; x += 2) {
        const Eigen::Vector3f d = cam.RayWorld(Eigen::Vector2d(x, y)).cast<float>();
        float best = 1e30f;
        int id = 0;
        for (const PersonTruth& p : t.people)
          for (const Capsule& c : p.body) {
            const float h = IntersectCapsule(c, o, d);
            if (h > 0 && h < best) best = h, id = p.id;
          }
        ASSERT_EQ(ids.at<uint8_t>(y, x), id) << "view " << v << " pixel " << x << "," << y;
        fg += id != 0;
      }
    }
    EXPECT_GT(fg, 100);
  }
}

TEST_F(StudioTest, BackgroundFramesAreEmptyRoomsWithDriftAndNoise) {
  cv::Mat a, b, ids;
  studio_->RenderBackground(0, 1, &a);
  studio_->RenderBackground(1, 1, &b);
  EXPECT_EQ(a.size(), cv::Size(320, 240));
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  EXPECT_GT(cv::mean(diff)[0], 0.5);  // noise and drift differ between frames
  // Mean brightness follows the lighting gain.
  const FrameTruth t0 = studio_->Truth(0);
  FrameTruth empty = t0;
  empty.people.clear();
  empty.shadow.reset();
  double best_ratio_err = 0;
  for (int f : {0, 8, 15}) {
    FrameTruth e = empty;
    e.time_s = f / 30.0;
    e.frame = f;
    studio_->RenderView(e, 1, &a, &ids);
    EXPECT_EQ(cv::countNonZero(ids), 0);
    const double ratio = cv::mean(a)[1] / studio_->Gain(e.time_s);
    static double first = ratio;
    best_ratio_err = std::max(best_ratio_err, std::abs(ratio / first - 1));
  }
  EXPECT_LT(best_ratio_err, 0.03);
  EXPECT_GT(std::abs(studio_->Gain(0.5) - studio_->Gain(0.0)), 0.2);  // +-25 % drift
}

TEST_F(StudioTest, ShadowsDarkenTheFloorWithoutChangingItsChroma) {
  const FrameTruth t = studio_->Truth(4);
  FrameTruth empty = t;
  empty.people.clear();
  empty.shadow.reset();
  int shadow_px = 0;
  double ratio_sum = 0, chroma_err = 0;
  for (int v = 0; v < studio_->num_views(); ++v) {
    cv::Mat with, without, ids, ids2;
    studio_->RenderView(t, v, &with, &ids);
    studio_->RenderView(empty, v, &without, &ids2);
    for (int y = 0; y < with.rows; ++y) {
      for (int x = 0; x < with.cols; ++x) {
        if (ids.at<uint8_t>(y, x)) continue;
        const cv::Vec3b a = with.at<cv::Vec3b>(y, x), b = without.at<cv::Vec3b>(y, x);
        const double la = a[0] + a[1] + a[2], lb = b[0] + b[1] + b[2];
        if (lb < 60 || la > 0.85 * lb) continue;  // only clearly shadowed pixels
        ++shadow_px;
        ratio_sum += la / lb;
        for (int c = 0; c < 3; ++c) chroma_err += std::abs(a[c] / la - b[c] / lb);
      }
    }
  }
  EXPECT_GT(shadow_px, 200);
  EXPECT_GT(ratio_sum / shadow_px, 0.45);  // strength 0.5: never darker than half
  EXPECT_LT(chroma_err / (3 * shadow_px), 0.03);
}

TEST(Scene, BadScenesNameTheField) {
  auto err = [](const std::string& yaml) {
    StatusOr<SceneSpec> s = ParseScene(yaml, "bad.yaml", ".");
    EXPECT_FALSE(s.ok()) << yaml;
    return s.ok() ? std::string() : s.status().message();
  };
  EXPECT_NE(err("fps: 30\n").find("rig"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {cameras: 0}}\n").find("rig.ring.cameras"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\npeople: [{bvh: nope.bvh}]\n").find("people[0].bvh"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nnoise_sigma: -1\n").find("noise_sigma"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nframs: 3\n").find("frams"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\npeople: [{bvh: mocap/cmu/131_01.bvh, build: round}]\n")
                .find("build"),
            std::string::npos);
  EXPECT_NE(err("rig: [\n").find("bad.yaml:"), std::string::npos);
  // Numbers too big for an int are refused by name, not cast (the fuzzer's find).
  EXPECT_NE(err("rig: {ring: {}}\nvolume: {min_corner: [0, 0, 0], voxel_size_m: 0.03, "
                "dims: [1.3e93, 10, 10]}\n")
                .find("volume.dims"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nvolume: {min_corner: [-1e300, 0, 0], voxel_size_m: 1e-300, "
                "max_corner: [1, 1, 1]}\n")
                .find("volume.max_corner"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nvolume: {min_corner: [0, 0, 0], voxel_size_m: 0, dims: [1, 1, 1]}\n")
                .find("volume.voxel_size_m"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nduration_s: 1e300\n").find("duration_s"), std::string::npos);
  // Room looks: every field checked by name.
  EXPECT_NE(err("rig: {ring: {}}\nroom: {look: marble}\n").find("room.look"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {floor: {pattern: zigzag}}\n").find("room.floor.pattern"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {walls: {colour: [2, 0, 0]}}\n").find("room.walls.colour"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {floor: {scale_m: 0}}\n").find("room.floor.scale_m"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {floor: {texture: no_such.png}}\n").find("room.floor.texture"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {floor: {colr: [0, 0, 0]}}\n").find("room.floor.colr"),
            std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {posters_m: 0.1}\n").find("room.posters_m"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {sise: [5, 5, 3]}\n").find("room.sise"), std::string::npos);
}

// The mean colour (R, G, B, 0..255) of a 15x15 patch of a background render
// around where `p` (world) projects in view `v`.
Eigen::Vector3d PatchRgb(const std::string& room_yaml, const Eigen::Vector3d& p, int v = 0) {
  const std::string yaml = "rig: {ring: {cameras: 4, width: 320, height: 240}}\nnoise_sigma: 0\n"
                           "lighting: {drift: 0}\n" + room_yaml;
  StatusOr<SceneSpec> scene = ParseScene(yaml, "room.yaml", ".");
  EXPECT_TRUE(scene.ok()) << scene.status().ToString();
  if (!scene.ok()) return Eigen::Vector3d::Constant(NAN);
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  EXPECT_TRUE(studio.ok());
  cv::Mat bgr;
  (*studio)->RenderBackground(0, v, &bgr);
  Eigen::Vector2d px;
  EXPECT_TRUE(scene->rig.cameras[v].Project(p, &px) && scene->rig.cameras[v].InImage(px));
  const cv::Rect r(static_cast<int>(px.x()) - 7, static_cast<int>(px.y()) - 7, 15, 15);
  const cv::Scalar m = cv::mean(bgr(r & cv::Rect(0, 0, bgr.cols, bgr.rows)));
  return {m[2], m[1], m[0]};
}

TEST(RoomLook, PresetsAndColoursChangeTheRoomItsGeometryStays) {
  const Eigen::Vector3d floor(0.3, 0.2, 0), wall(-5, 0.3, 2.6);  // camera 0 is at +x
  const Eigen::Vector3d grey_floor = PatchRgb("", floor), grey_wall = PatchRgb("", wall);
  // The default studio: neutral grey floor (no channel 10 % off the others).
  EXPECT_LT(grey_floor.maxCoeff() / grey_floor.minCoeff(), 1.1) << grey_floor.transpose();
  // A beige wooden floor and white walls.
  const Eigen::Vector3d wood = PatchRgb("room: {look: wood_white}\n", floor);
  EXPECT_GT(wood.x(), 1.15 * wood.z()) << wood.transpose();
  EXPECT_GT(wood.x(), wood.y());
  const Eigen::Vector3d white = PatchRgb("room: {look: wood_white}\n", wall);
  EXPECT_GT(white.minCoeff(), 1.15 * grey_wall.maxCoeff()) << white.transpose() << " vs " << grey_wall.transpose();
  // A dark carpet: well under half the grey floor's brightness.
  const Eigen::Vector3d carpet = PatchRgb("room: {look: dark_carpet}\n", floor);
  EXPECT_LT(carpet.sum(), 0.4 * grey_floor.sum()) << carpet.transpose();
  // A colour of one's own, and a preset with an override on top.
  const Eigen::Vector3d red = PatchRgb("room: {floor: {pattern: plain, colour: [0.8, 0.1, 0.1]}}\n", floor);
  EXPECT_GT(red.x(), 3 * red.y()) << red.transpose();
  const Eigen::Vector3d blue_wood =
      PatchRgb("room: {look: wood_white, floor: {colour: [0.1, 0.2, 0.7]}}\n", floor);
  EXPECT_GT(blue_wood.z(), 2 * blue_wood.x()) << blue_wood.transpose();
}

TEST(RoomLook, ATextureImageCoversTheFloor) {
  const std::string dir = ::testing::TempDir();
  cv::Mat green(64, 64, CV_8UC3, cv::Scalar(40, 200, 40));  // BGR
  ASSERT_TRUE(cv::imwrite(dir + "/voxcap_green.png", green));
  const Eigen::Vector3d g =
      PatchRgb("room: {floor: {texture: " + dir + "/voxcap_green.png, scale_m: 0.5}}\n", {0.3, 0.2, 0});
  EXPECT_GT(g.y(), 2.5 * g.x()) << g.transpose();
  EXPECT_GT(g.y(), 2.5 * g.z());
  std::remove((dir + "/voxcap_green.png").c_str());
}

// Background-plate mode: a person rendered through the real uu-infomcv
// calibration over that rig's own empty-room footage.
std::string PlateScene(const std::string& extra) {
  return std::string("name: plate\nframes: 3\nbackground_frames: 2\nnoise_sigma: 3\n"
                     "lighting: {drift: 0}\nshadows: {strength: 0.5}\n"
                     "room: {plate: ") + VOXCAP_SOURCE_DIR + "/tests/data/uu-infomcv-4cam-1person" +
         (extra.empty() ? "" : ", " + extra) +
         "}\nvolume: {min_corner: [-0.5, -0.5, 0], voxel_size_m: 0.03, dims: [100, 100, 67]}\n"
         "people:\n  - bvh: mocap/cmu/18_01.bvh\n    position: [1.0, 1.0]\n    time_offset_s: 2.0\n";
}

TEST(BackgroundPlate, PeopleAndShadowsAreCompositedOverTheRealFootage) {
  StatusOr<SceneSpec> scene = ParseScene(PlateScene(""), "plate.yaml", ".");
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  ASSERT_EQ(scene->rig.cameras.size(), 4u);  // the plate's own rig
  EXPECT_EQ(scene->rig.cameras[0].width, 644);
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  ASSERT_TRUE(studio.ok()) << studio.status().ToString();
  StatusOr<std::unique_ptr<Dataset>> plate = Dataset::Open(scene->room.plate);
  ASSERT_TRUE(plate.ok());
  std::vector<cv::Mat> footage0, footage2;
  ASSERT_TRUE((*plate)->ReadBackground(0, &footage0).ok());
  ASSERT_TRUE((*plate)->ReadBackground(2, &footage2).ok());  // plays at capture frame 0
  const FrameTruth truth = (*studio)->Truth(0);
  for (int v = 0; v < 4; ++v) {
    // The empty room is the footage itself (no drift here, no added noise).
    cv::Mat bg;
    (*studio)->RenderBackground(0, v, &bg);
    double diff = cv::norm(bg, footage0[v], cv::NORM_INF);
    EXPECT_LE(diff, 1.0) << "view " << v;
    // The person is in every view; away from the person and the shadow the
    // image is the footage; the floor near the feet is darkened.
    cv::Mat bgr, ids;
    (*studio)->RenderView(truth, v, &bgr, &ids);
    const int person = cv::countNonZero(ids);
    EXPECT_GT(person, 1000) << "view " << v;
    int same = 0, darker = 0, room = 0;
    for (int y = 0; y < bgr.rows; ++y) {
      for (int x = 0; x < bgr.cols; ++x) {
        if (ids.at<uint8_t>(y, x)) continue;
        ++room;
        const cv::Vec3b a = bgr.at<cv::Vec3b>(y, x), b = footage2[v].at<cv::Vec3b>(y, x);
        const int sa = a[0] + a[1] + a[2], sb = b[0] + b[1] + b[2];
        if (std::abs(sa - sb) <= 3) ++same;
        if (sb > 60 && sa < 0.85 * sb) ++darker;
      }
    }
    EXPECT_GT(same, 0.9 * room) << "view " << v;
    EXPECT_GT(darker, 200) << "view " << v << ": no shadow under the person";
    // The truth mask is exact: where it says person, the pixel is not the footage.
    cv::Mat diff_img;
    cv::absdiff(bgr, footage2[v], diff_img);
    EXPECT_GT(cv::mean(diff_img, ids)[0] + cv::mean(diff_img, ids)[1] + cv::mean(diff_img, ids)[2], 30)
        << "view " << v;
  }
}

TEST(BackgroundPlate, BadPlatesAreNamed) {
  auto err = [](const std::string& yaml) {
    StatusOr<SceneSpec> s = ParseScene(yaml, "bad.yaml", ".");
    return s.ok() ? std::string("ok") : s.status().ToString();
  };
  EXPECT_NE(err("room: {plate: no/such/dataset}\n").find("room.plate"), std::string::npos);
  // Devices are refused before anything is read (reading /dev/zero never ends).
  EXPECT_NE(err("room: {plate: /dev/zero}\n").find("not a regular file"), std::string::npos);
  EXPECT_NE(err("rig: {file: /dev/zero}\n").find("not a regular file"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\nroom: {floor: {texture: /dev/zero}}\n").find("room.floor.texture"),
            std::string::npos);
  EXPECT_NE(err(PlateScene("look: studio")).find("room.look"), std::string::npos);
  EXPECT_NE(err("rig: {ring: {}}\n" + PlateScene("")).find("rig"), std::string::npos);
}

}  // namespace
}  // namespace voxcap
