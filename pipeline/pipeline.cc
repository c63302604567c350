#include "pipeline/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <unordered_map>

#include <tbb/parallel_for.h>

#include "core/bytes.h"
#include "pipeline/keypoints/skeleton.h"
#include "pipeline/segment/morphology.h"

namespace voxcap {

Status GuideOptions::Check() const {
  if (margin_voxels < 0 || margin_voxels > 8) return InvalidArgumentError("guide margin_voxels must be in [0, 8]");
  if (!(floor_band_m >= 0 && floor_band_m <= 10)) return InvalidArgumentError("guide floor_band_m must be in [0, 10]");
  if (min_foreground_views < 1) return InvalidArgumentError("guide min_foreground_views must be >= 1");
  if (!(min_foreground_share > 0 && min_foreground_share <= 1)) {
    return InvalidArgumentError("guide min_foreground_share must be in (0, 1]");
  }
  return OkStatus();
}

namespace {
double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}
}  // namespace

CapturePipeline::~CapturePipeline() = default;

StatusOr<std::unique_ptr<CapturePipeline>> CapturePipeline::Create(
    const Rig& rig, const PipelineOptions& options, std::shared_ptr<const Codebook> codebook) {
  if (!rig.volume) return InvalidArgumentError("pipeline: the rig has no capture volume");
  if (rig.cameras.empty()) return InvalidArgumentError("pipeline: the rig has no cameras");
  VOXCAP_RETURN_IF_ERROR(options.label.Check());
  VOXCAP_RETURN_IF_ERROR(options.guide.Check());
  VOXCAP_RETURN_IF_ERROR(options.keypoints.Check());
  if (codebook) VOXCAP_RETURN_IF_ERROR(options.pose.Check());
  std::unique_ptr<CapturePipeline> p(new CapturePipeline());
  p->rig_ = rig;
  p->options_ = options;
  // Guided carving needs min_foreground_views cameras; with them it reads
  // the shadow and highlight pixels near people too.
  if (static_cast<int>(rig.cameras.size()) < options.guide.min_foreground_views) p->options_.guide.enabled = false;
  if (p->options_.guide.enabled) p->options_.segment.undecided_tiles = true;
  p->codebook_ = std::move(codebook);
  VOXCAP_ASSIGN_OR_RETURN(ProjectionTable table, ProjectionTable::Build(rig, *rig.volume));
  p->table_ = std::make_unique<ProjectionTable>(std::move(table));
  p->carver_ = std::make_unique<Carver>(p->table_.get(), options.carve);
  p->labeler_ = std::make_unique<VolumeLabeler>(*rig.volume, options.label);
  p->keypoint_tracker_ = std::make_unique<KeypointTracker>(options.label, options.keypoints.assembly, options.keypoints.track);
  p->joint_filter_ = std::make_unique<JointFilter>(options.keypoints.filter);
  if (p->codebook_) {
    p->poses_ = std::make_unique<PoseEstimator>(p->codebook_.get(), *rig.volume, options.pose);
    p->poses_->SetCameras(rig.cameras);
  }
  return p;
}

int64_t CapturePipeline::FrameSetBytes(const Rig& rig) {
  int64_t total = 0;
  for (const Camera& c : rig.cameras) total += int64_t{c.width} * c.height * 3;
  return total;
}

int64_t CapturePipeline::EstimateBytes(const Rig& rig, int frames_in_flight) {
  if (!rig.volume) return 0;
  const Volume& v = *rig.volume;
  const int64_t voxels = v.NumVoxels();
  if (voxels == INT64_MAX) return INT64_MAX;
  const Eigen::Vector3i blocks = (v.dims.array() + ProjectionTable::kBlock - 1) / ProjectionTable::kBlock;
  const int64_t nb = int64_t{blocks.x()} * blocks.y() * blocks.z();
  const int64_t cams = static_cast<int64_t>(rig.cameras.size());
  // Projection tables: a uint32 per padded voxel and a tile rectangle per
  // block, per camera (the largest part by far for big volumes).
  const int64_t tables = cams * (nb * ProjectionTable::kBlockVoxels * 4 + nb * int64_t{sizeof(ProjectionTable::TileRect)});
  // Labeler and hull: the uint16 label grid, occupancy bit sets and the
  // per-voxel work arrays (coordinates, labels, frontiers) at full occupancy,
  // which a client can cause with all-foreground masks: about 48 bytes per
  // voxel (tests/pipeline_memory_test measures it).
  const int64_t labeler = voxels * 48;
  // Background model: ~62 bytes per pixel (11 float planes, 8 half planes,
  // the sample grid), 66 with the texture cue's noise plane, and the
  // shadow/highlight bits of a frame; a frame in flight: its decoded image
  // and masks.
  int64_t pixels = 0;
  for (const Camera& c : rig.cameras) pixels += int64_t{c.width} * c.height;
  const int64_t model = pixels * 68;
  // (masks, the undecided bits guided carving reads, their dilations)
  const int64_t frame = pixels * 3 + pixels / 2 + voxels / 8 * 2;
  return tables + labeler + model + int64_t{frames_in_flight} * frame;
}

