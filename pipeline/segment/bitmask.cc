#include "pipeline/segment/bitmask.h"

#include <bit>

namespace voxcap {

int64_t BitMask::Count() const {
  int64_t n = 0;
  for (uint64_t w : bits_) n += std::popcount(w);
  return n;
}

BitMask BitMask::FromMat(const cv::Mat& mask8) {
  CV_Assert(mask8.type() == CV_8UC1);
  BitMask m(mask8.cols, mask8.rows);
  for (int y = 0; y < mask8.rows; ++y) {
    const uint8_t* src = mask8.ptr<uint8_t>(y);
    uint64_t* dst = m.Row(y);
    for (int x = 0; x < mask8.cols; ++x) {
      dst[x >> 6] |= static_cast<uint64_t>(src[x] != 0) << (x & 63);
    }
  }
  return m;
}

cv::Mat BitMask::ToMat() const {
  cv::Mat out(height_, width_, CV_8UC1);
  for (int y = 0; y < height_; ++y) {
    const uint64_t* src = Row(y);
    uint8_t* dst = out.ptr<uint8_t>(y);
    for (int x = 0; x < width_; ++x) dst[x] = ((src[x >> 6] >> (x & 63)) & 1) ? 255 : 0;
  }
  return out;
}

}  // namespace voxcap
