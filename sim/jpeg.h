// JPEG encoding and decoding with libjpeg-turbo's TurboJPEG API (one handle per
// thread, reused: creating a handle per image costs more than a VGA encode).
//
//   std::vector<uint8_t> jpg;
//   Status s = EncodeJpeg(bgr, 85, &jpg);
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/util/status.h"

namespace voxcap {

Status EncodeJpeg(const cv::Mat& bgr, int quality, std::vector<uint8_t>* out);
StatusOr<cv::Mat> DecodeJpeg(const uint8_t* data, size_t size);
// Encode then decode: the image as a client's JPEG delivers it.
StatusOr<cv::Mat> JpegRoundTrip(const cv::Mat& bgr, int quality);
Status WriteFileAtomic(const std::string& path, const void* data, size_t size);
StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path);

}  // namespace voxcap