Status CapturePipeline::SetBackground(const std::vector<std::vector<cv::Mat>>& frames) {
  const int views = static_cast<int>(rig_.cameras.size());
  if (static_cast<int>(frames.size()) != views)
    return InvalidArgumentError("background: " + std::to_string(frames.size()) +
                                " views given, the rig has " + std::to_string(views));
  std::vector<std::unique_ptr<ColourDistortionSegmenter>> segs(views);
  std::vector<Status> errors(views);
  tbb::parallel_for(0, views, [&](int v) {
    auto s = ColourDistortionSegmenter::FromEmptyFrames(frames[v], options_.segment);
    if (s.ok()) segs[v] = std::move(*s);
    else errors[v] = Status(s.status().code(), "background of view " + std::to_string(v) + ": " +
                                                   s.status().message());
  });
  for (const Status& s : errors) VOXCAP_RETURN_IF_ERROR(s);
  segmenters_ = std::move(segs);
  segmenter_ptrs_.clear();
  for (auto& seg : segmenters_) segmenter_ptrs_.push_back(seg.get());
  return OkStatus();
}

Status CapturePipeline::Process(const std::vector<cv::Mat>& images, int64_t frame,
                                int64_t timestamp_us, FrameOutput* out,
                                const std::vector<std::vector<Detection2D>>* detections) {
  if (detections) VOXCAP_RETURN_IF_ERROR(CheckDetections(rig_.cameras, *detections));
  std::vector<BitMask> masks, undecided;
  std::vector<double> ambiguous;
  double segment_ms = 0;
  VOXCAP_RETURN_IF_ERROR(Segment(images, &masks, &segment_ms, &ambiguous, &undecided));
  VOXCAP_RETURN_IF_ERROR(CarveAndLabel(masks, frame, timestamp_us, out, &ambiguous, &undecided));
  out->timings.segment_ms = segment_ms;
  if (detections) out->detections = *detections;
  else out->detections.clear();
  return EstimatePoses(out);
}

Status CapturePipeline::Segment(const std::vector<cv::Mat>& images, std::vector<BitMask>* masks,
                                double* ms, std::vector<double>* ambiguous,
                                std::vector<BitMask>* undecided) {
  if (segmenters_.empty()) return FailedPreconditionError("pipeline: no background set");
  const auto t0 = std::chrono::steady_clock::now();
  VOXCAP_RETURN_IF_ERROR(SegmentViewsSparse(segmenter_ptrs_, images, masks));
  if (ms) *ms = Ms(t0, std::chrono::steady_clock::now());
  if (ambiguous) {
    ambiguous->clear();
    for (const ColourDistortionSegmenter* s : segmenter_ptrs_) ambiguous->push_back(s->last_ambiguous_fraction());
  }
  if (undecided) {
    undecided->clear();
    if (options_.guide.enabled) {
      for (const ColourDistortionSegmenter* s : segmenter_ptrs_) undecided->push_back(s->last_undecided());
    }
  }
  return OkStatus();
}

Status CapturePipeline::CarveAndLabel(const std::vector<BitMask>& masks, int64_t frame,
                                      int64_t timestamp_us, FrameOutput* out,
                                      const std::vector<double>* ambiguous,
                                      const std::vector<BitMask>* undecided) {
  using Clock = std::chrono::steady_clock;
  out->frame = frame;
  out->timestamp_us = timestamp_us;
  out->poses.clear();
  out->timings = {};
  const auto t0 = Clock::now();
  VOXCAP_RETURN_IF_ERROR(carver_->Carve(masks, &out->hull, &out->abstained_voxels));
  out->guided_voxels = 0;
  if (options_.guide.enabled && undecided && undecided->size() == masks.size()) {
    out->guided_voxels = Guide(masks, *undecided, timestamp_us, &out->hull);
  }
  const auto t1 = Clock::now();
  VOXCAP_RETURN_IF_ERROR(labeler_->Label(out->hull, frame, timestamp_us, &out->labels));
  out->timings.carve_ms = Ms(t0, t1);
  Quality(masks, ambiguous, out);
  out->timings.label_ms = Ms(t1, Clock::now());
  return OkStatus();
}

