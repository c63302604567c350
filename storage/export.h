// A session's stored poses as files: CSV and JSON lines (every track, or
// one), TRC (OpenSim's marker format) and BVH (a joint hierarchy with
// rotations), one track each. Written in chunks, read from the store page by
// page, so a long session never sits in memory whole.
//
//   Status s = WriteExport(store, session, 1, ExportFormat::kTrc,
//                          [&](const std::string& chunk) { out << chunk; return true; });
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

#include "storage/store.h"

namespace voxcap {

enum class ExportFormat { kCsv, kJsonLines, kTrc, kBvh };

// The format's name as users write it ("csv", "jsonl", "trc", "bvh"; the
// API's enum names are EXPORT_ + the name in capitals). INVALID_ARGUMENT
// naming the choices for anything else.
StatusOr<ExportFormat> ParseExportFormat(std::string_view name);

struct ExportInfo {
  std::string content_type;
  std::string filename;  // suggested: session-<id>[-track-<n>].<ext>
};

// INVALID_ARGUMENT when the format needs one track and `track` is 0.
StatusOr<ExportInfo> DescribeExport(int64_t session, int track, ExportFormat format);

// `sink` gets the file in chunks (about 64 KiB); returning false stops the
// export (CANCELLED). NOT_FOUND for a track with no poses (TRC, BVH).
Status WriteExport(Store& store, int64_t session, int track, ExportFormat format,
                   const std::function<bool(const std::string&)>& sink);

}  // namespace voxcap
