// Bit-packed binary masks: one bit per pixel, rows padded to 64-bit words.
// Eight times smaller than an 8-bit mask, so eight VGA silhouettes fit in L2
// for the carver's random lookups.
//
//   BitMask m(640, 480);
//   m.Set(x, y);
//   if (m.Get(x, y)) ...
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace voxcap {

class BitMask {
 public:
  BitMask() = default;
  BitMask(int width, int height) { Reset(width, height); }

  void Reset(int width, int height) {
    width_ = width;
    height_ = height;
    words_per_row_ = (width + 63) / 64;
    bits_.assign(static_cast<size_t>(words_per_row_) * height, 0);
  }
  int width() const { return width_; }
  int height() const { return height_; }
  int words_per_row() const { return words_per_row_; }
  bool Get(int x, int y) const {
    return (bits_[static_cast<size_t>(y) * words_per_row_ + (x >> 6)] >> (x & 63)) & 1;
  }
  void Set(int x, int y) {
    bits_[static_cast<size_t>(y) * words_per_row_ + (x >> 6)] |= uint64_t{1} << (x & 63);
  }
  uint64_t* Row(int y) { return bits_.data() + static_cast<size_t>(y) * words_per_row_; }
  const uint64_t* Row(int y) const { return bits_.data() + static_cast<size_t>(y) * words_per_row_; }
  int64_t Count() const;

  // 8-bit mask (0 / 255) <-> bits; any non-zero pixel is set.
  static BitMask FromMat(const cv::Mat& mask8);
  cv::Mat ToMat() const;

 private:
  int width_ = 0, height_ = 0, words_per_row_ = 0;
  std::vector<uint64_t> bits_;
};

}  // namespace voxcap
