// File helpers for the studio's datasets; the JPEG codec itself lives in
// pipeline/codec (the server decodes with it too).
//
//   std::vector<uint8_t> jpg;
//   Status s = EncodeJpeg(bgr, 85, &jpg);
//   s = WriteFileAtomic("000000.jpg", jpg.data(), jpg.size());
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/codec/codec.h"
#include "pipeline/util/status.h"

namespace voxcap {

Status WriteFileAtomic(const std::string& path, const void* data, size_t size);
StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path);

}  // namespace voxcap
