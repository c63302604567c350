#include "pipeline/geometry/rig.h"

#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

namespace voxcap {
namespace {

namespace fs = std::filesystem;
const std::string kUu = std::string(VOXCAP_SOURCE_DIR) + "/tests/data/uu-infomcv-4cam-1person";

Rig MakeRig() {
  Rig rig;
  for (int i = 0; i < 3; ++i) {
    Camera c;
    c.name = "cam" + std::to_string(i);
    c.width = 640 + i;
    c.height = 480;
    c.fx = 500.123456789 + i;
    c.fy = 501.5;
    c.cx = 320.25;
    c.cy = 239.75;
    c.skew = 0.01 * i;
    c.dist = {-0.25, 0.1, 1e-3, -2e-4, -0.01 * i};
    c.cam_from_world.linear() =
        Eigen::AngleAxisd(0.3 + i, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    c.cam_from_world.translation() = Eigen::Vector3d(0.1 * i, -0.2, 4.5);
    rig.cameras.push_back(c);
  }
  rig.volume = Volume{{-2, -2, 0}, 0.03, {134, 133, 70}};
  return rig;
}

void ExpectSameRig(const Rig& a, const Rig& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    const Camera &x = a.cameras[i], &y = b.cameras[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.width, y.width);
    EXPECT_EQ(x.height, y.height);
    EXPECT_NEAR((x.K() - y.K()).norm(), 0, 1e-12);
    for (int k = 0; k < 5; ++k) EXPECT_NEAR(x.dist[k], y.dist[k], 1e-15);
    EXPECT_NEAR((x.cam_from_world.matrix() - y.cam_from_world.matrix()).norm(), 0, 1e-12);
  }
  ASSERT_EQ(a.volume.has_value(), b.volume.has_value());
  if (a.volume) {
    EXPECT_NEAR((a.volume->min_corner - b.volume->min_corner).norm(), 0, 1e-15);
    EXPECT_EQ(a.volume->voxel_size, b.volume->voxel_size);
    EXPECT_EQ(a.volume->dims, b.volume->dims);
  }
}

TEST(Rig, RoundTripsThroughEveryFormat) {
  const Rig rig = MakeRig();
  const fs::path dir = fs::temp_directory_path() / "voxcap_rig_test";
  fs::create_directories(dir);
  for (const char* ext : {".yaml", ".yml", ".json", ".xml"}) {
    const std::string path = (dir / (std::string("rig") + ext)).string();
    ASSERT_TRUE(WriteRig(rig, path).ok()) << ext;
    StatusOr<Rig> back = ReadRig(path);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    ExpectSameRig(rig, *back);
  }
}

TEST(Rig, WrittenYamlIsReadableByOpenCvFileStorage) {
  StatusOr<std::string> text = SerializeRig(MakeRig(), ".yaml");
  ASSERT_TRUE(text.ok());
  cv::FileStorage fs(*text, cv::FileStorage::READ | cv::FileStorage::MEMORY);
  cv::Mat k;
  fs["cameras"][1]["camera_matrix"] >> k;
  ASSERT_EQ(k.rows, 3);
  EXPECT_DOUBLE_EQ(k.at<double>(0, 0), 501.123456789);
}

// A valid one-camera YAML rig to break field by field.
std::string GoodYaml(const std::string& k = "[500, 0, 320, 0, 500, 240, 0, 0, 1]",
                     const std::string& r = "[1, 0, 0, 0, 1, 0, 0, 0, 1]",
                     const std::string& size = "    image_width: 640\n    image_height: 480\n",
                     const std::string& dist = "[0, 0, 0, 0, 0]") {
  return "%YAML:1.0\n---\ncameras:\n  - name: c0\n" + size + "    camera_matrix: " + k +
         "\n    distortion_coefficients: " + dist + "\n    rotation_matrix: " + r +
         "\n    translation_vector: [0, 0, 3]\n";
}

void ExpectError(const std::string& text, const std::string& ext,
                 const std::vector<std::string>& needles) {
  StatusOr<Rig> rig = ParseRig(text, ext, "bad_rig" + ext);
  ASSERT_FALSE(rig.ok()) << text;
  EXPECT_EQ(rig.status().code(), StatusCode::kInvalidArgument);
  const std::string m = rig.status().message();
  std::printf("  error: %s\n", m.c_str());
  EXPECT_NE(m.find("bad_rig" + ext), std::string::npos) << m;
  for (const std::string& n : needles) EXPECT_NE(m.find(n), std::string::npos) << m;
}

TEST(Rig, GoodYamlParses) {
  StatusOr<Rig> rig = ParseRig(GoodYaml(), ".yaml", "good.yaml");
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  EXPECT_EQ(rig->cameras[0].fx, 500);
}

TEST(Rig, BadRigsGiveClearErrors) {
  ExpectError("%YAML:1.0\n---\nvolume: {voxel_size: 0.03}\n", ".yaml", {"cameras", "missing"});
  ExpectError(GoodYaml("[500, 0, 320, 0, 500, 240]"), ".yaml", {"camera_matrix", "3x3"});
  ExpectError(GoodYaml("{rows: 2, cols: 3, dt: d, data: [500, 0, 320, 0, 500, 240]}"), ".yaml",
              {"camera_matrix", "2x3"});
  ExpectError(GoodYaml("[-500, 0, 320, 0, 500, 240, 0, 0, 1]"), ".yaml",
              {"camera_matrix", "focal"});
  ExpectError(GoodYaml("[500, 0, .nan, 0, 500, 240, 0, 0, 1]"), ".yaml", {"camera_matrix", "NaN"});
}

TEST(Rig, BadRigFieldsAreNamed) {
  ExpectError(GoodYaml("[500, 0, 320, 0, 500, 240, 0, 0, 1]", "[1, 0.2, 0, 0, 1, 0, 0, 0, 1]"),
              ".yaml", {"rotation", "orthonormal"});
  ExpectError(GoodYaml("[500, 0, 320, 0, 500, 240, 0, 0, 1]", "[1, 0, 0, 0, 1, 0, 0, 0, 1]",
                       "    image_width: 640\n    image_height: 0\n"),
              ".yaml", {"image_height", "from 1 to"});
  // Wider than an int: refused, not wrapped to 1215752191.
  ExpectError(GoodYaml("[500, 0, 320, 0, 500, 240, 0, 0, 1]", "[1, 0, 0, 0, 1, 0, 0, 0, 1]",
                       "    image_width: 99999999999\n    image_height: 480\n"),
              ".yaml", {"image_width", "from 1 to"});
  ExpectError(GoodYaml("[500, 0, 320, 0, 500, 240, 0, 0, 1]", "[1, 0, 0, 0, 1, 0, 0, 0, 1]", "",
                       "[0, 0, 0]"),
              ".yaml", {"distortion_coefficients"});
  ExpectError(GoodYaml("[500, 0, 320, 0, 500, 240, 0, 0, 1]", "[1, 0, 0, 0, 1, 0, 0, 0, 1]", ""),
              ".yaml", {"image"});
  ExpectError("%YAML:1.0\n---\ncameras:\n  - camera_matrix: [500, 0, 320, 0, 500, 240, 0, 0, 1]\n"
              "    image_width: 640\n    image_height: 480\n    rotation_matrix: [1,0,0,0,1,0,0,0,1]\n",
              ".yaml", {"translation_vector", "missing"});
  ExpectError("{\"cameras\": [ {\"camera_matrix\": [500, 0, 320], \"image_width\": 5}", ".json",
              {"parse error"});
  ExpectError("<?xml version=\"1.0\"?><opencv_storage><cameras><_><camera_matrix>1 2"
              "</camera_matrix></_></cameras></opencv_storage>",
              ".xml", {"camera_matrix"});
  ExpectError(GoodYaml() + "volume:\n  min_corner: [0, 0, 0]\n  voxel_size: -1\n  dims: [1, 1, 1]\n",
              ".yaml", {"volume.voxel_size"});
  ExpectError(GoodYaml() + "volume:\n  min_corner: [0, 0]\n  voxel_size: 0.1\n  dims: [1, 1, 1]\n",
              ".yaml", {"volume.min_corner"});
  ExpectError("cameras: [\n  - {camera_matrix: [1, 2\n", ".yaml", {"parse error", "line"});
  StatusOr<Rig> no_header = ParseRig(GoodYaml().substr(14), ".yaml", "plain.yaml");
  EXPECT_TRUE(no_header.ok()) << no_header.status().ToString();
  StatusOr<Rig> missing = ReadRig("/nonexistent/rig.yaml");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/rig.yaml"), std::string::npos);
  EXPECT_FALSE(ParseRig(GoodYaml(), ".txt", "x.txt").ok());
}

// The real 4-camera studio (Utrecht INFOMCV): the calibration must put the
// floor checkerboard where an independent, hand-clicked calibration saw it.
TEST(Rig, UuInfomcvCheckerboardReprojectsOntoHandClickedCorners) {
  cv::FileStorage board(kUu + "/checkerboard.xml", cv::FileStorage::READ);
  ASSERT_TRUE(board.isOpened());
  const int bw = static_cast<int>(board["CheckerBoardWidth"]);
  const int bh = static_cast<int>(board["CheckerBoardHeight"]);
  const double square_m = static_cast<double>(board["CheckerBoardSquareSize"]) * 1e-3;
  ASSERT_EQ(bw * bh, 48);
  for (int n = 1; n <= 4; ++n) {
    CameraFileOptions opt;
    opt.translation_unit_m = 1e-3;  // config.xml translations are millimetres
    opt.width = 644;
    opt.height = 486;
    opt.name = "cam" + std::to_string(n);
    StatusOr<Camera> cam =
        ReadOpenCvCameraFile(kUu + "/cam" + std::to_string(n) + "/config.xml", opt);
    ASSERT_TRUE(cam.ok()) << cam.status().ToString();
    // Board frame = world frame; in this calibration +Z is up, so the cameras are above it.
    EXPECT_GT(cam->CenterWorld().z(), 1.0) << opt.name;

    cv::FileStorage fc(kUu + "/calib_alt_SichunWU/cam" + std::to_string(n) + "/imageCorners.xml",
                       cv::FileStorage::READ);
    cv::Mat corners;
    fc["corners"] >> corners;
    ASSERT_EQ(corners.total(), 48u);
    corners = corners.reshape(2, 48);
    // The two calibrations may number the corners from different board corners
    // and along different edges: try the 8 symmetries of the grid, keep the best.
    double best = 1e9;
    for (int variant = 0; variant < 8; ++variant) {
      double sum = 0;
      for (int r = 0; r < bh; ++r) {
        for (int c = 0; c < bw; ++c) {
          int i = (variant & 1) ? bw - 1 - c : c;
          int j = (variant & 2) ? bh - 1 - r : r;
          Eigen::Vector3d p = (variant & 4) ? Eigen::Vector3d(j * square_m, i * square_m, 0)
                                            : Eigen::Vector3d(i * square_m, j * square_m, 0);
          Eigen::Vector2d px;
          ASSERT_TRUE(cam->Project(p, &px));
          const cv::Point2f q = corners.at<cv::Point2f>(r * bw + c);
          sum += (px - Eigen::Vector2d(q.x, q.y)).norm();
        }
      }
      best = std::min(best, sum / 48);
    }
    RecordProperty("cam" + std::to_string(n) + "_mean_error_px", std::to_string(best));
    std::printf("uu-infomcv cam%d: mean reprojection error vs hand-clicked corners %.2f px\n", n,
                best);
    EXPECT_LE(best, 2.5) << "camera " << n;
  }
}



// Corrupted rig documents must come back as errors, never crash or hang:
// byte flips, truncations and insertions of a valid file, in every format.
TEST(Rig, CorruptedDocumentsNeverCrash) {
  std::mt19937 rng(2024);
  for (const char* ext : {".yaml", ".json", ".xml"}) {
    Rig rig;
    Camera c;
    c.name = "c";
    c.width = 64;
    c.height = 48;
    c.fx = c.fy = 50;
    rig.cameras = {c, c};
    rig.volume = Volume{{0, 0, 0}, 0.1, {4, 4, 4}};
    StatusOr<std::string> good = SerializeRig(rig, ext);
    ASSERT_TRUE(good.ok());
    int errors = 0;
    for (int trial = 0; trial < 5000; ++trial) {
      std::string doc = *good;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits && !doc.empty(); ++e) {
        const size_t pos = rng() % doc.size();
        switch (rng() % 3) {
          case 0: doc[pos] = static_cast<char>(rng() % 128); break;
          case 1: doc.resize(pos); break;
          case 2: doc.insert(pos, 1, "[]{}:,-\n 0.e\"<>/"[rng() % 17]); break;
        }
      }
      StatusOr<Rig> r = ParseRig(doc, ext, "fuzz");
      errors += !r.ok();
    }
    EXPECT_GT(errors, 0) << ext;
  }
}

TEST(Rig, DuplicateCameraNamesAndDeepDocumentsAreRefused) {
  const std::string cam =
      "  - name: same\n    image_width: 64\n    image_height: 48\n"
      "    camera_matrix: [60, 0, 32, 0, 60, 24, 0, 0, 1]\n"
      "    rotation_matrix: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n    translation_vector: [0, 0, 3]\n";
  ExpectError("cameras:\n" + cam + cam, ".yaml", {"cameras[1].name", "names two cameras"});
  ExpectError("cameras: " + std::string(60000, '[') + std::string(60000, ']'), ".yaml", {"nested", "deep"});
  ExpectError("{\"cameras\": " + std::string(70000, '[') + std::string(70000, ']') + "}", ".json",
              {"nested", "deep"});
  std::string xml = "<?xml version=\"1.0\"?><opencv_storage>";
  for (int i = 0; i < 5000; ++i) xml += "<a>";
  for (int i = 0; i < 5000; ++i) xml += "</a>";
  ExpectError(xml + "</opencv_storage>", ".xml", {});
  // OpenCV's YAML reader looped forever on these (found by rig_fuzz).
  ExpectError("  s: 3\nx: --\n ", ".yaml", {"indented less"});
  ExpectError("         s:3\n         t:d\nx --\n ", ".yaml", {"indented less"});
  // A NUL inside the text once crashed OpenCV's in-memory reader.
  ExpectError(std::string("{\"cameras\": [\0\0]}", 17), ".json", {"NUL"});
  // Names are checked text.
  std::string bad_name = "cameras:\n" + cam;
  bad_name.replace(bad_name.find("same"), 4, "\"a\\x01b\"");
  ExpectError(bad_name, ".yaml", {});
}

}  // namespace
}  // namespace voxcap
