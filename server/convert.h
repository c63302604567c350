// Conversions between the API's protobuf messages and the pipeline's and the
// store's types: the one place where the two meet (docs/architecture.md).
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
// Every view of `fs` is an image whose header gives its camera's size
// (nothing is decoded); errors are prefixed `prefix` + "view c (name)".
StatusOr<std::vector<ViewPayload>> ProbeViews(const pb::FrameSet& fs, const std::vector<Camera>& cams,
                                              const std::string& prefix);
// Decodes the probed views, in parallel; the lowest failing view's error.
Status DecodeViews(const std::vector<ViewPayload>& payloads, const std::vector<Camera>& cams,
                   const std::string& prefix, std::vector<cv::Mat>* images);
// A client mask of the given size (width/height must match, bits must be complete).
Status MaskFromProto(const pb::Mask& mask, int width, int height, BitMask* out);

// A keypoint frame set's detections (pb::Detection), per camera. INVALID_ARGUMENT
// naming the view, detection and keypoint for a detection that is not 51
// numbers, more than kMaxDetectionsPerView detections in a view, a number
// that is not finite, a confidence outside [0, 1], or a point more than one
// image size beyond the view's border.
Status DetectionsFromProto(const pb::FrameSet& fs, const std::vector<Camera>& cams,
                           std::vector<std::vector<Detection2D>>* out);

// The result of one frame set. `poses` may hold fewer people than the labels.
void FillResult(const FrameOutput& out, pb::FrameResult* result);
// What the store keeps of a frame's output: every person with a skeleton this
// frame, the events; the caller adds the timings (TimingsJson).
FrameRecord ToRecord(int64_t session, const FrameOutput& out);

std::string TimingsJson(const pb::StageTimings& t, const pb::Error* error);
const char* EventKindName(int kind);  // LabelEvent::Kind -> "enter", ...

void FromTrack(const TrackRecord& t, pb::Track* out);
void FromStoredPose(const StoredPose& p, pb::StoredPose* out);
void FromEvent(const EventRecord& e, pb::Event* out);
void FromPresence(const PresenceInterval& p, pb::Presence* out);

}  // namespace voxcap
