// voxcap-studio: renders scene files into datasets, imports per-camera OpenCV
// calibrations as a rig, and summarises datasets. docs/studio.md has examples.
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>

#include <CLI/CLI.hpp>
#include <tbb/global_control.h>

#include <opencv2/imgcodecs.hpp>

#include "io/dataset.h"
#include "sim/studio_dataset.h"
#include "sim/progress.h"
#include "sim/scene.h"
#include "sim/studio.h"

using namespace voxcap;

namespace {

int Fail(const Status& s) {
  std::fprintf(stderr, "voxcap-studio: %s\n", s.ToString().c_str());
  return s.code() == StatusCode::kInvalidArgument ? 2 : 1;
}

int Render(const std::string& scene_path, const std::string& out, int frames, bool no_truth) {
  StatusOr<SceneSpec> scene = LoadScene(scene_path);
  if (!scene.ok()) return Fail(scene.status());
  StatusOr<std::unique_ptr<Studio>> studio = Studio::Create(*scene);
  if (!studio.ok()) return Fail(studio.status());
  const int n = frames >= 0 ? std::min(frames, scene->num_frames) : scene->num_frames;
  std::fprintf(stderr, "scene '%s': %d people, %d views %dx%d, %d frames + %d background\n",
               scene->name.c_str(), static_cast<int>(scene->people.size()),
               (*studio)->num_views(), scene->rig.cameras[0].width, scene->rig.cameras[0].height,
               n, scene->num_background_frames);
  ProgressBar bar("rendering", n);
  WriteOptions opt;
  opt.max_frames = n;
  opt.write_masks = opt.write_voxels = !no_truth;
  opt.progress = [&](int done, int) { bar.Update(done); };
  StatusOr<WriteStats> stats = WriteStudioDataset(**studio, out, opt);
  if (!stats.ok()) return Fail(stats.status());
  const int images = stats->views * (stats->frames + scene->num_background_frames);
  std::printf("wrote %s: %d frames x %d views (%d images, %.1f MB) in %.1f s\n", out.c_str(),
              stats->frames, stats->views, images, stats->bytes / 1e6, stats->wall_seconds);
  std::printf("render %.2f ms per view (%.0f views/s per core), JPEG encode %.2f ms per view\n",
              1e3 * stats->render_seconds / images, images / stats->render_seconds,
              1e3 * stats->encode_seconds / images);
  return 0;
}

int ImportRig(const std::vector<std::string>& files, const std::string& out, double unit,
              int width, int height) {
  Rig rig;
  for (const std::string& f : files) {
    CameraFileOptions opt;
    opt.translation_unit_m = unit;
    opt.width = width;
    opt.height = height;
    // Cameras are named after their folder (cam1/config.xml -> cam1), else the file.
    const std::filesystem::path p(f);
    opt.name = p.has_parent_path() && p.parent_path().filename() != "."
                   ? p.parent_path().filename().string()
                   : p.stem().string();
    StatusOr<Camera> cam = ReadOpenCvCameraFile(f, opt);
    if (!cam.ok()) return Fail(cam.status());
    rig.cameras.push_back(*cam);
  }
  Status s = WriteRig(rig, out);
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s with %zu cameras\n", out.c_str(), rig.cameras.size());
  return 0;
}

int Info(const std::string& path) {
  StatusOr<std::unique_ptr<Dataset>> ds = Dataset::Open(path);
  if (!ds.ok()) return Fail(ds.status());
  const Dataset& d = **ds;
  std::printf("dataset '%s' (%s): %d views, %d frames, %d background frames, %.2f fps, %s\n",
              d.name().c_str(), d.is_video() ? "video" : "studio", d.num_views(), d.num_frames(),
              d.num_background_frames(), d.fps(),
              d.has_truth() ? "with ground truth" : "no ground truth");
  for (const Camera& c : d.rig().cameras) {
    const Eigen::Vector3d o = c.CenterWorld();
    std::printf("  %-8s %dx%d  f=%.1f  centre (%.2f, %.2f, %.2f) m\n", c.name.c_str(), c.width,
                c.height, c.fx, o.x(), o.y(), o.z());
  }
  return 0;
}

// A view's name as a file name part: the name when it is only letters,
// digits, '-', '_' and '.' (not leading), else "view<index>" (a rig's names
// may hold '/' or "..", which must not reach a path).
std::string FileSafe(const std::string& name, int index) {
  const bool safe = !name.empty() && name[0] != '.' &&
                    std::all_of(name.begin(), name.end(), [](unsigned char ch) {
                      return std::isalnum(ch) || ch == '-' || ch == '_' || ch == '.';
                    });
  return safe ? name : "view" + std::to_string(index);
}

// Writes every `every`-th frame of each view as DIR/fNNNNN_<view>.<format>
// (frame numbers zero-padded to five digits; <view> as FileSafe gives it),
// for tools outside voxcap that read images (bench/real_reference runs a 2D
// pose detector on them).
int Frames(const std::string& path, const std::string& out, int every, int first, int last,
           const std::string& format) {
  if (every < 1) return Fail(InvalidArgumentError("--every must be at least 1"));
  if (format != "png" && format != "ppm" && format != "jpg")
    return Fail(InvalidArgumentError("--format must be png, ppm or jpg"));
  StatusOr<std::unique_ptr<Dataset>> ds = Dataset::Open(path);
  if (!ds.ok()) return Fail(ds.status());
  Dataset& d = **ds;
  const int end = last >= 0 ? std::min(last + 1, d.num_frames()) : d.num_frames();
  if (first < 0 || first >= end)
    return Fail(InvalidArgumentError("--first is outside the dataset's " +
                                     std::to_string(d.num_frames()) + " frames"));
  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  if (ec) return Fail(InternalError("cannot create " + out + ": " + ec.message()));
  std::vector<cv::Mat> views;
  int written = 0;
  ProgressBar bar("frames", (end - first + every - 1) / every);
  for (int f = first; f < end; f += every) {
    Status s = d.ReadFrame(f, &views);
    if (!s.ok()) return Fail(s);
    char stem[16];
    std::snprintf(stem, sizeof stem, "f%05d_", f);
    for (int c = 0; c < d.num_views(); ++c) {
      const std::string file = out + "/" + stem + FileSafe(d.rig().cameras[c].name, c) + "." + format;
      if (!cv::imwrite(file, views[c])) return Fail(InternalError("cannot write " + file));
      ++written;
    }
    bar.Update((f - first) / every + 1);
  }
  std::printf("wrote %d images of %d views to %s\n", written, d.num_views(), out.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"voxcap-studio: synthetic multi-view studio and dataset tools"};
  app.require_subcommand(1);
  int threads = 0;
  app.add_option("--threads", threads, "worker threads (default: all cores)");

  auto* render = app.add_subcommand("render", "render a scene file into a dataset directory");
  std::string scene, out;
  int frames = -1;
  bool no_truth = false;
  render->add_option("--scene", scene, "scene file (YAML)")->required();
  render->add_option("--out", out, "output dataset directory")->required();
  render->add_option("--frames", frames, "render only the first N frames");
  render->add_flag("--no-truth", no_truth, "skip masks and voxels (joints are always written)");

  auto* import = app.add_subcommand("import-rig", "build a rig file from per-camera OpenCV files");
  std::vector<std::string> files;
  std::string rig_out;
  double unit = 1.0;
  int width = 0, height = 0;
  import->add_option("files", files, "one calibration file per camera")->required();
  import->add_option("--out", rig_out, "rig file to write (.yaml, .json or .xml)")->required();
  import->add_option("--translation-unit-m", unit,
                     "metres per translation unit in the files (0.001 for mm)");
  import->add_option("--width", width, "image width when the files do not say");
  import->add_option("--height", height, "image height when the files do not say");

  auto* info = app.add_subcommand("info", "summarise a dataset (directory or manifest)");
  std::string info_path;
  info->add_option("dataset", info_path)->required();

  auto* frames_cmd = app.add_subcommand("frames", "write a dataset's frames as image files");
  std::string frames_path, frames_out, frames_format = "png";
  int every = 1, first = 0, last = -1;
  frames_cmd->add_option("dataset", frames_path)->required();
  frames_cmd->add_option("--out", frames_out, "directory to write fNNNNN_<view>.<format> into")
      ->required();
  frames_cmd->add_option("--every", every, "write every N-th frame (default 1)");
  frames_cmd->add_option("--first", first, "first frame (default 0)");
  frames_cmd->add_option("--last", last, "last frame, inclusive (default: the last)");
  frames_cmd->add_option("--format", frames_format, "png (default), ppm or jpg");

  CLI11_PARSE(app, argc, argv);
  std::unique_ptr<tbb::global_control> limit;
  if (threads > 0) {
    limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                  threads);
  }
  if (*render) return Render(scene, out, frames, no_truth);
  if (*import) return ImportRig(files, rig_out, unit, width, height);
  if (*info) return Info(info_path);
  if (*frames_cmd) return Frames(frames_path, frames_out, every, first, last, frames_format);
  return 0;
}
