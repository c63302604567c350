// Frame sets from a dataset on disk (a studio dataset directory, or a video
// manifest: one video file per camera plus the rig): what `voxcap upload`
// and the tests send.
#pragma once

#include <string>
#include <vector>

#include "proto/voxcap.pb.h"
#include "io/dataset.h"

namespace voxcap {

namespace pb = ::voxcap::v1;

// A CreateSessionRequest with the dataset's rig (and volume) as YAML.
StatusOr<pb::CreateSessionRequest> SessionRequestFor(const Dataset& dataset, const std::string& name);
// One frame set of JPEG views (the studio's files as they are on disk).
Status DatasetFrameSet(Dataset& dataset, int frame, pb::FrameSet* out);
// The dataset's empty-room frames, one frame set each.
StatusOr<std::vector<pb::FrameSet>> DatasetBackground(Dataset& dataset, int max_frames);

}  // namespace voxcap
