#include "client/dataset_source.h"

#include <algorithm>

#include "pipeline/geometry/rig.h"

namespace voxcap {

StatusOr<pb::CreateSessionRequest> SessionRequestFor(const Dataset& dataset, const std::string& name) {
  pb::CreateSessionRequest r;
  r.set_name(name.empty() ? dataset.name() : name);
  VOXCAP_ASSIGN_OR_RETURN(std::string rig, SerializeRig(dataset.rig(), ".yaml"));
  r.set_rig(std::move(rig));
  r.set_rig_format("yaml");
  return r;
}

Status DatasetFrameSet(Dataset& dataset, int frame, pb::FrameSet* out) {
  std::vector<std::vector<uint8_t>> jpegs;
  int64_t ts = 0;
  VOXCAP_RETURN_IF_ERROR(dataset.ReadFrameJpeg(frame, &jpegs, &ts));
  out->set_frame(frame);
  out->set_timestamp_us(ts);
  out->clear_views();
  for (const auto& j : jpegs) out->add_views()->set_jpeg(j.data(), j.size());
  return OkStatus();
}

StatusOr<std::vector<pb::FrameSet>> DatasetBackground(Dataset& dataset, int max_frames) {
  std::vector<pb::FrameSet> out;
  const int n = std::min(dataset.num_background_frames(), max_frames);
  for (int k = 0; k < n; ++k) {
    std::vector<std::vector<uint8_t>> jpegs;
    VOXCAP_RETURN_IF_ERROR(dataset.ReadBackgroundJpeg(k, &jpegs));
    pb::FrameSet fs;
    fs.set_frame(k);
    for (const auto& j : jpegs) fs.add_views()->set_jpeg(j.data(), j.size());
    out.push_back(std::move(fs));
  }
  return out;
}

}  // namespace voxcap