std::vector<Eigen::Vector2i> CapturePipeline::PredictedShifts(int64_t timestamp_us) const {
  const double dt = std::clamp((timestamp_us - previous_.timestamp_us) * 1e-6, 0.0, 1.0);
  std::vector<Eigen::Vector2i> shift(previous_.tracks.size());
  for (size_t k = 0; k < shift.size(); ++k) {
    const Eigen::Vector2d d = previous_.tracks[k].velocity * dt / rig_.volume->voxel_size;
    shift[k] = Eigen::Vector2i(static_cast<int>(std::lround(d.x())), static_cast<int>(std::lround(d.y())));
  }
  return shift;
}

int64_t CapturePipeline::Guide(const std::vector<BitMask>& masks, const std::vector<BitMask>& undecided,
                               int64_t timestamp_us, Hull* hull) const {
  const size_t nt = previous_.tracks.size();
  const int nc = table_->num_cameras();
  if ((nt == 0 && previous_.untracked.empty()) || static_cast<int>(masks.size()) != nc) return 0;
  for (int c = 0; c < nc; ++c) {
    // A view without undecided bits (the client sent its mask) cannot say
    // "undecided": nothing to guide with.
    if (undecided[c].width() != masks[c].width() || undecided[c].height() != masks[c].height()) return 0;
  }
  // A prior of more than ~100 people (a flooded frame) guides nothing, and
  // visiting its neighbourhood would cost more than the carving.
  constexpr size_t kMaxPrior = size_t{1} << 18;
  if (previous_.voxels.size() + previous_.untracked.size() > kMaxPrior) return 0;
  const Volume& vol = *rig_.volume;
  // Foreground reads as the carver reads it: grown by a pixel, since a
  // voxel's centre lands up to half a pixel from the true edge. Undecided
  // reads as the closing (a 3x3 dilation, then erosion) of foreground and
  // undecided together: a white shirt's undecided pixels are patchy (some
  // match the wall outright), so pinholes are filled, but the region is
  // not widened, since the mixed pixels along every silhouette's edge are
  // often shadow- or highlight-like already, and growing them would widen
  // every silhouette in the views that disagree (phantom voxels).
  std::vector<BitMask> fg(nc), und(nc);
  for (int c = 0; c < nc; ++c) {
    if (options_.carve.dilate_masks) Dilate3x3(masks[c], &fg[c]);
    else fg[c] = masks[c];
    BitMask either = undecided[c], grown;
    for (int y = 0; y < either.height(); ++y) {
      uint64_t* r = either.Row(y);
      const uint64_t* m = masks[c].Row(y);
      for (int k = 0; k < either.words_per_row(); ++k) r[k] |= m[k];
    }
    Dilate3x3(either, &grown);
    Erode3x3(grown, &und[c]);
  }
  const std::vector<Eigen::Vector2i> shift = PredictedShifts(timestamp_us);
  const int64_t nv = vol.NumVoxels();
  const size_t words = static_cast<size_t>((nv + 63) / 64);
  std::vector<uint64_t> prior(words, 0), tested(words, 0);
  auto get = [](const std::vector<uint64_t>& b, int64_t v) { return (b[v >> 6] >> (v & 63)) & 1; };
  auto set = [](std::vector<uint64_t>& b, int64_t v) { b[v >> 6] |= uint64_t{1} << (v & 63); };
  std::vector<Eigen::Vector3i> core;
  core.reserve(previous_.voxels.size());
  for (const auto& [v, k] : previous_.voxels) {
    const Eigen::Vector3i p = vol.Coord(v) + Eigen::Vector3i(shift[k].x(), shift[k].y(), 0);
    if ((p.array() < 0).any() || (p.array() >= vol.dims.array()).any()) continue;
    const int64_t i = vol.Index(p);
    if (!get(prior, i)) set(prior, i), core.push_back(p);
  }
  for (uint32_t v : previous_.untracked) {  // no velocity: where they were
    if (!get(prior, v)) set(prior, v), core.push_back(vol.Coord(v));
  }
  // Every camera that sees the voxel: foreground or undecided; `fg_views`
  // of them foreground. Too few cameras see it: no.
  auto supported = [&](const Eigen::Vector3i& p, int* fg_views, int* seen_views) {
    const size_t slot = table_->Slot(p.x(), p.y(), p.z());
    int& seen = *seen_views;
    seen = 0;
    *fg_views = 0;
    for (int c = 0; c < nc; ++c) {
      const uint32_t e = table_->entries(c)[slot];
      if (e == ProjectionTable::kOutside) continue;
      ++seen;
      const bool f = (fg[c].Row(0)[e >> 6] >> (e & 63)) & 1;
      if (!f && !((und[c].Row(0)[e >> 6] >> (e & 63)) & 1)) return false;
      *fg_views += f;
    }
    return seen >= options_.carve.min_views;
  };
  int64_t added = 0;
  const int m = options_.guide.margin_voxels;
  const int floor_band = static_cast<int>(std::ceil(options_.guide.floor_band_m / vol.voxel_size - vol.min_corner.z() / vol.voxel_size));
  for (const Eigen::Vector3i& p : core) {
    for (int dz = -m; dz <= m; ++dz) {
      for (int dy = -m; dy <= m; ++dy) {
        for (int dx = -m; dx <= m; ++dx) {
          const Eigen::Vector3i q = p + Eigen::Vector3i(dx, dy, dz);
          if ((q.array() < 0).any() || (q.array() >= vol.dims.array()).any()) continue;
          const int64_t i = vol.Index(q);
          if (get(tested, i) || hull->Get(i)) continue;
          // Near the floor the prior keeps what it held and does not grow:
          // there a soft shadow is undecided in every view (and its dark
          // core foreground in some), and growth would creep over it.
          if (q.z() < floor_band && !get(prior, i)) continue;
          set(tested, i);
          int fg_views = 0, seen = 0;
          // Most cameras, and enough of them, must still see foreground:
          // the fewer say it, the more phantom volume around a person
          // passes (GuideOptions).
          if (supported(q, &fg_views, &seen) && fg_views >= options_.guide.min_foreground_share * seen &&
              fg_views >= options_.guide.min_foreground_views) {
            hull->occupancy[i >> 6] |= uint64_t{1} << (i & 63);
            ++added;
          }
        }
      }
    }
  }
  if (added > 0) FinishHull(vol, hull);
  return added;
}

