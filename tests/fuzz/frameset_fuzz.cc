// FrameSet handling: a serialised FrameSet (as a client's stream delivers
// it) submitted to a live session on the small rig with a background:
// view payloads (JPEG, PNG, raw, masks), sizes, frame indices, timestamps;
// frame sets whose views carry no image data (keypoint frame sets: 2D
// detections) go to a keypoint session on the same rig. Every submitted
// frame set gets exactly one result, with or without error.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "tests/fuzz/fuzz_service.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  voxcap::FuzzService& f = voxcap::FuzzService::Get();
  voxcap::pb::FrameSet fs;
  if (!fs.ParseFromArray(data, static_cast<int>(size))) return 0;
  bool images = false;
  for (const voxcap::pb::View& v : fs.views()) images |= v.data_case() != voxcap::pb::View::DATA_NOT_SET;
  fs.set_session_id(images ? f.session_id : f.keypoint_session_id);
  auto sink = std::make_shared<voxcap::ResultQueue>();
  if (!(images ? f.live : f.keypoint_live)->Submit(std::move(fs), sink).ok()) __builtin_trap();
  sink->Finish();
  voxcap::ResultPtr r;
  if (!sink->Pop(&r)) __builtin_trap();
  voxcap::ResultPtr extra;
  if (sink->Pop(&extra)) __builtin_trap();
  return 0;
}
