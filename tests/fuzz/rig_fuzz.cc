// Rig documents (YAML, JSON, XML; the first byte picks the format) through
// the parser the server runs on every CreateSession.
#include <cstddef>
#include <cstdint>
#include <string>

#include "pipeline/geometry/rig.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  static const char* const kFormats[] = {".yaml", ".json", ".xml"};
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  voxcap::StatusOr<voxcap::Rig> rig = voxcap::ParseRig(text, kFormats[data[0] % 3], "fuzz");
  // What parses must pass its own check and survive a round trip.
  if (rig.ok()) {
    if (!rig->Check().ok()) __builtin_trap();
    voxcap::StatusOr<std::string> again = voxcap::SerializeRig(*rig, ".yaml");
    if (again.ok() && !voxcap::ParseRig(*again, ".yaml", "again").ok()) __builtin_trap();
  }
  return 0;
}
