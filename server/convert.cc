#include "server/convert.h"

#include <cmath>

#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include "core/joints.h"

namespace voxcap {

Status ToVolume(const pb::Volume& v, Volume* out) {
  if (v.min_corner_size() != 3) return InvalidArgumentError("volume.min_corner: expected 3 numbers");
  if (v.dims_size() != 3) return InvalidArgumentError("volume.dims: expected 3 integers");
  out->min_corner = {v.min_corner(0), v.min_corner(1), v.min_corner(2)};
  out->voxel_size = v.voxel_size();
  out->dims = {v.dims(0), v.dims(1), v.dims(2)};
  return out->Check();
}

void FromVolume(const Volume& v, pb::Volume* out) {
  out->Clear();
  for (int k = 0; k < 3; ++k) {
    out->add_min_corner(v.min_corner[k]);
    out->add_dims(v.dims[k]);
  }
  out->set_voxel_size(v.voxel_size);
}

StatusOr<Rig> RigFromRequest(const pb::CreateSessionRequest& request) {
  if (request.rig().empty()) return InvalidArgumentError("rig: empty (send the rig file's text)");
  std::string hint = request.rig_format();
  if (hint.empty()) {
    const size_t first = request.rig().find_first_not_of(" \t\r\n");
    hint = (first != std::string::npos && request.rig()[first] == '{') ? "json" : "yaml";
  }
  if (hint != "yaml" && hint != "json") {
    return InvalidArgumentError("rig_format: \"" + hint + "\" (expected yaml or json)");
  }
  StatusOr<Rig> rig = ParseRig(request.rig(), "." + hint, "rig");
  if (!rig.ok()) return Status(StatusCode::kInvalidArgument, rig.status().message());
  if (request.has_volume()) {
    Volume v;
    Status s = ToVolume(request.volume(), &v);
    if (!s.ok()) return InvalidArgumentError(s.message());
    rig->volume = v;
  }
  if (!rig->volume) {
    return InvalidArgumentError("volume: neither the request nor the rig file gives a capture volume");
  }
  return rig;
}

StatusOr<ViewPayload> ImagePayload(const pb::View& view) {
  ViewPayload p;
  switch (view.data_case()) {
    case pb::View::kJpeg:
      p.encoding = ImageEncoding::kJpeg;
      p.data = reinterpret_cast<const uint8_t*>(view.jpeg().data());
      p.size = view.jpeg().size();
      return p;
    case pb::View::kPng:
      p.encoding = ImageEncoding::kPng;
      p.data = reinterpret_cast<const uint8_t*>(view.png().data());
      p.size = view.png().size();
      return p;
    case pb::View::kRaw:
      switch (view.raw().format()) {
        case pb::PIXEL_BGR8: p.encoding = ImageEncoding::kRawBgr8; break;
        case pb::PIXEL_RGB8: p.encoding = ImageEncoding::kRawRgb8; break;
        case pb::PIXEL_GRAY8: p.encoding = ImageEncoding::kRawGray8; break;
        default: return InvalidArgumentError("raw image: pixel format not set");
      }
      p.data = reinterpret_cast<const uint8_t*>(view.raw().data().data());
      p.size = view.raw().data().size();
      p.raw_width = view.raw().width();
      p.raw_height = view.raw().height();
      return p;
    case pb::View::kMask:
      return InvalidArgumentError("a mask is not an image");
    case pb::View::DATA_NOT_SET:
      break;
  }
  return InvalidArgumentError("view carries no data (jpeg, png, raw or mask)");
}

namespace {
std::string ViewName(const std::string& prefix, const std::vector<Camera>& cams, size_t c) {
  return prefix + "view " + std::to_string(c) + " (" + cams[c].name + ")";
}
}  // namespace

StatusOr<std::vector<ViewPayload>> ProbeViews(const pb::FrameSet& fs, const std::vector<Camera>& cams,
                                              const std::string& prefix) {
  if (static_cast<size_t>(fs.views_size()) != cams.size()) {
    return InvalidArgumentError(prefix + "frame set has " + std::to_string(fs.views_size()) +
                                " views, the rig has " + std::to_string(cams.size()) + " cameras");
  }
  std::vector<ViewPayload> payloads(cams.size());
  for (size_t c = 0; c < cams.size(); ++c) {
    const std::string where = ViewName(prefix, cams, c);
    StatusOr<ViewPayload> p = ImagePayload(fs.views(static_cast<int>(c)));
    if (!p.ok()) return p.status().WithPrefix(where);
    StatusOr<ImageInfo> info = ProbeImage(p->encoding, p->data, p->size, p->raw_width, p->raw_height);
    if (!info.ok()) return info.status().WithPrefix(where);
    if (info->width != cams[c].width || info->height != cams[c].height) {
      return InvalidArgumentError(where + ": image is " + std::to_string(info->width) + "x" +
                                  std::to_string(info->height) + ", the camera is " +
                                  std::to_string(cams[c].width) + "x" + std::to_string(cams[c].height));
    }
    payloads[c] = *p;
  }
  return payloads;
}

Status DecodeViews(const std::vector<ViewPayload>& payloads, const std::vector<Camera>& cams,
                   const std::string& prefix, std::vector<cv::Mat>* images) {
  images->assign(payloads.size(), cv::Mat());
  std::vector<Status> st(payloads.size());
  tbb::parallel_for(size_t{0}, payloads.size(), [&](size_t c) {
    const ViewPayload& p = payloads[c];
    StatusOr<cv::Mat> m = DecodeImage(p.encoding, p.data, p.size, p.raw_width, p.raw_height);
    if (m.ok()) (*images)[c] = std::move(*m);
    else st[c] = m.status().WithPrefix(ViewName(prefix, cams, c));
  });
  for (const Status& s : st) VOXCAP_RETURN_IF_ERROR(s);
  return OkStatus();
}

Status MaskFromProto(const pb::Mask& mask, int width, int height, BitMask* out) {
  if (mask.width() != width || mask.height() != height) {
    return InvalidArgumentError("mask is " + std::to_string(mask.width()) + "x" +
                                std::to_string(mask.height()) + ", the camera is " +
                                std::to_string(width) + "x" + std::to_string(height));
  }
  const size_t row_bytes = (static_cast<size_t>(width) + 7) / 8;
  if (mask.bits().size() != row_bytes * height) {
    return InvalidArgumentError("mask bits: expected " + std::to_string(row_bytes * height) +
                                " bytes, got " + std::to_string(mask.bits().size()));
  }
  out->Reset(width, height);
  const auto* bits = reinterpret_cast<const uint8_t*>(mask.bits().data());
  for (int y = 0; y < height; ++y) {
    const uint8_t* row = bits + row_bytes * y;
    uint64_t* dst = out->Row(y);
    for (size_t b = 0; b < row_bytes; ++b) dst[b >> 3] |= uint64_t{row[b]} << (8 * (b & 7));
    // Padding bits past the width stay clear.
    if (width % 64) dst[width / 64] &= (uint64_t{1} << (width % 64)) - 1;
  }
  return OkStatus();
}

const char* EventKindName(int kind) {
  switch (kind) {
    case LabelEvent::kEnter: return "enter";
    case LabelEvent::kLeave: return "leave";
    case LabelEvent::kContactStart: return "contact_start";
    case LabelEvent::kContactEnd: return "contact_end";
    case LabelEvent::kSegmentationLost: return "segmentation_lost";
  }
  return "unknown";
}

void FillResult(const FrameOutput& out, pb::FrameResult* r) {
  r->set_frame(out.frame);
  r->set_timestamp_us(out.timestamp_us);
  r->set_occupied_voxels(static_cast<int32_t>(out.hull.voxels.size()));
  r->set_guided_voxels(static_cast<int32_t>(out.guided_voxels));
  for (const TrackState& t : out.labels.tracks) {
    pb::Person* p = r->add_people();
    p->set_id(t.id);
    p->set_voxels(t.voxels);
    for (int k = 0; k < 3; ++k) p->add_centroid(static_cast<float>(t.centroid[k]));
    p->add_floor_velocity(static_cast<float>(t.velocity.x()));
    p->add_floor_velocity(static_cast<float>(t.velocity.y()));
    for (const PersonPose& pose : out.poses) {
      if (pose.track != t.id || pose.frame != out.frame) continue;
      for (int j = 0; j < kNumJoints; ++j) {
        for (int k = 0; k < 3; ++k) p->add_joints(static_cast<float>(pose.joints[j][k]));
        p->add_confidence(pose.confidence[j]);
      }
      p->set_height_m(pose.height_m);
      p->set_heading_rad(pose.heading_rad);
    }
  }
  for (const LabelEvent& e : out.labels.events) {
    pb::Event* ev = r->add_events();
    ev->set_frame(e.frame);
    ev->set_timestamp_us(out.timestamp_us);
    ev->set_kind(EventKindName(e.kind));
    ev->set_track(e.track);
    ev->set_other(e.other);
  }
  for (const ViewQuality& q : out.views) {
    pb::ViewQuality* v = r->add_views();
    v->set_foreground_fraction(static_cast<float>(q.foreground_fraction));
    if (std::isfinite(q.ambiguous_fraction)) v->set_ambiguous_fraction(static_cast<float>(q.ambiguous_fraction));
    if (std::isfinite(q.predicted_empty_fraction)) {
      v->set_predicted_empty_fraction(static_cast<float>(q.predicted_empty_fraction));
    }
  }
  pb::StageTimings* tm = r->mutable_timings();
  tm->set_segment_ms(out.timings.segment_ms);
  tm->set_carve_ms(out.timings.carve_ms);
  tm->set_label_ms(out.timings.label_ms);
  tm->set_pose_ms(out.timings.pose_ms);
}

std::string TimingsJson(const pb::StageTimings& t, const pb::Error* error) {
  nlohmann::json j = {{"queue_ms", t.queue_ms()},     {"decode_ms", t.decode_ms()},
                      {"segment_ms", t.segment_ms()}, {"carve_ms", t.carve_ms()},
                      {"label_ms", t.label_ms()},     {"pose_ms", t.pose_ms()},
                      {"total_ms", t.total_ms()}};
  if (error && error->code() != 0) {
    j["error"] = {{"code", error->code()}, {"message", error->message()}};
  }
  return j.dump();
}

FrameRecord ToRecord(int64_t session, const FrameOutput& out) {
  FrameRecord rec;
  rec.session = session;
  rec.frame = out.frame;
  rec.timestamp_us = out.timestamp_us;
  for (const TrackState& t : out.labels.tracks) {
    for (const PersonPose& p : out.poses) {
      // As in FillResult: the skeleton of this frame, the person's blob.
      if (p.track != t.id || p.frame != out.frame) continue;
      PoseRecord pose;
      pose.track = t.id;
      pose.joints.reserve(3 * kNumJoints);
      for (int j = 0; j < kNumJoints; ++j) {
        for (int k = 0; k < 3; ++k) pose.joints.push_back(static_cast<float>(p.joints[j][k]));
      }
      pose.confidence.assign(p.confidence.begin(), p.confidence.end());
      for (int k = 0; k < 3; ++k) pose.centroid[k] = static_cast<float>(t.centroid[k]);
      pose.voxels = t.voxels;
      rec.poses.push_back(std::move(pose));
    }
  }
  for (const LabelEvent& e : out.labels.events) {
    rec.events.push_back({e.frame, out.timestamp_us, EventKindName(e.kind), e.track, e.other});
  }
  return rec;
}

void FromTrack(const TrackRecord& t, pb::Track* out) {
  out->set_id(t.track);
  out->set_first_frame(t.first_frame);
  out->set_last_frame(t.last_frame);
  out->set_first_us(t.first_us);
  out->set_last_us(t.last_us);
  out->set_frames(t.frames);
  out->set_height_m(t.height_m);
}

void FromStoredPose(const StoredPose& p, pb::StoredPose* out) {
  out->set_frame(p.frame);
  out->set_timestamp_us(p.timestamp_us);
  for (float v : p.pose.joints) out->add_joints(v);
  for (float v : p.pose.confidence) out->add_confidence(v);
  for (float v : p.pose.centroid) out->add_centroid(v);
  out->set_voxels(p.pose.voxels);
}

void FromEvent(const EventRecord& e, pb::Event* out) {
  out->set_frame(e.frame);
  out->set_timestamp_us(e.timestamp_us);
  out->set_kind(e.kind);
  out->set_track(e.track);
  out->set_other(e.other);
}

void FromPresence(const PresenceInterval& p, pb::Presence* out) {
  out->set_track(p.track);
  out->set_first_frame(p.first_frame);
  out->set_last_frame(p.last_frame);
  out->set_first_us(p.first_us);
  out->set_last_us(p.last_us);
  out->set_frames(p.frames);
}

}  // namespace voxcap

