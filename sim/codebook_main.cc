// voxcap-codebook: builds a pose codebook from BVH clips and describes one.
// docs/pose.md has examples; docs/codebook-format.md the file layout.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include <CLI/CLI.hpp>
#include <tbb/global_control.h>

#include "sim/bvh.h"
#include "sim/codebook_builder.h"
#include "sim/mocap.h"
#include "sim/progress.h"

using namespace voxcap;

namespace {

int Fail(const Status& s) {
  std::fprintf(stderr, "voxcap-codebook: %s\n", s.ToString().c_str());
  return s.code() == StatusCode::kInvalidArgument ? 2 : 1;
}

// Files as given; directories contribute their *.bvh files, recursively, sorted.
StatusOr<std::vector<std::string>> ExpandClips(const std::vector<std::string>& inputs,
                                               const std::vector<std::string>& exclude) {
  std::vector<std::string> out;
  for (const std::string& in : inputs) {
    std::error_code ec;
    if (std::filesystem::is_directory(in, ec)) {
      std::vector<std::string> found;
      for (const auto& e : std::filesystem::recursive_directory_iterator(in))
        if (e.is_regular_file() && e.path().extension() == ".bvh") found.push_back(e.path().string());
      std::sort(found.begin(), found.end());
      out.insert(out.end(), found.begin(), found.end());
    } else if (std::filesystem::is_regular_file(in, ec)) {
      out.push_back(in);
    } else {
      return NotFoundError(in + ": no such clip file or directory");
    }
  }
  std::erase_if(out, [&](const std::string& p) {
    const std::string name = std::filesystem::path(p).filename().string();
    return std::any_of(exclude.begin(), exclude.end(),
                       [&](const std::string& x) { return name.find(x) != std::string::npos; });
  });
  if (out.empty()) return InvalidArgumentError("no clips left to build from");
  return out;
}

int BuildCommand(const std::vector<std::string>& inputs, const std::vector<std::string>& exclude,
          const std::string& out, CodebookBuildOptions o, const std::string& render) {
  // Both values set the option: the builder's default is hull, so "solid"
  // must be said explicitly (until 2026-12-25 it was not, and every
  // `--render solid` build was a hull one; docs/pose.md).
  if (render == "hull") o.render = CodebookRender::kHull;
  else if (render == "solid") o.render = CodebookRender::kSolid;
  else return Fail(InvalidArgumentError("--render: solid or hull"));
  StatusOr<std::vector<std::string>> clips = ExpandClips(inputs, exclude);
  if (!clips.ok()) return Fail(clips.status());
  o.clips = *clips;
  std::fprintf(stderr, "codebook: %zu clips, %.0f poses/s, mirror %s, dedup %.0f mm, %.0f mm voxels, %s\n",
               o.clips.size(), o.sample_fps, o.mirror ? "on" : "off", o.dedup_m * 1e3,
               o.voxel_size_m * 1e3, render.c_str());
  std::map<std::string, std::unique_ptr<ProgressBar>> bars;
  CodebookBuildStats stats;
  StatusOr<std::unique_ptr<Codebook>> cb = BuildCodebook(
      o,
      [&](const char* stage, int64_t done, int64_t total) {
        auto& bar = bars[stage];
        if (!bar) bar = std::make_unique<ProgressBar>(stage, static_cast<int>(total), "items");
        bar->Update(static_cast<int>(done));
      },
      &stats);
  if (!cb.ok()) return Fail(cb.status());
  if (Status s = (*cb)->Save(out); !s.ok()) return Fail(s);
  std::printf("wrote %s: %lld entries from %lld sampled poses (%zu clips) in %.1f s, %.1f MB in memory\n",
              out.c_str(), static_cast<long long>(stats.kept),
              static_cast<long long>(stats.sampled), o.clips.size(), stats.seconds,
              (*cb)->MemoryBytes() / 1e6);
  return 0;
}

int Info(const std::string& path) {
  StatusOr<std::unique_ptr<Codebook>> cb = Codebook::Load(path);
  if (!cb.ok()) return Fail(cb.status());
  const Codebook& c = **cb;
  int64_t transitions = 0;
  for (int i = 0; i < c.size(); ++i) transitions += static_cast<int64_t>(c.Successors(i).size());
  std::printf("%s: version %u, %d entries, %zu clips, %.0f mm voxels, %s render, "
              "reference height %.2f m, %.2f successors per entry, %.1f MB in memory\n",
              path.c_str(), kCodebookVersion, c.size(), c.info().clips.size(),
              c.info().voxel_size_m * 1e3,
              c.info().render == CodebookRender::kHull ? "hull" : "solid",
              c.info().reference_height_m, double(transitions) / c.size(), c.MemoryBytes() / 1e6);
  std::map<int, int> per_clip;
  for (int i = 0; i < c.size(); ++i) ++per_clip[c.Clip(i)];
  for (const auto& [clip, n] : per_clip)
    std::printf("  %-40s %7d entries\n", c.info().clips[clip].c_str(), n);
  return 0;
}

// Per clip, its skeleton family and the proportions the family's joint
// placement gives (median over the clip, divided by the standing height),
// then the median per family: how alike the families place the neck,
// shoulders, hips and head (docs/skeleton.md).
int BonesCommand(const std::vector<std::string>& inputs, bool markdown) {
  StatusOr<std::vector<std::string>> clips = ExpandClips(inputs, {});
  if (!clips.ok()) return Fail(clips.status());
  struct Ratio {
    const char* name;
    int a, b;  // the distance between joints a and b
  };
  // The two "width" ones are left to right; the limbs are the left side's.
  const std::vector<Ratio> ratios = {
      {"shoulder_width", kLShoulder, kRShoulder}, {"hip_width", kLHip, kRHip},
      {"pelvis_chest", kPelvis, kChest},          {"chest_neck", kChest, kNeck},
      {"neck_head", kNeck, kHead},                {"head_top", kHead, kHeadTop},
      {"neck_shoulder", kNeck, kLShoulder},       {"upper_arm", kLShoulder, kLElbow},
      {"forearm", kLElbow, kLWrist},              {"thigh", kLHip, kLKnee},
      {"shin", kLKnee, kLAnkle}};
  // family -> per clip: the ratios, then the clip's standing height
  std::map<std::string, std::vector<std::vector<double>>> by_family;
  auto median = [](std::vector<double> v) {
    if (v.empty()) return std::nan("");
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  if (!markdown) std::printf("{\"clips\": [\n");
  bool first = true;
  for (const std::string& path : *clips) {
    StatusOr<BvhMotion> bvh = ReadBvh(path);
    if (!bvh.ok()) return Fail(bvh.status());
    const std::string family = SkeletonFamily(*bvh);
    StatusOr<MocapClip> clip = ClipFromBvh(*bvh, path, {});
    if (!clip.ok()) return Fail(clip.status());
    std::vector<double> row;
    const size_t step = std::max<size_t>(1, static_cast<size_t>(clip->fps / 10));  // ~10 samples a second
    for (const Ratio& r : ratios) {
      std::vector<double> d;
      for (size_t f = 0; f < clip->frames.size(); f += step) {
        const BodyPoints& p = clip->frames[f];
        d.push_back((p[r.a] - p[r.b]).norm() / clip->height_m);
      }
      row.push_back(median(d));
    }
    row.push_back(clip->height_m);
    by_family[family].push_back(row);
    if (!markdown) {
      std::printf("%s {\"clip\": \"%s\", \"family\": \"%s\", \"height_m\": %.3f", first ? " " : ",",
                  std::filesystem::path(path).filename().string().c_str(), family.c_str(), clip->height_m);
      for (size_t k = 0; k < ratios.size(); ++k) std::printf(", \"%s\": %.4f", ratios[k].name, row[k]);
      std::printf("}\n");
      first = false;
    }
  }
  if (!markdown) {
    std::printf("]}\n");
    return 0;
  }
  std::printf("| family | clips | height (m) |");
  for (const Ratio& r : ratios) std::printf(" %s |", r.name);
  std::printf("\n|---|---|---|");
  for (size_t k = 0; k < ratios.size(); ++k) std::printf("---|");
  std::printf("\n");
  for (const auto& [family, rows] : by_family) {
    std::vector<double> heights;
    for (const auto& row : rows) heights.push_back(row.back());
    std::printf("| %s | %zu | %.2f |", family.c_str(), rows.size(), median(heights));
    for (size_t k = 0; k < ratios.size(); ++k) {
      std::vector<double> v;
      for (const auto& row : rows) v.push_back(row[k]);
      std::printf(" %.3f |", median(v));
    }
    std::printf("\n");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"voxcap-codebook: pose codebooks from motion capture"};
  int threads = 0;
  app.add_option("--threads", threads, "worker threads (default: all cores)");
  app.require_subcommand(1);

  auto* build = app.add_subcommand("build", "build a codebook from BVH clips");
  std::vector<std::string> inputs, exclude;
  std::string out, render = "hull";
  CodebookBuildOptions o;
  double dedup_mm = o.dedup_m * 1e3, voxel_mm = o.voxel_size_m * 1e3;
  bool no_mirror = false;
  build->add_option("clips", inputs, "BVH files or directories (searched recursively)")->required();
  build->add_option("-o,--out", out, "codebook file to write")->required();
  build->add_option("--exclude", exclude, "leave out clips whose file name contains this");
  build->add_option("--voxel-mm", voxel_mm, "voxel size the entries are rendered at (mm)")
      ->capture_default_str();
  build->add_option("--fps", o.sample_fps, "poses sampled per second of clip")->capture_default_str();
  build->add_option("--dedup-mm", dedup_mm,
                    "merge poses whose joints all lie within this distance (mm; 0 keeps all)")
      ->capture_default_str();
  build->add_flag("--no-mirror", no_mirror, "leave out the left-right mirrored poses");
  build->add_option("--seed", o.seed, "seed of the entries' sub-voxel placement (another seed, another "
                                      "equally valid codebook: how much results depend on it)")
      ->capture_default_str();
  bool parallel_index = false;
  build->add_flag("--parallel-index", parallel_index,
                  "insert the index's entries on all threads: about twice as fast on two cores, but "
                  "every build gets another graph (other retrievals, other skeletons)");
  build->add_option("--render", render, "solid body voxels, or the visual hull of a virtual ring rig")
      ->capture_default_str();

  auto* info = app.add_subcommand("info", "describe a codebook");
  std::string info_path;
  info->add_option("codebook", info_path, "codebook file")->required();

  auto* bones = app.add_subcommand("bones", "skeleton family and proportions of BVH clips (docs/skeleton.md)");
  std::vector<std::string> bone_inputs;
  bool markdown = false;
  bones->add_option("clips", bone_inputs, "BVH files or directories (searched recursively)")->required();
  bones->add_flag("--markdown", markdown, "a table of the median per family instead of JSON per clip");

  CLI11_PARSE(app, argc, argv);
  std::unique_ptr<tbb::global_control> limit;
  if (threads > 0)
    limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                  threads);
  if (*build) {
    o.dedup_m = dedup_mm * 1e-3;
    o.voxel_size_m = static_cast<float>(voxel_mm * 1e-3);
    o.mirror = !no_mirror;
    o.index.deterministic = !parallel_index;
    return BuildCommand(inputs, exclude, out, o, render);
  }
  if (*bones) return BonesCommand(bone_inputs, markdown);
  return Info(info_path);
}
