// The studio's dataset writer: a rendered scene to disk in the dataset layout
// (docs/dataset-format.md) that io/dataset.h reads back.
//
//   Status s = WriteStudioDataset(*studio, "out/demo", {});
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "core/status.h"
#include "sim/studio.h"

namespace voxcap {

struct WriteOptions {
  int max_frames = -1;         // -1 = the scene's frame count
  bool write_masks = true;
  bool write_voxels = true;
  // Called after each frame with (frames done, frames total).
  std::function<void(int, int)> progress;
};

struct WriteStats {
  int frames = 0;
  int views = 0;
  double render_seconds = 0;  // summed over threads: render only (no encode/IO)
  double encode_seconds = 0;
  double wall_seconds = 0;
  int64_t bytes = 0;
};

StatusOr<WriteStats> WriteStudioDataset(const Studio& studio, const std::string& dir,
                                        const WriteOptions& options);

}  // namespace voxcap
