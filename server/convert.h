// Conversions between the API's protobuf messages and the pipeline's and the
// store's types: the one place where the two meet (DESIGN.md layering).
#pragma once

#include <string>
#include <vector>

#include "pipeline/codec/codec.h"
#include "pipeline/pipeline.h"
#include "pipeline/segment/bitmask.h"
#include "proto/voxcap.pb.h"
#include "storage/store.h"

namespace voxcap {

namespace pb = ::voxcap::v1;

Status ToVolume(const pb::Volume& v, Volume* out);
void FromVolume(const Volume& v, pb::Volume* out);

// The rig of a CreateSessionRequest with its volume (the request's volume
// wins over the rig file's); errors are INVALID_ARGUMENT naming the field.
StatusOr<Rig> RigFromRequest(const pb::CreateSessionRequest& request);

// A view's image payload for DecodeImage / ProbeImage.
struct ViewPayload {
  ImageEncoding encoding = ImageEncoding::kJpeg;
  const uint8_t* data = nullptr;
  size_t size = 0;
  int raw_width = 0, raw_height = 0;
};
// INVALID_ARGUMENT for a view without data or with a mask (masks are not images).
StatusOr<ViewPayload> ImagePayload(const pb::View& view);
// A client mask of the given size (width/height must match, bits must be complete).
Status MaskFromProto(const pb::Mask& mask, int width, int height, BitMask* out);

// The result of one frame set. `poses` may hold fewer people than the labels.
void FillResult(const FrameOutput& out, pb::FrameResult* result);
// What the store keeps of a result (every person with a skeleton, events, timings).
FrameRecord ToRecord(int64_t session, const pb::FrameResult& result);

std::string TimingsJson(const pb::StageTimings& t, const pb::Error* error);
const char* EventKindName(int kind);  // LabelEvent::Kind -> "enter", ...

void FromTrack(const TrackRecord& t, pb::Track* out);
void FromStoredPose(const StoredPose& p, pb::StoredPose* out);
void FromEvent(const EventRecord& e, pb::Event* out);
void FromPresence(const PresenceInterval& p, pb::Presence* out);

}  // namespace voxcap