void CapturePipeline::Quality(const std::vector<BitMask>& masks, const std::vector<double>* ambiguous,
                              FrameOutput* out) {
  const int nc = table_->num_cameras();
  const Volume& vol = *rig_.volume;
  out->views.assign(static_cast<size_t>(nc), ViewQuality{});
  for (int c = 0; c < nc && c < static_cast<int>(masks.size()); ++c) {
    const BitMask& m = masks[c];
    out->views[c].foreground_fraction =
        static_cast<double>(m.Count()) / std::max(1.0, static_cast<double>(m.width()) * m.height());
    if (ambiguous && c < static_cast<int>(ambiguous->size())) out->views[c].ambiguous_fraction = (*ambiguous)[c];
  }
  // The previous frame's people moved by their floor velocity (whole voxels;
  // every 2nd voxel is enough for a share) through every camera's table.
  const size_t nt = previous_.tracks.size();
  std::vector<int64_t> seen(nt * nc, 0), empty(nt * nc, 0);
  if (nt > 0 && masks.size() == static_cast<size_t>(nc)) {
    const std::vector<Eigen::Vector2i> shift = PredictedShifts(out->timestamp_us);
    for (size_t i = 0; i < previous_.voxels.size(); i += 2) {
      const auto [v, k] = previous_.voxels[i];
      const int x = static_cast<int>(v % vol.dims.x()) + shift[k].x();
      const int y = static_cast<int>(v / vol.dims.x() % vol.dims.y()) + shift[k].y();
      const int z = static_cast<int>(v / (static_cast<int64_t>(vol.dims.x()) * vol.dims.y()));
      if (x < 0 || y < 0 || x >= vol.dims.x() || y >= vol.dims.y()) continue;
      const size_t slot = table_->Slot(x, y, z);
      for (int c = 0; c < nc; ++c) {
        const uint32_t e = table_->entries(c)[slot];
        if (e == ProjectionTable::kOutside) continue;
        ++seen[k * nc + c];
        empty[k * nc + c] += !((masks[c].Row(0)[e >> 6] >> (e & 63)) & 1);
      }
    }
    for (int c = 0; c < nc; ++c) {
      int64_t s = 0, e = 0;
      for (size_t k = 0; k < nt; ++k) s += seen[k * nc + c], e += empty[k * nc + c];
      if (s > 0) out->views[c].predicted_empty_fraction = static_cast<double>(e) / s;
    }
    // A person gone from this frame whose predicted silhouette came out
    // mostly empty in at least half the views that see it: lost by the
    // segmentation (one who walked out of the volume is not seen there).
    for (size_t k = 0; k < nt; ++k) {
      const int id = previous_.tracks[k].id;
      bool here = false;
      for (const TrackState& t : out->labels.tracks) here |= t.id == id;
      if (here) continue;
      int views = 0, emptied = 0;
      for (int c = 0; c < nc; ++c) {
        if (seen[k * nc + c] == 0) continue;
        ++views;
        emptied += 2 * empty[k * nc + c] >= seen[k * nc + c];
      }
      if (views > 0 && 2 * emptied >= views) {
        out->labels.events.push_back({LabelEvent::kSegmentationLost, out->frame, id, 0});
      }
    }
  }
  // This frame's people for the next one.
  previous_.timestamp_us = out->timestamp_us;
  previous_.tracks = out->labels.tracks;
  previous_.voxels.clear();
  std::unordered_map<int32_t, uint32_t> index_of;  // track id -> its place in previous_.tracks
  for (size_t k = 0; k < previous_.tracks.size(); ++k) index_of[previous_.tracks[k].id] = static_cast<uint32_t>(k);
  previous_.untracked.clear();
  const bool untracked = options_.guide.enabled && options_.guide.untracked_prior;
  for (size_t i = 0; i < out->hull.voxels.size() && i < out->labels.voxel_track.size(); ++i) {
    const auto it = index_of.find(out->labels.voxel_track[i]);
    if (it != index_of.end()) previous_.voxels.emplace_back(out->hull.voxels[i], it->second);
    else if (untracked) previous_.untracked.push_back(out->hull.voxels[i]);
  }
  // A flooded frame (all-foreground masks) is no one to find, and would
  // make the next frame's guided carving visit the whole volume.
  constexpr size_t kMaxUntracked = size_t{1} << 16;  // ~25 people at 30 mm
  if (previous_.untracked.size() > kMaxUntracked) previous_.untracked.clear();
}

