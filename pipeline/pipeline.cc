#include "pipeline/pipeline.h"

#include <chrono>

#include <tbb/parallel_for.h>

namespace voxcap {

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
  if (codebook) VOXCAP_RETURN_IF_ERROR(options.pose.Check());
  std::unique_ptr<CapturePipeline> p(new CapturePipeline());
  p->rig_ = rig;
  p->options_ = options;
  p->codebook_ = std::move(codebook);
  VOXCAP_ASSIGN_OR_RETURN(ProjectionTable table, ProjectionTable::Build(rig, *rig.volume));
  p->table_ = std::make_unique<ProjectionTable>(std::move(table));
  p->carver_ = std::make_unique<Carver>(p->table_.get(), options.carve);
  p->labeler_ = std::make_unique<VolumeLabeler>(*rig.volume, options.label);
  if (p->codebook_)
    p->poses_ = std::make_unique<PoseEstimator>(p->codebook_.get(), *rig.volume, options.pose);
  return p;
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
  return OkStatus();
}

Status CapturePipeline::Process(const std::vector<cv::Mat>& images, int64_t frame,
                                int64_t timestamp_us, FrameOutput* out) {
  if (segmenters_.empty()) return FailedPreconditionError("pipeline: no background set");
  using Clock = std::chrono::steady_clock;
  out->frame = frame;
  out->timestamp_us = timestamp_us;
  out->poses.clear();
  std::vector<ColourDistortionSegmenter*> segs;
  for (auto& s : segmenters_) segs.push_back(s.get());
  const auto t0 = Clock::now();
  VOXCAP_RETURN_IF_ERROR(carver_->CarveFromImages(segs, images, &out->hull));
  const auto t1 = Clock::now();
  VOXCAP_RETURN_IF_ERROR(labeler_->Label(out->hull, frame, timestamp_us, &out->labels));
  const auto t2 = Clock::now();
  if (poses_) VOXCAP_RETURN_IF_ERROR(poses_->Estimate(out->hull, out->labels, timestamp_us, &out->poses));
  const auto t3 = Clock::now();
  out->timings = {Ms(t0, t1), Ms(t1, t2), Ms(t2, t3)};
  return OkStatus();
}

}  // namespace voxcap
