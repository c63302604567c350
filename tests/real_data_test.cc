// Real data nobody here made: the Utrecht INFOMCV 4-camera recording (one
// person on a chair) and PETS 2009 S2L1 View_001 (Debian's vtest.avi). No
// ground truth exists, so these check consistency: the hull carved from the
// four silhouettes must explain each silhouette, and the foreground must sit
// on the annotated pedestrians. Set VOXCAP_REAL_DATA_OUT=dir to write the
// pictures used in docs/segmentation.md.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <tinyxml2.h>

#include "bench/pose_score.h"
#include "pipeline/carve/carver.h"
#include "pipeline/geometry/triangulate.h"
#include "pipeline/pipeline.h"
#include "pipeline/pose/codebook.h"
#include "pipeline/segment/segmenter.h"
#include "io/dataset.h"

namespace voxcap {
namespace {

namespace fs = std::filesystem;
const std::string kSrc = VOXCAP_SOURCE_DIR;

const char* OutDir() { return std::getenv("VOXCAP_REAL_DATA_OUT"); }

// Every second empty-room frame, per view.
Status ReadBackgrounds(Dataset& d, std::vector<std::vector<cv::Mat>>* out) {
  out->assign(d.num_views(), {});
  std::vector<cv::Mat> views;
  for (int k = 0; k < d.num_background_frames(); k += 2) {
    VOXCAP_RETURN_IF_ERROR(d.ReadBackground(k, &views));
    for (int c = 0; c < d.num_views(); ++c) (*out)[c].push_back(views[c].clone());
  }
  return OkStatus();
}

// The floor region every camera sees, from 0 to 2 m high, as a voxel grid
// (the search covers -6..8 m in the earlier local helper; 8 m around the
// origin covers it).
Volume CommonVolume(const Rig& rig, double voxel) {
  StatusOr<Volume> v = VolumeSeenByAllCameras(rig, voxel, 2.0, 8.0);
  EXPECT_TRUE(v.ok()) << v.status().ToString();
  return v.ok() ? *v : Volume();
}

cv::Mat ProjectHull(const Hull& hull, const Volume& vol, const Camera& cam) {
  cv::Mat out(cam.height, cam.width, CV_8UC1, cv::Scalar(0));
  for (uint32_t v : hull.surface) {
    const Eigen::Vector3d lo = vol.min_corner + vol.voxel_size * vol.Coord(v).cast<double>();
    std::vector<cv::Point> pts;
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d p = lo + vol.voxel_size * Eigen::Vector3d(k & 1, (k >> 1) & 1, k >> 2);
      Eigen::Vector2d px;
      if (cam.Project(p, &px)) pts.emplace_back(static_cast<int>(std::lround(px.x())),
                                                static_cast<int>(std::lround(px.y())));
    }
    if (pts.size() < 3) continue;
    std::vector<cv::Point> poly;
    cv::convexHull(pts, poly);
    cv::fillConvexPoly(out, poly, cv::Scalar(255));
  }
  return out;
}

TEST(RealData, UuInfomcvHullExplainsEverySilhouette) {
  StatusOr<std::unique_ptr<Dataset>> ds =
      Dataset::Open(kSrc + "/tests/data/uu-infomcv-4cam-1person/dataset.yaml");
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  Dataset& d = **ds;
  const int nc = d.num_views();
  std::vector<std::vector<cv::Mat>> backgrounds;
  ASSERT_TRUE(ReadBackgrounds(d, &backgrounds).ok());
  std::vector<cv::Mat> views;
  std::vector<std::unique_ptr<Segmenter>> segs;
  for (int c = 0; c < nc; ++c) {
    auto s = ColourDistortionSegmenter::FromEmptyFrames(backgrounds[c], {});
    ASSERT_TRUE(s.ok());
    segs.push_back(std::move(*s));
  }
  const Volume vol = CommonVolume(d.rig(), 0.012);
  std::printf("uu-infomcv volume: min (%.2f, %.2f, 0), %dx%dx%d at %.0f mm\n", vol.min_corner.x(),
              vol.min_corner.y(), vol.dims.x(), vol.dims.y(), vol.dims.z(), vol.voxel_size * 1e3);
  StatusOr<ProjectionTable> table = ProjectionTable::Build(d.rig(), vol);
  ASSERT_TRUE(table.ok());
  // Pixels whose ray crosses the capture volume: foreground elsewhere (the
  // ceiling lights flicker in cam2) cannot be explained by any hull.
  std::vector<cv::Mat> in_volume(nc);
  for (int c = 0; c < nc; ++c) {
    const Camera& cam = d.rig().cameras[c];
    in_volume[c] = cv::Mat(cam.height, cam.width, CV_8UC1, cv::Scalar(0));
    const Eigen::Vector3d o = cam.CenterWorld(), lo = vol.min_corner, hi = vol.MaxCorner();
    for (int y = 0; y < cam.height; ++y) {
      for (int x = 0; x < cam.width; ++x) {
        const Eigen::Vector3d r = cam.RayWorld(Eigen::Vector2d(x, y));
        double t0 = 0, t1 = 1e9;
        for (int a = 0; a < 3; ++a) {
          const double ta = (lo[a] - o[a]) / r[a], tb = (hi[a] - o[a]) / r[a];
          t0 = std::max(t0, std::min(ta, tb));
          t1 = std::min(t1, std::max(ta, tb));
        }
        if (t0 <= t1) in_volume[c].at<uint8_t>(y, x) = 255;
      }
    }
  }
  std::vector<double> covered(nc, 0), explained(nc, 0), covered_raw(nc, 0);
  int frames = 0;
  for (int f = 100; f < d.num_frames(); f += 50) {
    ASSERT_TRUE(d.ReadFrame(f, &views).ok());
    std::vector<BitMask> masks(nc);
    for (int c = 0; c < nc; ++c) {
      // Real masks carry stray blobs (compression, reflections); the real
      // recording is what the optional blob clean-up is for.
      ASSERT_TRUE(segs[c]->Segment(views[c], &masks[c], nullptr).ok());
      CleanBlobs(&masks[c], 200, 400);
    }
    Hull hull;
    // No mask dilation here: it compensates the studio's exact pixel-centre
    // sampling; on real masks it only widens the hull's projection.
    CarveOptions opt;
    opt.dilate_masks = false;
    ASSERT_TRUE(Carver(&*table, opt).Carve(masks, &hull).ok());
    // The person: the largest group of voxels; everything carved is counted.
    ASSERT_GT(hull.voxels.size(), 1000u) << "frame " << f;

    for (int c = 0; c < nc; ++c) {
      const cv::Mat fg_all = masks[c].ToMat();
      const cv::Mat fg = fg_all & in_volume[c];
      const cv::Mat proj = ProjectHull(hull, vol, d.rig().cameras[c]);
      const double inter = cv::countNonZero(fg & proj);
      covered[c] += inter / std::max(1, cv::countNonZero(fg));
      covered_raw[c] += inter / std::max(1, cv::countNonZero(fg_all));
      explained[c] += inter / std::max(1, cv::countNonZero(proj));
      if (OutDir() && f == 300) {
        cv::Mat vis = views[c].clone();
        vis.setTo(cv::Scalar(40, 200, 40), proj);
        cv::addWeighted(views[c], 0.55, vis, 0.45, 0, vis);
        std::vector<std::vector<cv::Point>> contours;
        cv::findContours(fg_all.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
        cv::drawContours(vis, contours, -1, cv::Scalar(0, 0, 255), 1);
        cv::imwrite(std::string(OutDir()) + "/uu_hull_cam" + std::to_string(c + 1) + ".png", vis);
      }
    }
    ++frames;
  }
  for (int c = 0; c < nc; ++c) {
    covered[c] /= frames;
    covered_raw[c] /= frames;
    explained[c] /= frames;
    std::printf("uu-infomcv cam%d: foreground (inside the volume's projection) covered by the "
                "projected hull %.3f (all foreground %.3f), projected hull on foreground %.3f\n",
                c + 1, covered[c], covered_raw[c], explained[c]);
    EXPECT_GE(covered[c], 0.9) << "cam" << c + 1;
    EXPECT_GE(explained[c], 0.9) << "cam" << c + 1;
  }
}

}  // namespace
}  // namespace voxcap

