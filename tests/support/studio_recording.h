// A studio scene rendered once into memory as the JPEG files a client would
// send: for the tests and the end-to-end benchmark, which must not spend
// their clock rendering.
//
//   StatusOr<StudioRecording> rec = RenderRecording("scenes/two_people.yaml", 200, 12);
//   pb::FrameSet fs = rec->FrameSet(17);
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "proto/voxcap.pb.h"
#include "sim/studio.h"

namespace voxcap {

namespace pb = ::voxcap::v1;

struct StudioRecording {
  std::unique_ptr<Studio> studio;
  std::string rig_yaml;
  std::vector<std::vector<std::string>> background;  // [frame][view] JPEG bytes
  std::vector<std::vector<std::string>> frames;
  std::vector<int64_t> timestamps;                   // capture time per frame
  std::vector<FrameTruth> truth;

  // Frame set `f` (views in rig order), without a session id.
  pb::FrameSet FrameSet(int f) const;
  std::vector<pb::FrameSet> Background() const;
  pb::CreateSessionRequest SessionRequest(const std::string& name) const;
};

// `frames` and `background_frames` override the scene's counts when > 0.
StatusOr<StudioRecording> RenderRecording(const std::string& scene_path, int frames,
                                          int background_frames);

}  // namespace voxcap
