// Studio scene descriptions (YAML, yaml-cpp).
#include <cstddef>
#include <cstdint>
#include <string>

#include "sim/scene.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  static_cast<void>(voxcap::ParseScene(text, "fuzz.yaml", "/nonexistent"));
  return 0;
}
