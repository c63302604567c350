#include "sim/dataset.h"

#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <tbb/parallel_for.h>
#include <yaml-cpp/yaml.h>

#include "sim/jpeg.h"

namespace voxcap {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
constexpr char kVoxMagic[8] = {'V', 'X', 'V', 'O', 'X', '0', '0', '1'};

// Paths in an index or manifest are relative to its folder unless absolute.
std::string InDir(const std::string& dir, const std::string& p) {
  return fs::path(p).is_absolute() ? p : (fs::path(dir) / p).string();
}

std::string Frame6(int i) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "%06d", i);
  return buf;
}

std::string ImagePath(const std::string& dir, const std::string& sub, const std::string& view,
                      int i, const char* ext) {
  return dir + "/" + sub + "/" + view + "/" + Frame6(i) + ext;
}

Status ReadJpegFile(const std::string& path, cv::Mat* out) {
  VOXCAP_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes, ReadFileBytes(path));
  StatusOr<cv::Mat> img = DecodeJpeg(bytes.data(), bytes.size());
  if (!img.ok()) return img.status().WithPrefix(path);
  *out = std::move(*img);
  return OkStatus();
}

Status MakeDirs(const std::string& d) {
  std::error_code ec;
  fs::create_directories(d, ec);
  if (ec) return UnavailableError(d + ": cannot create directory: " + ec.message());
  return OkStatus();
}

}  // namespace

