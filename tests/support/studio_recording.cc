#include "tests/support/studio_recording.h"

#include <tbb/parallel_for.h>

#include "pipeline/codec/codec.h"
#include "sim/scene.h"

namespace voxcap {

pb::FrameSet StudioRecording::FrameSet(int f) const {
  pb::FrameSet fs;
  fs.set_frame(f);
  fs.set_timestamp_us(timestamps[f]);
  for (const std::string& j : frames[f]) fs.add_views()->set_jpeg(j);
  return fs;
}

std::vector<pb::FrameSet> StudioRecording::Background() const {
  std::vector<pb::FrameSet> out;
  for (size_t k = 0; k < background.size(); ++k) {
    pb::FrameSet fs;
    fs.set_frame(static_cast<int64_t>(k));
    for (const std::string& j : background[k]) fs.add_views()->set_jpeg(j);
    out.push_back(std::move(fs));
  }
  return out;
}

pb::CreateSessionRequest StudioRecording::SessionRequest(const std::string& name) const {
  pb::CreateSessionRequest r;
  r.set_name(name);
  r.set_rig(rig_yaml);
  r.set_rig_format("yaml");
  return r;
}

StatusOr<StudioRecording> RenderRecording(const std::string& scene_path, int frames,
                                          int background_frames) {
  VOXCAP_ASSIGN_OR_RETURN(SceneSpec scene, LoadScene(scene_path));
  if (frames > 0) scene.num_frames = frames;
  if (background_frames > 0) scene.num_background_frames = background_frames;
  StudioRecording rec;
  VOXCAP_ASSIGN_OR_RETURN(rec.studio, Studio::Create(scene));
  VOXCAP_ASSIGN_OR_RETURN(rec.rig_yaml, SerializeRig(rec.studio->rig(), ".yaml"));
  const int views = rec.studio->num_views();
  std::vector<Status> errors(views);
  auto encode = [&](const cv::Mat& img, int v, std::string* out) {
    std::vector<uint8_t> jpg;
    Status s = EncodeJpeg(img, scene.jpeg_quality, &jpg);
    if (!s.ok()) errors[v] = s;
    out->assign(jpg.begin(), jpg.end());
  };
  rec.background.assign(scene.num_background_frames, std::vector<std::string>(views));
  for (int k = 0; k < scene.num_background_frames; ++k) {
    tbb::parallel_for(0, views, [&](int v) {
      cv::Mat img;
      rec.studio->RenderBackground(k, v, &img);
      encode(img, v, &rec.background[k][v]);
    });
  }
  rec.frames.assign(scene.num_frames, std::vector<std::string>(views));
  for (int f = 0; f < scene.num_frames; ++f) {
    rec.truth.push_back(rec.studio->Truth(f));
    rec.timestamps.push_back(rec.truth.back().timestamp_us);
    tbb::parallel_for(0, views, [&](int v) {
      cv::Mat img;
      rec.studio->RenderView(rec.truth.back(), v, &img, nullptr);
      encode(img, v, &rec.frames[f][v]);
    });
  }
  for (const Status& s : errors) VOXCAP_RETURN_IF_ERROR(s);
  return rec;
}

}  // namespace voxcap