namespace voxcap {

Status DetectionsFromProto(const pb::FrameSet& fs, const std::vector<Camera>& cams,
                           std::vector<std::vector<Detection2D>>* out) {
  out->assign(cams.size(), {});
  if (fs.views_size() != static_cast<int>(cams.size()))
    return InvalidArgumentError("frame set has " + std::to_string(fs.views_size()) + " views, the rig has " +
                                std::to_string(cams.size()) + " cameras");
  int total = 0;
  for (const pb::View& v : fs.views()) total += v.detections_size();
  if (total > kMaxDetectionsPerFrame)
    return InvalidArgumentError("frame set holds " + std::to_string(total) + " detections (at most " +
                                std::to_string(kMaxDetectionsPerFrame) + " in all views together)");
  for (int v = 0; v < fs.views_size(); ++v) {
    const auto& dets = fs.views(v).detections();
    const std::string where = "view " + std::to_string(v) + " (" + cams[static_cast<size_t>(v)].name + ")";
    if (dets.size() > kMaxDetectionsPerView)
      return InvalidArgumentError(where + " holds " + std::to_string(dets.size()) + " detections (at most " +
                                  std::to_string(kMaxDetectionsPerView) + ")");
    const double w = cams[static_cast<size_t>(v)].width, h = cams[static_cast<size_t>(v)].height;
    std::vector<Detection2D>& list = (*out)[static_cast<size_t>(v)];
    list.resize(static_cast<size_t>(dets.size()));
    for (int d = 0; d < dets.size(); ++d) {
      const auto& k = dets[d].keypoints();
      const std::string at = where + " detection " + std::to_string(d);
      if (k.size() != 3 * kCocoKeypoints)
        return InvalidArgumentError(at + " holds " + std::to_string(k.size()) + " numbers, not " +
                                    std::to_string(3 * kCocoKeypoints) + " (x y confidence for each of COCO's " +
                                    std::to_string(kCocoKeypoints) + " keypoints)");
      for (int i = 0; i < kCocoKeypoints; ++i) {
        const float x = k[3 * i], y = k[3 * i + 1], c = k[3 * i + 2];
        const std::string kp = at + " keypoint " + std::to_string(i);
        if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(c))
          return InvalidArgumentError(kp + ": a number is not finite");
        if (!(c >= 0 && c <= 1)) return InvalidArgumentError(kp + ": the confidence is outside [0, 1]");
        if (c > 0 && (x < -w || x > 2 * w || y < -h || y > 2 * h))
          return InvalidArgumentError(kp + " lies more than an image size outside the view");
        list[static_cast<size_t>(d)][static_cast<size_t>(i)] = {x, y, c};
      }
    }
  }
  return OkStatus();
}

}  // namespace voxcap
