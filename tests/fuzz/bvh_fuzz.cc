// BVH motion files (the mocap clips codebooks are built from).
#include <cstddef>
#include <cstdint>
#include <string>

#include "sim/bvh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  static_cast<void>(voxcap::ParseBvh(text, "fuzz.bvh"));
  return 0;
}
