#include "sim/studio_dataset.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <tbb/parallel_for.h>
#include <yaml-cpp/yaml.h>

#include "io/dataset.h"
#include "io/files.h"
#include "pipeline/codec/codec.h"

namespace voxcap {
namespace {
using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;
}  // namespace

StatusOr<WriteStats> WriteStudioDataset(const Studio& studio, const std::string& dir,
                                        const WriteOptions& options) {
  const SceneSpec& scene = studio.scene();
  const int frames = options.max_frames >= 0 ? std::min(options.max_frames, studio.num_frames())
                                             : studio.num_frames();
  const int views = studio.num_views();
  VOXCAP_RETURN_IF_ERROR(MakeDirs(dir));
  VOXCAP_RETURN_IF_ERROR(WriteRig(studio.rig(), dir + "/rig.yaml"));
  for (const Camera& c : studio.rig().cameras) {
    VOXCAP_RETURN_IF_ERROR(MakeDirs(dir + "/frames/" + c.name));
    VOXCAP_RETURN_IF_ERROR(MakeDirs(dir + "/background/" + c.name));
    if (options.write_masks) VOXCAP_RETURN_IF_ERROR(MakeDirs(dir + "/gt/masks/" + c.name));
  }
  if (options.write_voxels) VOXCAP_RETURN_IF_ERROR(MakeDirs(dir + "/gt/voxels"));

  WriteStats stats;
  stats.frames = frames;
  stats.views = views;
  const auto wall0 = Clock::now();
  std::atomic<int64_t> render_ns{0}, encode_ns{0}, bytes{0};
  std::mutex error_mu;
  Status first_error;
  auto fail = [&](const Status& s) {
    std::lock_guard<std::mutex> lock(error_mu);
    if (first_error.ok()) first_error = s;
  };
  auto write_jpeg = [&](const cv::Mat& img, const std::string& path) {
    const auto t0 = Clock::now();
    std::vector<uint8_t> jpg;
    Status s = EncodeJpeg(img, scene.jpeg_quality, &jpg);
    encode_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count();
    if (s.ok()) s = WriteFileAtomic(path, jpg.data(), jpg.size());
    bytes += static_cast<int64_t>(jpg.size());
    if (!s.ok()) fail(s);
  };

  // Background frames.
  tbb::parallel_for(0, scene.num_background_frames * views, [&](int k) {
    const int b = k / views, v = k % views;
    cv::Mat img;
    const auto t0 = Clock::now();
    studio.RenderBackground(b, v, &img);
    render_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count();
    write_jpeg(img, DatasetImagePath(dir, "background", studio.rig().cameras[v].name, b, ".jpg"));
  });
  if (!first_error.ok()) return first_error;

  // Frames: each task renders all views of one frame, so truth is computed once.
  std::vector<std::string> joint_lines(frames);
  std::atomic<int> done{0};
  std::mutex progress_mu;
  tbb::parallel_for(0, frames, [&](int f) {
    if (!first_error.ok()) return;
    const FrameTruth truth = studio.Truth(f);
    for (int v = 0; v < views; ++v) {
      cv::Mat img, ids;
      const auto t0 = Clock::now();
      studio.RenderView(truth, v, &img, options.write_masks ? &ids : nullptr);
      render_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count();
      const std::string& name = studio.rig().cameras[v].name;
      write_jpeg(img, DatasetImagePath(dir, "frames", name, f, ".jpg"));
      if (options.write_masks) {
        std::vector<uint8_t> png;
        if (!cv::imencode(".png", ids, png, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
          fail(InternalError("PNG encode failed"));
          return;
        }
        Status s = WriteFileAtomic(DatasetImagePath(dir, "gt/masks", name, f, ".png"), png.data(),
                                   png.size());
        bytes += static_cast<int64_t>(png.size());
        if (!s.ok()) fail(s);
      }
    }
    if (options.write_voxels) {
      const VoxelTruth vox = studio.Voxels(truth);
      std::vector<int> ids;
      for (const PersonTruth& p : truth.people) ids.push_back(p.id);
      Status s = WriteVoxelFile(DatasetVoxelPath(dir, f), studio.volume(), ids,
                                vox.per_person);
      if (!s.ok()) fail(s);
    }
    nlohmann::json line;
    line["frame"] = f;
    line["timestamp_us"] = truth.timestamp_us;
    nlohmann::json people = nlohmann::json::array();
    for (const PersonTruth& p : truth.people) {
      nlohmann::json joints = nlohmann::json::array();
      for (int j = 0; j < kNumJoints; ++j) {
        joints.push_back({std::round(p.points[j].x() * 1e5) / 1e5,
                          std::round(p.points[j].y() * 1e5) / 1e5,
                          std::round(p.points[j].z() * 1e5) / 1e5});
      }
      people.push_back({{"id", p.id}, {"joints", joints}});
    }
    line["people"] = people;
    joint_lines[f] = line.dump();
    const int d = ++done;
    if (options.progress) {
      std::lock_guard<std::mutex> lock(progress_mu);
      options.progress(d, frames);
    }
  });
  if (!first_error.ok()) return first_error;

  std::string joints_text;
  for (const std::string& l : joint_lines) joints_text += l + "\n";
  VOXCAP_RETURN_IF_ERROR(MakeDirs(dir + "/gt"));
  VOXCAP_RETURN_IF_ERROR(WriteFileAtomic(dir + "/gt/joints.jsonl", joints_text.data(),
                                         joints_text.size()));

  // The index file goes last: a dataset without it is incomplete, never half-read.
  YAML::Emitter y;
  y << YAML::BeginMap;
  y << YAML::Key << "voxcap_dataset_version" << YAML::Value << 1;
  y << YAML::Key << "kind" << YAML::Value << "studio";
  y << YAML::Key << "name" << YAML::Value << scene.name;
  y << YAML::Key << "scene" << YAML::Value << scene.path;
  y << YAML::Key << "fps" << YAML::Value << scene.fps;
  y << YAML::Key << "frames" << YAML::Value << frames;
  y << YAML::Key << "background_frames" << YAML::Value << scene.num_background_frames;
  y << YAML::Key << "rig" << YAML::Value << "rig.yaml";
  y << YAML::Key << "views" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (const Camera& c : studio.rig().cameras) y << c.name;
  y << YAML::EndSeq;
  y << YAML::Key << "images" << YAML::Value << "frames/{view}/{frame:06d}.jpg";
  y << YAML::Key << "background" << YAML::Value << "background/{view}/{index:06d}.jpg";
  y << YAML::Key << "jpeg_quality" << YAML::Value << scene.jpeg_quality;
  y << YAML::Key << "truth" << YAML::Value << YAML::BeginMap;
  y << YAML::Key << "joints" << YAML::Value << "gt/joints.jsonl";
  y << YAML::Key << "joint_names" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (int j = 0; j < kNumJoints; ++j) y << std::string(JointName(j));
  y << YAML::EndSeq;
  if (options.write_masks) {
    y << YAML::Key << "masks" << YAML::Value << "gt/masks/{view}/{frame:06d}.png";
  }
  if (options.write_voxels) {
    y << YAML::Key << "voxels" << YAML::Value << "gt/voxels/{frame:06d}.bin";
  }
  y << YAML::Key << "people" << YAML::Value << YAML::BeginSeq;
  for (size_t i = 0; i < scene.people.size(); ++i) {
    const PersonSpec& p = scene.people[i];
    y << YAML::BeginMap << YAML::Key << "id" << YAML::Value << static_cast<int>(i + 1)
      << YAML::Key << "name" << YAML::Value << p.name << YAML::Key << "bvh" << YAML::Value
      << fs::path(p.bvh).filename().string() << YAML::Key << "build" << YAML::Value
      << BuildName(p.build) << YAML::Key << "height_m" << YAML::Value
      << studio.clips()[i].height_m * (p.height_m > 0 ? p.height_m / studio.clips()[i].height_m : 1)
      << YAML::EndMap;
  }
  y << YAML::EndSeq;
  y << YAML::EndMap;
  y << YAML::EndMap;
  std::string index = std::string(y.c_str()) + "\n";
  VOXCAP_RETURN_IF_ERROR(WriteFileAtomic(dir + "/dataset.yaml", index.data(), index.size()));

  stats.render_seconds = render_ns.load() * 1e-9;
  stats.encode_seconds = encode_ns.load() * 1e-9;
  stats.wall_seconds = std::chrono::duration<double>(Clock::now() - wall0).count();
  stats.bytes = bytes.load();
  return stats;
}

}  // namespace voxcap