Status KeypointOptions::Check() const {
  VOXCAP_RETURN_IF_ERROR(association.Check());
  VOXCAP_RETURN_IF_ERROR(assembly.Check());
  VOXCAP_RETURN_IF_ERROR(track.Check());
  return filter.Check();
}

Status CapturePipeline::ProcessKeypoints(const std::vector<std::vector<Detection2D>>& detections,
                                         int64_t frame, int64_t timestamp_us, FrameOutput* out) {
  const auto t0 = std::chrono::steady_clock::now();
  keypoints_used_ = true;
  *out = FrameOutput{};
  out->frame = frame;
  out->timestamp_us = timestamp_us;
  out->labels.frame = frame;
  std::vector<JointCandidate> candidates;
  VOXCAP_RETURN_IF_ERROR(
      TriangulateJointCandidates(rig_.cameras, detections, options_.keypoints.association, &candidates));
  VOXCAP_RETURN_IF_ERROR(AssemblePeople(rig_.cameras, detections, candidates, options_.keypoints.association,
                                        options_.keypoints.assembly, &out->keypoint_people));
  // The capture volume bounds the keypoint path as it bounds the hull: a
  // person standing outside its floor (seen by the cameras' edges, at
  // grazing angles) is nobody the session tracks.
  const Eigen::Vector3d lo = rig_.volume->min_corner, hi = rig_.volume->MaxCorner();
  std::erase_if(out->keypoint_people, [&](const KeypointPerson& p) {
    Eigen::Vector2d at;
    return !FloorPosition(p, &at) || at.x() < lo.x() || at.y() < lo.y() || at.x() > hi.x() || at.y() > hi.y();
  });
  VOXCAP_RETURN_IF_ERROR(
      keypoint_tracker_->Track(out->keypoint_people, frame, timestamp_us, &out->labels, &out->keypoint_tracks));
  for (const LabelEvent& e : out->labels.events)
    if (e.kind == LabelEvent::kLeave) joint_filter_->Forget(e.track);
  for (size_t i = 0; i < out->keypoint_people.size(); ++i) {
    const int id = out->keypoint_tracks[i];
    if (id == 0) continue;
    joint_filter_->Filter(id, timestamp_us, &out->keypoint_people[i]);
    PersonPose pose;
    pose.track = id;
    pose.frame = frame;
    pose.timestamp_us = timestamp_us;
    if (!VoxcapFromKeypoints(out->keypoint_people[i], &pose.joints, &pose.confidence)) continue;
    pose.decoded = pose.joints;
    // Facing: perpendicular to the hips (else the shoulders), forward of left-to-right.
    const JointPositions& j = pose.joints;
    Eigen::Vector3f side = j[kLHip] - j[kRHip];
    if (pose.confidence[kLHip] <= 0 || pose.confidence[kRHip] <= 0) side = j[kLShoulder] - j[kRShoulder];
    pose.heading_rad = std::atan2(-side.x(), side.y());  // forward = side x up = (y, -x)
    pose.height_m = std::max(0.0f, j[kHeadTop].z());
    out->poses.push_back(pose);
  }
  out->timings.keypoints_ms = Ms(t0, std::chrono::steady_clock::now());
  return OkStatus();
}

