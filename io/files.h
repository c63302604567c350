// Whole-file helpers for local files (datasets, rigs, exports): written
// atomically (a temporary file renamed over the target), read whole.
//
//   Status s = WriteFileAtomic("000000.jpg", jpg.data(), jpg.size());
//   StatusOr<std::vector<uint8_t>> rig = ReadFileBytes("rig.yaml");
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"

namespace voxcap {

Status WriteFileAtomic(const std::string& path, const void* data, size_t size);
StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path);
// mkdir -p; UNAVAILABLE naming the folder when it cannot be made.
Status MakeDirs(const std::string& dir);

}  // namespace voxcap
