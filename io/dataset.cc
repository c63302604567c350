#include "io/dataset.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <yaml-cpp/yaml.h>

#include "io/files.h"
#include "pipeline/codec/codec.h"

namespace voxcap {
namespace {

namespace fs = std::filesystem;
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

Status ReadJpegFile(const std::string& path, cv::Mat* out) {
  VOXCAP_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes, ReadFileBytes(path));
  StatusOr<cv::Mat> img = DecodeJpeg(bytes.data(), bytes.size());
  if (!img.ok()) return img.status().WithPrefix(path);
  *out = std::move(*img);
  return OkStatus();
}

}  // namespace

std::string DatasetImagePath(const std::string& dir, const std::string& sub, const std::string& view,
                             int frame, const char* ext) {
  return dir + "/" + sub + "/" + view + "/" + Frame6(frame) + ext;
}

std::string DatasetVoxelPath(const std::string& dir, int frame) {
  return dir + "/gt/voxels/" + Frame6(frame) + ".bin";
}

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

namespace {
constexpr uintmax_t kMaxManifestBytes = uintmax_t{16} << 20;
}  // namespace

StatusOr<std::unique_ptr<Dataset>> Dataset::Open(const std::string& path) {
  std::string index = path;
  if (fs::is_directory(path)) index = (fs::path(path) / "dataset.yaml").string();
  if (!fs::exists(index)) {
    return NotFoundError(index + ": no dataset index (expected a dataset directory with "
                         "dataset.yaml, or a manifest .yaml)");
  }
  // A manifest is a small text file: a device or FIFO named here (or a huge
  // file) would never finish reading.
  std::error_code ec;
  if (!fs::is_regular_file(index, ec)) return InvalidArgumentError(index + ": not a regular file");
  if (fs::file_size(index, ec) > kMaxManifestBytes) {
    return InvalidArgumentError(index + ": larger than " + std::to_string(kMaxManifestBytes >> 20) +
                                " MiB, not a dataset manifest");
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
        ReadJpegFile(DatasetImagePath(dir_, "frames", view_names_[v], frame, ".jpg"), &(*views)[v]));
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
        ReadJpegFile(DatasetImagePath(dir_, "background", view_names_[v], index, ".jpg"), &(*views)[v]));
  }
  return OkStatus();
}

Status Dataset::ReadJpegs(const std::vector<std::unique_ptr<Video>>& videos, const char* sub, int index,
                          std::vector<std::vector<uint8_t>>* views, int quality) {
  views->resize(num_views());
  for (int v = 0; v < num_views(); ++v) {
    if (is_video()) {
      cv::Mat img;
      VOXCAP_RETURN_IF_ERROR(videos[v]->Read(index, &img));
      VOXCAP_RETURN_IF_ERROR(EncodeJpeg(img, quality, &(*views)[v]));
      continue;
    }
    VOXCAP_ASSIGN_OR_RETURN((*views)[v], ReadFileBytes(DatasetImagePath(dir_, sub, view_names_[v], index, ".jpg")));
  }
  return OkStatus();
}

Status Dataset::ReadFrameJpeg(int frame, std::vector<std::vector<uint8_t>>* views, int64_t* timestamp_us,
                              int quality) {
  VOXCAP_RETURN_IF_ERROR(CheckIndex("frame", frame, num_frames_));
  if (timestamp_us) *timestamp_us = timestamps_[frame];
  return ReadJpegs(videos_, "frames", frame, views, quality);
}

Status Dataset::ReadBackgroundJpeg(int index, std::vector<std::vector<uint8_t>>* views, int quality) {
  VOXCAP_RETURN_IF_ERROR(CheckIndex("background frame", index, num_background_));
  return ReadJpegs(background_videos_, "background", index, views, quality);
}

Status Dataset::ReadTruthMasks(int frame, std::vector<cv::Mat>* masks) const {
  if (!has_truth_) return FailedPreconditionError(name_ + ": dataset has no ground truth");
  if (frame < 0 || frame >= num_frames_) return OutOfRangeError("frame out of range");
  masks->resize(num_views());
  for (int v = 0; v < num_views(); ++v) {
    const std::string p = DatasetImagePath(dir_, "gt/masks", view_names_[v], frame, ".png");
    (*masks)[v] = cv::imread(p, cv::IMREAD_UNCHANGED);
    if ((*masks)[v].empty()) return NotFoundError(p + ": cannot read mask");
  }
  return OkStatus();
}

Status Dataset::ReadTruthVoxels(int frame, Volume* volume, std::vector<int>* ids,
                                std::vector<std::vector<uint32_t>>* per_person) const {
  if (!has_truth_) return FailedPreconditionError(name_ + ": dataset has no ground truth");
  const std::string p = DatasetVoxelPath(dir_, frame);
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