Status CapturePipeline::EstimatePoses(FrameOutput* out) {
  out->poses.clear();
  if (!poses_) return OkStatus();
  const auto t0 = std::chrono::steady_clock::now();
  VOXCAP_RETURN_IF_ERROR(poses_->Estimate(out->hull, out->labels, out->timestamp_us, &out->poses,
                                          out->detections.empty() ? nullptr : &out->detections));
  out->timings.pose_ms = Ms(t0, std::chrono::steady_clock::now());
  return OkStatus();
}

namespace {
constexpr char kKeypointStateMagic[] = "VKPS1";  // the keypoint path's checkpoint: tracker, then filter
}  // namespace

std::string CapturePipeline::LabelState() const {
  if (!keypoints_used_) return labeler_->SaveState();
  ByteWriter b;
  for (const char* c = kKeypointStateMagic; *c; ++c) b.U8(static_cast<uint8_t>(*c));
  b.Bytes(keypoint_tracker_->SaveState());
  b.Bytes(joint_filter_->SaveState());
  return b.Take();
}

Status CapturePipeline::RestoreState(std::string_view label_state, std::string_view pose_state,
                                     int next_track_id) {
  const std::string_view magic(kKeypointStateMagic);
  if (label_state.substr(0, magic.size()) == magic) {
    // A keypoint session's: both parts checked before either is replaced.
    ByteReader r(label_state.substr(magic.size()));
    std::string tracker, filter;
    if (!r.Bytes(&tracker, label_state.size()) || !r.Bytes(&filter, label_state.size()) || !r.done())
      return DataLossError("keypoint state: truncated (not a checkpoint this build wrote)");
    KeypointTracker t(options_.label, options_.keypoints.assembly, options_.keypoints.track);
    JointFilter j(options_.keypoints.filter);
    VOXCAP_RETURN_IF_ERROR(t.RestoreState(tracker));
    VOXCAP_RETURN_IF_ERROR(j.RestoreState(filter));
    VOXCAP_RETURN_IF_ERROR(keypoint_tracker_->RestoreState(tracker));
    VOXCAP_RETURN_IF_ERROR(joint_filter_->RestoreState(filter));
    keypoint_tracker_->ReserveIds(next_track_id);
    keypoints_used_ = true;
    return OkStatus();
  }
  // Without a codebook (skeletons off now) the pose state has no use.
  if (!poses_) pose_state = {};
  // Both are checked before either is replaced.
  VolumeLabeler labeler(*rig_.volume, options_.label);
  if (!label_state.empty()) VOXCAP_RETURN_IF_ERROR(labeler.RestoreState(label_state));
  if (!pose_state.empty()) VOXCAP_RETURN_IF_ERROR(poses_->RestoreState(pose_state));
  if (!label_state.empty()) VOXCAP_RETURN_IF_ERROR(labeler_->RestoreState(label_state));
  labeler_->ReserveIds(next_track_id);
  keypoint_tracker_->ReserveIds(next_track_id);
  previous_ = {};  // no predicted silhouettes for the first frame after a resume
  return OkStatus();
}

}  // namespace voxcap
