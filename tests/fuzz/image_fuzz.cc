// Image probing and decoding for every encoding a view may carry. The first
// byte picks the encoding, the next two the raw size. The oracle beyond "no
// crash": after any input, a known good JPEG still decodes on this thread
// (a failed decode once poisoned the shared decoder).
#include <cstddef>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/codec/codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using voxcap::ImageEncoding;
  static const std::vector<uint8_t> good = [] {
    std::vector<uint8_t> j;
    if (!voxcap::EncodeJpeg(cv::Mat(24, 32, CV_8UC3, cv::Scalar(10, 120, 200)), 90, &j).ok()) __builtin_trap();
    return j;
  }();
  if (size < 3) return 0;
  static const ImageEncoding kEnc[] = {ImageEncoding::kJpeg, ImageEncoding::kPng, ImageEncoding::kRawBgr8,
                                       ImageEncoding::kRawRgb8, ImageEncoding::kRawGray8};
  const ImageEncoding e = kEnc[data[0] % 5];
  const int w = data[1], h = data[2];
  voxcap::StatusOr<voxcap::ImageInfo> info = voxcap::ProbeImage(e, data + 3, size - 3, w, h);
  if (info.ok() && static_cast<int64_t>(info->width) * info->height <= (1 << 22)) {
    voxcap::StatusOr<cv::Mat> m = voxcap::DecodeImage(e, data + 3, size - 3, w, h);
    if (m.ok() && (m->cols != info->width || m->rows != info->height || m->type() != CV_8UC3)) __builtin_trap();
  }
  voxcap::StatusOr<cv::Mat> again = voxcap::DecodeJpeg(good.data(), good.size());
  if (!again.ok() || again->cols != 32 || again->rows != 24) __builtin_trap();
  return 0;
}
