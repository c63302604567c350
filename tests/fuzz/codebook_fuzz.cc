// The codebook reader past its checksum: the input is the file's body, and
// the fuzzer wraps it in the magic, the version and a correct FNV-1a, so
// every input reaches the structural checks (counts, offsets, ranges).
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "pipeline/pose/codebook.h"

namespace {
uint64_t Fnv1a(const char* p, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) h = (h ^ static_cast<uint8_t>(p[i])) * 1099511628211ull;
  return h;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const char kMagic[8] = {'V', 'O', 'X', 'C', 'P', 'C', 'B', '\n'};
  std::vector<char> file(kMagic, kMagic + 8);
  file.insert(file.end(), reinterpret_cast<const char*>(data), reinterpret_cast<const char*>(data) + size);
  // The version field is the body's first 4 bytes; keep the fuzzer's or
  // force the current one (half the inputs), so both paths are reached.
  if (size >= 4 && (data[0] & 1)) {
    const uint32_t v = voxcap::kCodebookVersion;
    std::memcpy(file.data() + 8, &v, 4);
  }
  const uint64_t h = Fnv1a(file.data() + 8, file.size() - 8);
  const char* hp = reinterpret_cast<const char*>(&h);
  file.insert(file.end(), hp, hp + 8);
  voxcap::IndexOptions o;
  o.ef_construction = 8;
  o.m = 4;
  o.threads = 1;
  static_cast<void>(voxcap::Codebook::FromBytes(std::move(file), "fuzz.vxcb", o, ""));
  return 0;
}
