// A session's stored poses as files: CSV and JSON lines (every track, or
// one), TRC (OpenSim's marker format) and BVH (a joint hierarchy with
// rotations), one track each. Produced in chunks, read from the store page
// by page, so a long session never sits in memory whole (TRC and BVH hold
// their one track's poses).
//
//   Status s = WriteExport(store, session, 1, ExportFormat::kTrc,
//                          [&](const std::string& chunk) { out << chunk; return true; });
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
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

// An export read a chunk at a time: each Next() does a bounded piece of work
// (a page of poses from the store, or a page of rows) and nothing runs
// between calls, so a receiver that reads slowly holds no thread.
class Exporter {
 public:
  // INVALID_ARGUMENT for a bad track or format, NOT_FOUND for a session that
  // does not exist or (TRC, BVH) a track with no poses.
  static StatusOr<std::unique_ptr<Exporter>> Open(Store& store, int64_t session, int track,
                                                  ExportFormat format);
  ~Exporter();
  const ExportInfo& info() const { return info_; }
  // The next chunk of the file (at most 64 KiB); empty once it is complete.
  // The store is read while the session may still be growing: poses stored
  // later than the page being read are included.
  StatusOr<std::string> Next();

  class Source;  // one format's producer (export.cc)

 private:
  Exporter(ExportInfo info, std::unique_ptr<Source> source);
  ExportInfo info_;
  std::unique_ptr<Source> source_;
  std::string pending_;  // produced, not yet returned from pos_ on
  size_t pos_ = 0;
  bool done_ = false;
};

// The whole export through `sink`, chunk by chunk; returning false stops it
// (CANCELLED).
Status WriteExport(Store& store, int64_t session, int track, ExportFormat format,
                   const std::function<bool(const std::string&)>& sink);

}  // namespace voxcap