Status WriteVoxelFile(const std::string& path, const Volume& vol, const std::vector<int>& ids,
                      const std::vector<std::vector<uint32_t>>& per_person) {
  std::string buf(kVoxMagic, 8);
  auto put = [&](const void* p, size_t n) { buf.append(static_cast<const char*>(p), n); };
  const uint32_t dims[3] = {static_cast<uint32_t>(vol.dims.x()), static_cast<uint32_t>(vol.dims.y()),
                            static_cast<uint32_t>(vol.dims.z())};
  put(dims, sizeof(dims));
  const float geo[4] = {static_cast<float>(vol.voxel_size), static_cast<float>(vol.min_corner.x()),
                        static_cast<float>(vol.min_corner.y()),
                        static_cast<float>(vol.min_corner.z())};
  put(geo, sizeof(geo));
  const uint32_t n = static_cast<uint32_t>(per_person.size());
  put(&n, 4);
  for (size_t i = 0; i < per_person.size(); ++i) {
    const uint32_t id = static_cast<uint32_t>(ids[i]);
    const uint32_t count = static_cast<uint32_t>(per_person[i].size());
    put(&id, 4);
    put(&count, 4);
    put(per_person[i].data(), size_t{count} * 4);
  }
  return WriteFileAtomic(path, buf.data(), buf.size());
}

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
    write_jpeg(img, ImagePath(dir, "background", studio.rig().cameras[v].name, b, ".jpg"));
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
      write_jpeg(img, ImagePath(dir, "frames", name, f, ".jpg"));
      if (options.write_masks) {
        std::vector<uint8_t> png;
        if (!cv::imencode(".png", ids, png, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
          fail(InternalError("PNG encode failed"));
          return;
        }
        Status s = WriteFileAtomic(ImagePath(dir, "gt/masks", name, f, ".png"), png.data(),
                                   png.size());
        bytes += static_cast<int64_t>(png.size());
        if (!s.ok()) fail(s);
      }
    }
    if (options.write_voxels) {
      const VoxelTruth vox = studio.Voxels(truth);
      std::vector<int> ids;
      for (const PersonTruth& p : truth.people) ids.push_back(p.id);
      Status s = WriteVoxelFile(dir + "/gt/voxels/" + Frame6(f) + ".bin", studio.volume(), ids,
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

// ------------------------------- reading --------------------------------

struct Dataset::Video {
  std::string path;
  cv::VideoCapture cap;
  int next = 0;
  int frames = 0;
  Status Open() {
    cap.release();
    if (!fs::exists(path)) return NotFoundError(path + ": video file not found");
    try {
      if (!cap.open(path)) return InvalidArgumentError(path + ": cannot open video");
    } catch (const cv::Exception& e) {
      return InvalidArgumentError(path + ": cannot open video: " + e.err);
    }
    next = 0;
    return OkStatus();
  }
  Status Read(int f, cv::Mat* out) {
    if (f < next) VOXCAP_RETURN_IF_ERROR(Open());
    while (next < f) {
      if (!cap.grab()) return OutOfRangeError(path + ": video ends before frame " + std::to_string(f));
      ++next;
    }
    if (!cap.read(*out) || out->empty()) {
      return OutOfRangeError(path + ": cannot decode frame " + std::to_string(f));
    }
    ++next;
    if (out->type() != CV_8UC3) return DataLossError(path + ": video frames are not 8-bit BGR");
    return OkStatus();
  }
  Status Count() {
    VOXCAP_RETURN_IF_ERROR(Open());
    frames = 0;
    while (cap.grab()) ++frames;
    return Open();
  }
};

Dataset::~Dataset() = default;

StatusOr<std::unique_ptr<Dataset>> Dataset::Open(const std::string& path) {
  std::string index = path;
  if (fs::is_directory(path)) index = (fs::path(path) / "dataset.yaml").string();
  if (!fs::exists(index)) {
    return NotFoundError(index + ": no dataset index (expected a dataset directory with "
                         "dataset.yaml, or a manifest .yaml)");
  }
  YAML::Node y;
  try {
    y = YAML::LoadFile(index);
  } catch (const YAML::Exception& e) {
    return InvalidArgumentError(index + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  std::unique_ptr<Dataset> ds(new Dataset());
  ds->dir_ = fs::path(index).parent_path().string();
  if (ds->dir_.empty()) ds->dir_ = ".";
  try {
    if (!y["voxcap_dataset_version"] || y["voxcap_dataset_version"].as<int>() != 1) {
      return InvalidArgumentError(index + ": voxcap_dataset_version: missing or not 1");
    }
    const std::string kind = y["kind"] ? y["kind"].as<std::string>() : "";
    ds->name_ = y["name"] ? y["name"].as<std::string>() : fs::path(ds->dir_).filename().string();
    if (y["fps"]) ds->fps_ = y["fps"].as<double>();
    if (!(ds->fps_ >= 0.01 && ds->fps_ <= 10000)) return InvalidArgumentError(index + ": fps: must be in [0.01, 10000]");
    if (!y["rig"]) return InvalidArgumentError(index + ": rig: missing");
    VOXCAP_ASSIGN_OR_RETURN(ds->rig_, ReadRig(InDir(ds->dir_, y["rig"].as<std::string>())));
    if (kind == "studio") {
      ds->num_frames_ = y["frames"].as<int>();
      ds->num_background_ = y["background_frames"] ? y["background_frames"].as<int>() : 0;
      for (const auto& v : y["views"]) ds->view_names_.push_back(v.as<std::string>());
      if (ds->view_names_.size() != ds->rig_.cameras.size()) {
        return InvalidArgumentError(index + ": views: " + std::to_string(ds->view_names_.size()) +
                                    " views but the rig has " +
                                    std::to_string(ds->rig_.cameras.size()) + " cameras");
      }
      ds->has_truth_ = static_cast<bool>(y["truth"]);
      ds->timestamps_.resize(ds->num_frames_);
      for (int f = 0; f < ds->num_frames_; ++f) {
        ds->timestamps_[f] = std::llround(f / ds->fps_ * 1e6);
      }
      if (ds->has_truth_) {
        ds->joints_.resize(ds->num_frames_);
        const std::string jpath = InDir(ds->dir_, y["truth"]["joints"].as<std::string>());
        std::ifstream in(jpath);
        if (!in) return NotFoundError(jpath + ": cannot open");
        std::string line;
        int lineno = 0;
        while (std::getline(in, line)) {
          ++lineno;
          if (line.empty()) continue;
          nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
          if (j.is_discarded() || !j.contains("frame")) {
            return DataLossError(jpath + ":" + std::to_string(lineno) + ": not a joints record");
          }
          const int f = j["frame"].get<int>();
          if (f < 0 || f >= ds->num_frames_) continue;
          ds->timestamps_[f] = j["timestamp_us"].get<int64_t>();
          for (const auto& p : j["people"]) {
            TruthPerson tp;
            tp.id = p["id"].get<int>();
            const auto& js = p["joints"];
            if (js.size() != static_cast<size_t>(kNumJoints)) {
              return DataLossError(jpath + ":" + std::to_string(lineno) + ": expected " +
                                   std::to_string(kNumJoints) + " joints");
            }
            for (int k = 0; k < kNumJoints; ++k) {
              tp.joints[k] = {js[k][0].get<double>(), js[k][1].get<double>(),
                              js[k][2].get<double>()};
            }
            ds->joints_[f].push_back(tp);
          }
        }
      }
    } else if (kind == "video") {
      const YAML::Node views = y["views"];
      if (!views || !views.IsSequence()) return InvalidArgumentError(index + ": views: missing");
      if (views.size() != ds->rig_.cameras.size()) {
        return InvalidArgumentError(index + ": views: " + std::to_string(views.size()) +
                                    " videos but the rig has " +
                                    std::to_string(ds->rig_.cameras.size()) + " cameras");
      }
      ds->num_frames_ = std::numeric_limits<int>::max();
      ds->num_background_ = std::numeric_limits<int>::max();
      for (size_t i = 0; i < views.size(); ++i) {
        const std::string field = index + ": views[" + std::to_string(i) + "]";
        if (!views[i]["video"]) return InvalidArgumentError(field + ".video: missing");
        auto v = std::make_unique<Video>();
        v->path = InDir(ds->dir_, views[i]["video"].as<std::string>());
        VOXCAP_RETURN_IF_ERROR(v->Count());
        cv::Mat first;
        VOXCAP_RETURN_IF_ERROR(v->Read(0, &first));
        const Camera& cam = ds->rig_.cameras[i];
        if (first.cols != cam.width || first.rows != cam.height) {
          return InvalidArgumentError(field + ".video: frames are " + std::to_string(first.cols) +
                                      "x" + std::to_string(first.rows) + " but camera '" +
                                      cam.name + "' is " + std::to_string(cam.width) + "x" +
                                      std::to_string(cam.height));
        }
        ds->num_frames_ = std::min(ds->num_frames_, v->frames);
        ds->view_names_.push_back(views[i]["name"] ? views[i]["name"].as<std::string>() : cam.name);
        ds->videos_.push_back(std::move(v));
        if (views[i]["background"]) {
          auto b = std::make_unique<Video>();
          b->path = InDir(ds->dir_, views[i]["background"].as<std::string>());
          VOXCAP_RETURN_IF_ERROR(b->Count());
          ds->num_background_ = std::min(ds->num_background_, b->frames);
          ds->background_videos_.push_back(std::move(b));
        }
      }
      if (ds->background_videos_.size() != ds->videos_.size()) ds->num_background_ = 0;
      if (ds->num_frames_ <= 0) return DataLossError(index + ": the videos have no frames");
      ds->timestamps_.resize(ds->num_frames_);
      // The frame index is the clock: container frame rates are often wrong.
      for (int f = 0; f < ds->num_frames_; ++f) {
        ds->timestamps_[f] = std::llround(f / ds->fps_ * 1e6);
      }
    } else {
      return InvalidArgumentError(index + ": kind: expected 'studio' or 'video', got '" + kind +
                                  "'");
    }
  } catch (const YAML::Exception& e) {
    return InvalidArgumentError(index + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  } catch (const nlohmann::json::exception& e) {
    return DataLossError(index + ": ground truth: " + e.what());
  }
  return ds;
}

namespace {
Status CheckIndex(const char* what, int index, int count) {
  if (index >= 0 && index < count) return OkStatus();
  return OutOfRangeError(std::string(what) + " " + std::to_string(index) + " outside 0.." +
                         std::to_string(count - 1));
}
}  // namespace

Status Dataset::ReadFrame(int frame, std::vector<cv::Mat>* views, int64_t* timestamp_us) {
  VOXCAP_RETURN_IF_ERROR(CheckIndex("frame", frame, num_frames_));
  views->resize(num_views());
  if (timestamp_us) *timestamp_us = timestamps_[frame];
  if (is_video()) {
    for (int v = 0; v < num_views(); ++v) VOXCAP_RETURN_IF_ERROR(videos_[v]->Read(frame, &(*views)[v]));
    return OkStatus();
  }
  for (int v = 0; v < num_views(); ++v) {
    VOXCAP_RETURN_IF_ERROR(
        ReadJpegFile(ImagePath(dir_, "frames", view_names_[v], frame, ".jpg"), &(*views)[v]));
  }
  return OkStatus();
}

Status Dataset::ReadBackground(int index, std::vector<cv::Mat>* views) {
  VOXCAP_RETURN_IF_ERROR(CheckIndex("background frame", index, num_background_));
  views->resize(num_views());
  for (int v = 0; v < num_views(); ++v) {
    if (is_video()) {
      VOXCAP_RETURN_IF_ERROR(background_videos_[v]->Read(index, &(*views)[v]));
      continue;
    }
    VOXCAP_RETURN_IF_ERROR(
        ReadJpegFile(ImagePath(dir_, "background", view_names_[v], index, ".jpg"), &(*views)[v]));
  }
  return OkStatus();
}

Status Dataset::ReadFrameJpeg(int frame, std::vector<std::vector<uint8_t>>* views,
                              int64_t* timestamp_us, int quality) {
  VOXCAP_RETURN_IF_ERROR(CheckIndex("frame", frame, num_frames_));
  views->resize(num_views());
  if (timestamp_us) *timestamp_us = timestamps_[frame];
  for (int v = 0; v < num_views(); ++v) {
    if (is_video()) {
      cv::Mat img;
      VOXCAP_RETURN_IF_ERROR(videos_[v]->Read(frame, &img));
      VOXCAP_RETURN_IF_ERROR(EncodeJpeg(img, quality, &(*views)[v]));
      continue;
    }
    VOXCAP_ASSIGN_OR_RETURN((*views)[v], ReadFileBytes(ImagePath(dir_, "frames", view_names_[v], frame, ".jpg")));
  }
  return OkStatus();
}

Status Dataset::ReadBackgroundJpeg(int index, std::vector<std::vector<uint8_t>>* views, int quality) {
  VOXCAP_RETURN_IF_ERROR(CheckIndex("background frame", index, num_background_));
  views->resize(num_views());
  for (int v = 0; v < num_views(); ++v) {
    if (is_video()) {
      cv::Mat img;
      VOXCAP_RETURN_IF_ERROR(background_videos_[v]->Read(index, &img));
      VOXCAP_RETURN_IF_ERROR(EncodeJpeg(img, quality, &(*views)[v]));
      continue;
    }
    VOXCAP_ASSIGN_OR_RETURN((*views)[v],
                            ReadFileBytes(ImagePath(dir_, "background", view_names_[v], index, ".jpg")));
  }
  return OkStatus();
}

Status Dataset::ReadTruthMasks(int frame, std::vector<cv::Mat>* masks) const {
  if (!has_truth_) return FailedPreconditionError(name_ + ": dataset has no ground truth");
  if (frame < 0 || frame >= num_frames_) return OutOfRangeError("frame out of range");
  masks->resize(num_views());
  for (int v = 0; v < num_views(); ++v) {
    const std::string p = ImagePath(dir_, "gt/masks", view_names_[v], frame, ".png");
    (*masks)[v] = cv::imread(p, cv::IMREAD_UNCHANGED);
    if ((*masks)[v].empty()) return NotFoundError(p + ": cannot read mask");
  }
  return OkStatus();
}

Status Dataset::ReadTruthVoxels(int frame, Volume* volume, std::vector<int>* ids,
                                std::vector<std::vector<uint32_t>>* per_person) const {
  if (!has_truth_) return FailedPreconditionError(name_ + ": dataset has no ground truth");
  const std::string p = dir_ + "/gt/voxels/" + Frame6(frame) + ".bin";
  VOXCAP_ASSIGN_OR_RETURN(std::vector<uint8_t> b, ReadFileBytes(p));
  size_t off = 0;
  auto get = [&](void* dst, size_t n) {
    if (off + n > b.size()) return false;
    std::memcpy(dst, b.data() + off, n);
    off += n;
    return true;
  };
  char magic[8];
  uint32_t dims[3];
  float geo[4];
  uint32_t n = 0;
  if (!get(magic, 8) || std::memcmp(magic, kVoxMagic, 8) != 0 || !get(dims, 12) || !get(geo, 16) ||
      !get(&n, 4) || n > 255) {
    return DataLossError(p + ": not a voxcap voxel file");
  }
  volume->dims = Eigen::Vector3i(dims[0], dims[1], dims[2]);
  volume->voxel_size = geo[0];
  volume->min_corner = Eigen::Vector3d(geo[1], geo[2], geo[3]);
  ids->clear();
  per_person->clear();
  for (uint32_t i = 0; i < n; ++i) {
    uint32_t id = 0, count = 0;
    if (!get(&id, 4) || !get(&count, 4) || off + size_t{count} * 4 > b.size()) {
      return DataLossError(p + ": truncated");
    }
    ids->push_back(static_cast<int>(id));
    per_person->emplace_back(count);
    get(per_person->back().data(), size_t{count} * 4);
  }
  return OkStatus();
}

}  // namespace voxcap