namespace voxcap {
namespace {

struct Box {
  double xc, yc, w, h;
};

std::map<int, std::vector<Box>> ReadPetsBoxes(const std::string& path) {
  std::map<int, std::vector<Box>> out;
  tinyxml2::XMLDocument doc;
  if (doc.LoadFile(path.c_str()) != tinyxml2::XML_SUCCESS) return out;
  const auto* ds = doc.FirstChildElement("dataset");
  for (const auto* f = ds ? ds->FirstChildElement("frame") : nullptr; f;
       f = f->NextSiblingElement("frame")) {
    std::vector<Box>& boxes = out[f->IntAttribute("number")];
    const auto* list = f->FirstChildElement("objectlist");
    for (const auto* o = list ? list->FirstChildElement("object") : nullptr; o;
         o = o->NextSiblingElement("object")) {
      const auto* b = o->FirstChildElement("box");
      if (b) boxes.push_back({b->DoubleAttribute("xc"), b->DoubleAttribute("yc"),
                              b->DoubleAttribute("w"), b->DoubleAttribute("h")});
    }
  }
  return out;
}

// PETS 2009 S2L1 View_001 with no empty frames: the background comes from the
// busy clip itself (temporal median), then every 5th frame is segmented.
TEST(RealData, PetsForegroundSitsOnTheAnnotatedPedestrians) {
  const std::string video = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";
  if (!fs::exists(video)) GTEST_SKIP() << video << " missing: scripts/setup.sh installs opencv-doc";
  const auto boxes = ReadPetsBoxes(kSrc + "/tests/data/pets2009-s2l1/PETS2009-S2L1.xml");
  ASSERT_GT(boxes.size(), 700u);
  cv::VideoCapture cap(video);
  ASSERT_TRUE(cap.isOpened());
  std::vector<cv::Mat> frames;
  for (cv::Mat f; cap.read(f);) frames.push_back(f.clone());
  ASSERT_EQ(frames.size(), 795u);
  std::vector<cv::Mat> clip;
  for (size_t i = 0; i < frames.size(); i += 13) clip.push_back(frames[i]);
  SegmentOptions opt;
  opt.min_blob_px = 30;  // compression blocks on an outdoor scene
  auto seg = ColourDistortionSegmenter::FromBusyClip(clip, opt);
  ASSERT_TRUE(seg.ok()) << seg.status().ToString();
  int64_t boxes_total = 0, boxes_hit = 0, fg_total = 0, fg_outside = 0;
  for (size_t f = 0; f < frames.size(); f += 5) {
    BitMask mask;
    ASSERT_TRUE((*seg)->Segment(frames[f], &mask, nullptr).ok());
    const auto it = boxes.find(static_cast<int>(f));
    const std::vector<Box> none;
    const std::vector<Box>& bs = it == boxes.end() ? none : it->second;
    cv::Mat inside(mask.height(), mask.width(), CV_8UC1, cv::Scalar(0));
    for (const Box& b : bs) {
      const cv::Rect r = cv::Rect(static_cast<int>(b.xc - b.w / 2), static_cast<int>(b.yc - b.h / 2),
                                  static_cast<int>(b.w), static_cast<int>(b.h)) &
                         cv::Rect(0, 0, mask.width(), mask.height());
      if (r.area() == 0) continue;
      int64_t on = 0;
      for (int y = r.y; y < r.y + r.height; ++y)
        for (int x = r.x; x < r.x + r.width; ++x) on += mask.Get(x, y);
      ++boxes_total;
      boxes_hit += on >= 0.3 * r.area();
      inside(r).setTo(255);
    }
    for (int y = 0; y < mask.height(); ++y)
      for (int x = 0; x < mask.width(); ++x) {
        if (!mask.Get(x, y)) continue;
        ++fg_total;
        fg_outside += inside.at<uint8_t>(y, x) == 0;
      }
    if (OutDir() && f == 400) {
      cv::Mat vis = frames[f].clone();
      vis.setTo(cv::Scalar(0, 0, 255), mask.ToMat());
      cv::addWeighted(frames[f], 0.5, vis, 0.5, 0, vis);
      for (const Box& b : bs) {
        cv::rectangle(vis, cv::Rect(static_cast<int>(b.xc - b.w / 2), static_cast<int>(b.yc - b.h / 2),
                                    static_cast<int>(b.w), static_cast<int>(b.h)),
                      cv::Scalar(0, 255, 0), 1);
      }
      cv::imwrite(std::string(OutDir()) + "/pets_frame400.png", vis);
    }
  }
  const double hit = static_cast<double>(boxes_hit) / boxes_total;
  const double outside = static_cast<double>(fg_outside) / fg_total;
  std::printf("PETS S2L1 View_001: %lld boxes, %.3f with >= 30 %% foreground; %.3f of the "
              "foreground outside every box\n", static_cast<long long>(boxes_total), hit, outside);
  EXPECT_GE(hit, 0.8);
  EXPECT_LE(outside, 0.35);
}


// Skeletons on the real recording: the whole pipeline (sparse segmentation +
// carving at 30 mm, labeling, pose) on all 426 frames, once for the tests
// below. No motion-capture truth exists; the references are steadiness, a 2D
// detector's keypoints triangulated across the four views, and each view's
// silhouette of the carved hull. VOXCAP_REAL_DATA_OUT=dir writes every
// camera's view of frames 150 and 300 with the skeleton drawn (docs/pose.md).
struct UuRun {
  Rig rig;
  int frames = 0;
  int people_max = 0;
  std::map<int64_t, std::vector<PersonPose>> poses;  // by the frame they are of
  std::map<int64_t, Hull> hulls;  // frames of the keypoint reference only
  std::vector<cv::Mat> views300;  // frame 300's images, when VOXCAP_REAL_DATA_OUT is set
};

// Frames the keypoint reference holds: every 5th (scripts/real_reference.sh).
bool InReference(int f) { return f % 5 == 0; }

// MoveNet's detections of the reference frames
// (tests/data/uu-infomcv-4cam-1person/movenet_keypoints.json, one person
// per image; with `every_frame`, movenet_keypoints_all.json, of every
// frame), per frame and view of `rig`.
std::map<int, std::vector<std::vector<Detection2D>>> ReferenceDetections(const Rig& rig, bool every_frame = false) {
  std::map<int, std::vector<std::vector<Detection2D>>> frames;
  std::ifstream in(kSrc + "/tests/data/uu-infomcv-4cam-1person/movenet_keypoints" + (every_frame ? "_all" : "") +
                   ".json");
  EXPECT_TRUE(in.good());
  if (!in.good()) return frames;
  const nlohmann::json ref = nlohmann::json::parse(in);
  const size_t nv = rig.cameras.size();
  for (const nlohmann::json& im : ref.at("images")) {
    const std::string file = im.at("file");
    const int f = std::stoi(file.substr(1, 5));
    int view = -1;
    for (size_t c = 0; c < nv; ++c)
      if (file.find("_" + rig.cameras[c].name + ".") != std::string::npos) view = static_cast<int>(c);
    EXPECT_GE(view, 0) << file;
    if (view < 0) continue;
    auto& slot = frames[f];
    slot.resize(nv);
    Detection2D d;
    for (int i = 0; i < kCocoKeypoints; ++i)
      d[static_cast<size_t>(i)] = {im["keypoints"][i][0].get<double>(), im["keypoints"][i][1].get<double>(),
                                   im["keypoints"][i][2].get<float>()};
    slot[static_cast<size_t>(view)].push_back(d);
  }
  return frames;
}

// Reprojection of a skeleton's limb joints (COCO 5..16 = voxcap 5..16)
// onto the detections it is compared with, over keypoints scored >= 0.3 (px).
void ReprojectLimbs(const Rig& rig, const JointPositions& j, const std::vector<std::vector<Detection2D>>& views,
                    std::vector<double>* px) {
  for (size_t c = 0; c < rig.cameras.size() && c < views.size(); ++c)
    for (const Detection2D& d : views[c])
      for (int k = kLShoulder; k <= kRAnkle; ++k) {
        if (d[static_cast<size_t>(k)].confidence < 0.3f) continue;
        Eigen::Vector2d p;
        if (!rig.cameras[c].Project(j[k].cast<double>(), &p)) continue;
        px->push_back((p - Eigen::Vector2d(d[static_cast<size_t>(k)].x, d[static_cast<size_t>(k)].y)).norm());
      }
}

// `hybrid`: MoveNet's detections of every frame beside its images.
UuRun* MakeUuRun(bool hybrid) {
  {
    auto* r = new UuRun;
    StatusOr<std::unique_ptr<Dataset>> ds =
        Dataset::Open(kSrc + "/tests/data/uu-infomcv-4cam-1person/dataset.yaml");
    EXPECT_TRUE(ds.ok()) << ds.status().ToString();
    if (!ds.ok()) return r;
    Dataset& d = **ds;
    r->rig = d.rig();
    r->rig.volume = CommonVolume(r->rig, 0.03);
    // The shipped default codebook: the skeletons a user of this build gets
    // on a recording nobody here staged (no ground truth to hold out from).
    StatusOr<std::unique_ptr<Codebook>> cb = Codebook::Load(VOXCAP_DEFAULT_CODEBOOK);
    EXPECT_TRUE(cb.ok()) << cb.status().ToString();
    if (!cb.ok()) return r;
    // VOXCAP_REAL_DATA_SILHOUETTE_WEIGHT=w measures the fit's silhouette
    // term (off by default) on this recording (docs/pose.md, "The
    // silhouettes in the fit"); unset, the shipped options.
    PipelineOptions options;
    if (const char* w = std::getenv("VOXCAP_REAL_DATA_SILHOUETTE_WEIGHT"))
      options.pose.refine.silhouette_weight = std::strtof(w, nullptr);
    StatusOr<std::unique_ptr<CapturePipeline>> pipe =
        CapturePipeline::Create(r->rig, options, std::shared_ptr<const Codebook>(std::move(*cb)));
    EXPECT_TRUE(pipe.ok()) << pipe.status().ToString();
    if (!pipe.ok()) return r;
    std::vector<std::vector<cv::Mat>> backgrounds;
    EXPECT_TRUE(ReadBackgrounds(d, &backgrounds).ok());
    EXPECT_TRUE((*pipe)->SetBackground(backgrounds).ok());
    const auto detections =
        hybrid ? ReferenceDetections(r->rig, true) : std::map<int, std::vector<std::vector<Detection2D>>>{};
    std::vector<cv::Mat> views;
    for (int f = 0; f < d.num_frames(); ++f) {
      const Status read = d.ReadFrame(f, &views);
      EXPECT_TRUE(read.ok()) << read.ToString();
      if (!read.ok()) break;
      FrameOutput out;
      const auto seen = detections.find(f);
      const Status s = (*pipe)->Process(views, f, static_cast<int64_t>(f * 1e6 / d.fps()), &out,
                                        seen != detections.end() ? &seen->second : nullptr);
      EXPECT_TRUE(s.ok()) << s.ToString();
      if (!s.ok()) break;
      ++r->frames;
      r->people_max = std::max(r->people_max, static_cast<int>(out.poses.size()));
      for (const PersonPose& p : out.poses) r->poses[p.frame].push_back(p);
      if (InReference(f)) r->hulls[f] = out.hull;
      if (OutDir() && f == 300)
        for (const cv::Mat& v : views) r->views300.push_back(v.clone());
      if (OutDir() && !hybrid && (f == 150 || f == 300)) {
        for (int c = 0; c < d.num_views(); ++c) {
          cv::Mat vis = views[c].clone();
          for (const PersonPose& p : out.poses)
            DrawSkeleton(r->rig.cameras[c], p.joints, cv::Scalar(0, 0, 255), &vis);
          cv::imwrite(std::string(OutDir()) + "/uu_pose_f" + std::to_string(f) + "_cam" +
                          std::to_string(c + 1) + ".png", vis);
        }
      }
    }
    return r;
  }
}

const UuRun& RunUu() {
  static const UuRun* run = MakeUuRun(false);
  return *run;
}
const UuRun& RunUuHybrid() {
  static const UuRun* run = MakeUuRun(true);
  return *run;
}

// The steadiness check: the largest move of any joint between consecutive
// frames.
TEST(RealData, UuInfomcvSkeletonIsSteady) {
  const UuRun& run = RunUu();
  ASSERT_GT(run.frames, 0);
  double max_jump = 0;
  int jump_frame = -1, jump_joint = -1, posed = 0;
  for (const auto& [f, ps] : run.poses)
    for (const PersonPose& p : ps) {
      ++posed;
      auto prev = run.poses.find(f - 1);
      if (prev == run.poses.end()) continue;
      for (const PersonPose& q : prev->second) {
        if (q.track != p.track) continue;
        for (int j = 0; j < kNumJoints; ++j) {
          const double m = (p.joints[j] - q.joints[j]).norm();
          if (m > max_jump) max_jump = m, jump_frame = static_cast<int>(f), jump_joint = j;
        }
      }
    }
  std::printf("uu-infomcv skeletons: %d poses over %d frames (at most %d people at once); largest "
              "joint move between consecutive frames %.3f m (%s, frame %d)\n",
              posed, run.frames, run.people_max, max_jump,
              jump_joint >= 0 ? std::string(JointName(jump_joint)).c_str() : "-", jump_frame);
  EXPECT_GE(posed, run.frames * 9 / 10);  // the person is posed in (almost) every frame
  EXPECT_EQ(run.people_max, 1);
  EXPECT_LT(max_jump, 0.3);
}

// The limbs against a 2D detector: MoveNet's keypoints of every 5th frame
// (tests/data/uu-infomcv-4cam-1person/movenet_keypoints.json) triangulated
// where at least three of the four views agree within 10 px, against
// voxcap's shoulders, elbows, wrists, hips, knees and ankles (COCO indices 5
// to 16 are voxcap's joints 5 to 16). A reference joint with no voxcap pose
// counts as a miss. The detector and the mocap skeletons place hips and
// shoulders a few centimetres differently, so this is a bound on gross
// errors, not a millimetre score.
TEST(RealData, UuInfomcvSkeletonMatchesTriangulatedKeypoints) {
  const UuRun& run = RunUu();
  ASSERT_GT(run.frames, 0);
  std::ifstream in(kSrc + "/tests/data/uu-infomcv-4cam-1person/movenet_keypoints.json");
  ASSERT_TRUE(in.good());
  const nlohmann::json ref = nlohmann::json::parse(in);
  // file fNNNNN_camK.ppm -> (frame, view)
  std::map<int, std::vector<std::optional<std::array<Eigen::Vector3d, 17>>>> detected;
  for (const nlohmann::json& im : ref.at("images")) {
    const std::string file = im.at("file");
    const int f = std::stoi(file.substr(1, 5));
    int view = -1;
    for (int c = 0; c < static_cast<int>(run.rig.cameras.size()); ++c)
      if (file.find("_" + run.rig.cameras[c].name + ".") != std::string::npos) view = c;
    ASSERT_GE(view, 0) << file;
    auto& slot = detected[f];
    slot.resize(run.rig.cameras.size());
    std::array<Eigen::Vector3d, 17> k;
    for (int i = 0; i < 17; ++i)
      k[i] = Eigen::Vector3d(im["keypoints"][i][0], im["keypoints"][i][1], im["keypoints"][i][2]);
    slot[view] = k;
  }
  TriangulationOptions topt;
  topt.max_reprojection_px = 10;
  topt.min_views = 3;
  std::vector<double> errors;  // per (frame, joint); +inf for a miss
  std::array<std::vector<double>, kNumJoints> per_joint;
  int references = 0, misses = 0, swapped_frames = 0, frames = 0;
  for (const auto& [f, views] : detected) {
    std::array<std::optional<Eigen::Vector3d>, kNumJoints> truth;
    for (int j = kLShoulder; j <= kRAnkle; ++j) {
      std::vector<ViewPixel> seen;
      for (int c = 0; c < static_cast<int>(views.size()); ++c)
        if (views[c] && (*views[c])[j].z() >= 0.3) seen.push_back({c, (*views[c])[j].head<2>(), 1.0});
      const std::optional<TriangulatedPoint> t = Triangulate(run.rig.cameras, seen, topt);
      if (t) truth[j] = t->point, ++references;
    }
    auto it = run.poses.find(f);
    const PersonPose* pose = it != run.poses.end() && it->second.size() == 1 ? &it->second[0] : nullptr;
    double direct = 0, mirrored = 0;
    for (int j = kLShoulder; j <= kRAnkle; ++j) {
      if (!truth[j]) continue;
      const double e = pose ? (pose->joints[j].cast<double>() - *truth[j]).norm()
                            : std::numeric_limits<double>::infinity();
      if (!pose) ++misses;
      errors.push_back(e);
      per_joint[j].push_back(e);
      if (pose) direct += e, mirrored += (pose->joints[JointMirror(j)].cast<double>() - *truth[j]).norm();
    }
    if (OutDir() && f == 300 && !run.views300.empty()) {
      // Reference (green, the triangulated limbs), voxcap (red), the hull's outline (blue).
      for (int c = 0; c < static_cast<int>(run.rig.cameras.size()); ++c) {
        cv::Mat vis = run.views300[c].clone();
        const auto hull = run.hulls.find(f);
        if (hull != run.hulls.end()) {
          std::vector<std::vector<cv::Point>> contours;
          cv::findContours(ProjectHull(hull->second, *run.rig.volume, run.rig.cameras[c]), contours,
                           cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
          cv::drawContours(vis, contours, -1, cv::Scalar(255, 128, 0), 1, cv::LINE_AA);
        }
        if (pose) DrawSkeleton(run.rig.cameras[c], pose->joints, cv::Scalar(0, 0, 255), &vis);
        for (int j = kLShoulder; j <= kRAnkle; ++j) {
          Eigen::Vector2d a, b;
          const int parent = j == kLElbow || j == kRElbow ? j - 2 : j == kLWrist || j == kRWrist ? j - 2
                             : j >= kLKnee ? j - 2 : -1;
          if (truth[j] && run.rig.cameras[c].Project(*truth[j], &a))
            cv::circle(vis, cv::Point2d(a.x(), a.y()), 3, cv::Scalar(0, 200, 0), cv::FILLED, cv::LINE_AA);
          if (parent >= 0 && truth[j] && truth[parent] && run.rig.cameras[c].Project(*truth[j], &a) &&
              run.rig.cameras[c].Project(*truth[parent], &b))
            cv::line(vis, cv::Point2d(a.x(), a.y()), cv::Point2d(b.x(), b.y()), cv::Scalar(0, 200, 0), 2, cv::LINE_AA);
        }
        cv::imwrite(std::string(OutDir()) + "/uu_reference_f300_cam" + std::to_string(c + 1) + ".png", vis);
      }
    }
    ++frames;
    swapped_frames += pose && mirrored < 0.7 * direct;
  }
  ASSERT_GT(references, 0);
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2];
  const double within = static_cast<double>(std::count_if(errors.begin(), errors.end(),
                                                          [](double e) { return e <= 0.1; })) /
                        errors.size();
  std::printf("uu-infomcv vs MoveNet triangulated (%d frames, %d reference joints, %d with no "
              "voxcap pose): median %.0f mm, %.2f within 100 mm, %d frames left/right swapped\n",
              frames, references, misses, 1e3 * median, within, swapped_frames);
  for (int j = kLShoulder; j <= kRAnkle; ++j) {
    if (per_joint[j].empty()) continue;
    std::sort(per_joint[j].begin(), per_joint[j].end());
    std::printf("  %-11s %3zu  median %5.0f mm\n", std::string(JointName(j)).c_str(),
                per_joint[j].size(), 1e3 * per_joint[j][per_joint[j].size() / 2]);
  }
  EXPECT_GT(references, frames * 6);  // the reference holds at least half the joints
  EXPECT_LE(misses, references / 50);  // a pose for >= 98 % of the reference's joints
  // Issue 15's target is a median of 80 mm; measured 189 mm with the
  // 62-clip default codebook (170 mm with the same clips merged in another
  // order; 473 mm with the 8-clip codebook, which never seated the person;
  // docs/pose.md). This bound only catches a regression and is not the
  // target.
  EXPECT_LT(median, 0.25);
}

// The keypoint path (issue 16) on the same recording, from MoveNet's 2D
// keypoints of every 5th frame (tests/data/uu-infomcv-4cam-1person/
// movenet_keypoints.json, one person per image): the person is found and
// tracked, its skeleton reprojects onto the detections, and it is set
// beside the voxel path's skeleton (their agreement is reported: the
// voxel path is the one known to be off here, docs/pose.md).
TEST(RealData, UuInfomcvKeypointPathBesideTheVoxelPath) {
  const UuRun& run = RunUu();
  ASSERT_GT(run.frames, 0);
  const auto frames = ReferenceDetections(run.rig);
  ASSERT_FALSE(frames.empty());
  auto pipe = CapturePipeline::Create(run.rig, {}, nullptr);
  ASSERT_TRUE(pipe.ok()) << pipe.status().ToString();
  auto reproject = [&](const JointPositions& j, const std::vector<std::vector<Detection2D>>& views,
                       std::vector<double>* px) { ReprojectLimbs(run.rig, j, views, px); };
  std::vector<double> kp_px, voxel_px, apart, apart_all;
  int posed = 0, both = 0;
  std::set<int> ids;
  for (const auto& [f, views] : frames) {
    FrameOutput out;
    ASSERT_TRUE((*pipe)->ProcessKeypoints(views, f, int64_t{f} * 40000, &out).ok());
    for (const PersonPose& p : out.poses) ids.insert(p.track);
    if (out.poses.size() != 1) continue;
    ++posed;
    const PersonPose& kp = out.poses[0];
    reproject(kp.joints, views, &kp_px);
    auto it = run.poses.find(f);
    if (it == run.poses.end() || it->second.size() != 1) continue;
    ++both;
    reproject(it->second[0].joints, views, &voxel_px);
    for (int j = 0; j < kNumJoints; ++j) {
      const double d = (kp.joints[j] - it->second[0].joints[j]).norm();
      apart_all.push_back(d);
      if (j >= kLShoulder) apart.push_back(d);
    }
  }
  auto median = [](std::vector<double> v) {
    if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const double within = apart.empty() ? 0.0 : static_cast<double>(std::count_if(apart.begin(), apart.end(), [](double d) { return d <= 0.1; })) / static_cast<double>(apart.size());
  std::printf("uu-infomcv keypoint path: a pose in %d of %zu reference frames, %zu ids; limb joints reproject "
              "onto MoveNet's keypoints at a median %.1f px (the voxel path's %.1f px, %d frames with both); "
              "the two skeletons' limb joints a median %.0f mm apart (all joints %.0f mm), %.2f within 100 mm\n",
              posed, frames.size(), ids.size(), median(kp_px), median(voxel_px), both, 1e3 * median(apart),
              1e3 * median(apart_all), within);
  EXPECT_GE(posed, static_cast<int>(frames.size()) * 9 / 10 - 3);  // all but the first 3 (birth)
  EXPECT_EQ(ids.size(), 1u) << "one person, one id";
  // Triangulated from these detections: a few pixels, as the detector agrees with itself (4.3 px).
  EXPECT_LT(median(kp_px), 8);
  EXPECT_GT(median(voxel_px), median(kp_px)) << "the keypoints' own path fits them better";
}

// Hybrid mode (issue 16 item 3) on the same recording: the images as
// always, MoveNet's detections of every frame beside them
// (movenet_keypoints_all.json). On every frame, the hybrid skeleton against
// the keypoint path's from the same detections (issue 16's target: a median
// of at most 60 mm, 80 % within 100 mm) and against the voxel path's, its
// limbs' reprojection onto the detections, and its steadiness.
TEST(RealData, UuInfomcvHybridJoinsTheKeypointsToTheVoxels) {
  const UuRun& voxels = RunUu();
  const UuRun& run = RunUuHybrid();
  ASSERT_GT(run.frames, 0);
  const auto frames = ReferenceDetections(run.rig, true);
  ASSERT_EQ(frames.size(), static_cast<size_t>(run.frames));
  auto pipe = CapturePipeline::Create(run.rig, {}, nullptr);
  ASSERT_TRUE(pipe.ok()) << pipe.status().ToString();
  auto only = [](const UuRun& r, int64_t f) -> const PersonPose* {
    auto it = r.poses.find(f);
    return it != r.poses.end() && it->second.size() == 1 ? &it->second[0] : nullptr;
  };
  auto reproject = [&](const JointPositions& j, const std::vector<std::vector<Detection2D>>& views,
                       std::vector<double>* px) { ReprojectLimbs(run.rig, j, views, px); };
  std::vector<double> to_keypoints, voxel_to_keypoints, to_voxels, hybrid_px, voxel_px;
  std::array<std::vector<double>, kNumJoints> per_joint;
  std::vector<double> height;
  int compared = 0, missing = 0;
  for (const auto& [f, views] : frames) {
    FrameOutput out;
    ASSERT_TRUE((*pipe)->ProcessKeypoints(views, f, static_cast<int64_t>(f * 1e6 / 25), &out).ok());
    if (out.poses.size() != 1) continue;  // the keypoint path's first frames (birth)
    const PersonPose& kp = out.poses[0];
    const PersonPose* h = only(run, f);
    const PersonPose* v = only(voxels, f);
    if (!h) {  // a miss counts against the target: never skipped
      ++missing;
      for (int j = kLShoulder; j <= kRAnkle; ++j) to_keypoints.push_back(std::numeric_limits<double>::infinity());
      continue;
    }
    ++compared;
    reproject(h->joints, views, &hybrid_px);
    if (v) reproject(v->joints, views, &voxel_px);
    height.push_back(h->height_m);
    for (int j = kLShoulder; j <= kRAnkle; ++j) {
      per_joint[j].push_back((h->joints[j] - kp.joints[j]).norm());
      to_keypoints.push_back((h->joints[j] - kp.joints[j]).norm());
      if (v) voxel_to_keypoints.push_back((v->joints[j] - kp.joints[j]).norm());
      if (v) to_voxels.push_back((h->joints[j] - v->joints[j]).norm());
    }
  }
  auto median = [](std::vector<double> x) {
    if (x.empty()) return std::numeric_limits<double>::quiet_NaN();
    std::sort(x.begin(), x.end());
    return x[x.size() / 2];
  };
  auto within = [](const std::vector<double>& x) {
    return x.empty() ? 0.0 : static_cast<double>(std::count_if(x.begin(), x.end(), [](double d) { return d <= 0.1; })) /
                                 static_cast<double>(x.size());
  };
  double max_jump = 0;
  int jump_frame = -1, jump_joint = -1;
  for (const auto& [f, ps] : run.poses) {
    auto prev = run.poses.find(f - 1);
    if (prev == run.poses.end() || ps.size() != 1 || prev->second.size() != 1) continue;
    for (int j = 0; j < kNumJoints; ++j) {
      const double m = (ps[0].joints[j] - prev->second[0].joints[j]).norm();
      if (m > max_jump) max_jump = m, jump_frame = static_cast<int>(f), jump_joint = j;
    }
  }
  std::printf("uu-infomcv hybrid (MoveNet on every frame): limb joints vs the keypoint path a median %.0f mm, "
              "%.2f within 100 mm (voxel path %.0f mm, %.2f), %d frames compared, %d without a hybrid pose; "
              "hybrid vs voxel path %.0f mm; reprojection onto MoveNet %.1f px (voxel path %.1f px); largest joint "
              "move between frames %.3f m (%s, frame %d)\n",
              1e3 * median(to_keypoints), within(to_keypoints), 1e3 * median(voxel_to_keypoints),
              within(voxel_to_keypoints), compared, missing, 1e3 * median(to_voxels), median(hybrid_px),
              median(voxel_px), max_jump, jump_joint >= 0 ? std::string(JointName(jump_joint)).c_str() : "-",
              jump_frame);
  for (int j = kLShoulder; j <= kRAnkle; ++j)
    std::printf("  %-11s median %4.0f mm from the keypoint path's\n", std::string(JointName(j)).c_str(),
                1e3 * median(per_joint[j]));
  std::printf("  standing height used: median %.2f m\n", median(height));
  EXPECT_GE(compared, static_cast<int>(frames.size()) * 9 / 10 - 3);
  EXPECT_LT(median(to_keypoints), 0.75 * median(voxel_to_keypoints)) << "the keypoints move the fit towards them";
  EXPECT_LT(median(hybrid_px), 0.75 * median(voxel_px));
  // The targets (60 mm, 80 %) with a margin; measured 23 mm, 0.96
  // (docs/keypoints.md "Hybrid mode"). Bounds that catch a regression.
  EXPECT_LT(median(to_keypoints), 0.045);
  EXPECT_GT(within(to_keypoints), 0.9);
  EXPECT_LT(max_jump, 0.3);
  EXPECT_EQ(run.people_max, 1);
}

// The skeleton on the person in every view: points sampled along each bone
// (every 2 cm) must project inside the view's silhouette of the carved hull,
// which the first test shows explains each view's foreground.
TEST(RealData, UuInfomcvBonesLieOnEverySilhouette) {
  const UuRun& run = RunUu();
  ASSERT_GT(run.frames, 0);
  int64_t inside = 0, total = 0;
  std::vector<double> per_view(run.rig.cameras.size(), 0), per_view_total(run.rig.cameras.size(), 0);
  for (const auto& [f, hull] : run.hulls) {
    auto it = run.poses.find(f);
    if (it == run.poses.end() || it->second.size() != 1) continue;
    const PersonPose& p = it->second[0];
    for (int c = 0; c < static_cast<int>(run.rig.cameras.size()); ++c) {
      const Camera& cam = run.rig.cameras[c];
      const cv::Mat sil = ProjectHull(hull, *run.rig.volume, cam);
      for (int j = 1; j < kNumJoints; ++j) {
        const Eigen::Vector3d a = p.joints[j].cast<double>(), b = p.joints[JointParent(j)].cast<double>();
        const int n = std::max(2, static_cast<int>(std::ceil((a - b).norm() / 0.02)));
        for (int k = 0; k <= n; ++k) {
          Eigen::Vector2d px;
          const bool in = cam.Project(a + (b - a) * (static_cast<double>(k) / n), &px) && cam.InImage(px) &&
                          sil.at<uint8_t>(static_cast<int>(std::lround(px.y())),
                                          static_cast<int>(std::lround(px.x()))) != 0;
          inside += in;
          per_view[c] += in;
          ++total;
          ++per_view_total[c];
        }
      }
    }
  }
  ASSERT_GT(total, 0);
  std::printf("uu-infomcv bones on the silhouettes: %.3f of %lld points (per view:", 
              static_cast<double>(inside) / total, static_cast<long long>(total));
  for (size_t c = 0; c < per_view.size(); ++c) std::printf(" %.3f", per_view[c] / per_view_total[c]);
  std::printf(")\n");
  EXPECT_GE(static_cast<double>(inside) / total, 0.95);
}

}  // namespace
}  // namespace voxcap
