// Image codecs for the pipeline's first stage: JPEG with libjpeg-turbo's
// TurboJPEG API (one handle per thread, reused: creating a handle per image
// costs more than a VGA encode), PNG through OpenCV, and raw pixel buffers.
// ProbeImage reads only the header, so an image larger than the rig says is
// refused before any pixel is decoded.
//
//   StatusOr<ImageInfo> info = ProbeImage(ImageEncoding::kJpeg, bytes, n);
//   StatusOr<cv::Mat> bgr = DecodeImage(ImageEncoding::kJpeg, bytes, n);
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "core/status.h"

namespace voxcap {

enum class ImageEncoding {
  kJpeg,
  kPng,
  kRawBgr8,   // width * height * 3 bytes, row-major, B G R
  kRawRgb8,   // width * height * 3 bytes, R G B
  kRawGray8,  // width * height bytes
};

const char* ImageEncodingName(ImageEncoding e);

struct ImageInfo {
  int width = 0, height = 0;
};

// Largest side accepted by any decoder here (a guard before allocation).
constexpr int kMaxImageSide = 16384;

// `raw_width` / `raw_height` describe raw buffers (ignored for JPEG and PNG).
StatusOr<ImageInfo> ProbeImage(ImageEncoding encoding, const uint8_t* data, size_t size,
                               int raw_width = 0, int raw_height = 0);
// Decodes to 8-bit BGR. A gray raw image is expanded to three channels.
StatusOr<cv::Mat> DecodeImage(ImageEncoding encoding, const uint8_t* data, size_t size,
                              int raw_width = 0, int raw_height = 0);

Status EncodeJpeg(const cv::Mat& bgr, int quality, std::vector<uint8_t>* out);
StatusOr<cv::Mat> DecodeJpeg(const uint8_t* data, size_t size);
// Encode then decode: the image as a client's JPEG delivers it.
StatusOr<cv::Mat> JpegRoundTrip(const cv::Mat& bgr, int quality);

}  // namespace voxcap
