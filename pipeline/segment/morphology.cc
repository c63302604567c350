#include "pipeline/segment/morphology.h"

#include <opencv2/imgproc.hpp>
#include <vector>

namespace voxcap {

namespace {

// Adds one bit-plane into a 4-bit bit-sliced counter (counts up to 15).
inline void AddBit(uint64_t b, uint64_t& c0, uint64_t& c1, uint64_t& c2, uint64_t& c3) {
  const uint64_t k0 = c0 & b;
  c0 ^= b;
  const uint64_t k1 = c1 & k0;
  c1 ^= k0;
  const uint64_t k2 = c2 & k1;
  c2 ^= k1;
  c3 |= k2;
}

// Counts, for 64 pixels at a time, how many of the 3x3 neighbourhood (centre
// included or not) are set, as a 4-bit bit-sliced counter, and lets `rule`
// turn (centre, counter bits) into the output word.
template <typename Rule>
void Neighbourhood3x3(const BitMask& in, bool count_centre, Rule rule, BitMask* out) {
  const int w = in.width(), h = in.height(), nw = in.words_per_row();
  out->Reset(w, h);
  const uint64_t last_mask = (w % 64) ? ((uint64_t{1} << (w % 64)) - 1) : ~uint64_t{0};
  const bool empty_is_empty = rule(0, 0, 0, 0, 0) == 0;
  for (int y = 0; y < h; ++y) {
    const uint64_t* rows[3] = {y > 0 ? in.Row(y - 1) : nullptr, in.Row(y),
                               y + 1 < h ? in.Row(y + 1) : nullptr};
    uint64_t* dst = out->Row(y);
    for (int k = 0; k < nw; ++k) {
      uint64_t any = 0;
      for (int r = 0; r < 3; ++r) {
        if (!rows[r]) continue;
        any |= rows[r][k] | (k > 0 ? rows[r][k - 1] >> 63 : 0) |
               (k + 1 < nw ? rows[r][k + 1] << 63 : 0);
      }
      if (!any && empty_is_empty) {  // masks are mostly empty: skip the counting
        dst[k] = 0;
        continue;
      }
      uint64_t c0 = 0, c1 = 0, c2 = 0, c3 = 0;
      for (int r = 0; r < 3; ++r) {
        if (!rows[r]) continue;
        const uint64_t mid = rows[r][k];
        const uint64_t prev = k > 0 ? rows[r][k - 1] : 0;
        const uint64_t next = k + 1 < nw ? rows[r][k + 1] : 0;
        if (r != 1 || count_centre) AddBit(mid, c0, c1, c2, c3);
        AddBit((mid << 1) | (prev >> 63), c0, c1, c2, c3);  // neighbour at x-1
        AddBit((mid >> 1) | (next << 63), c0, c1, c2, c3);  // neighbour at x+1
      }
      uint64_t v = rule(rows[1][k], c0, c1, c2, c3);
      if (k == nw - 1) v &= last_mask;
      dst[k] = v;
    }
  }
}

}  // namespace

void MajorityFilter3x3(const BitMask& in, BitMask* out) {
  // count >= 5 of 9  <=>  c3 | (c2 & (c1 | c0))
  Neighbourhood3x3(
      in, true,
      [](uint64_t, uint64_t c0, uint64_t c1, uint64_t c2, uint64_t c3) {
        return c3 | (c2 & (c1 | c0));
      },
      out);
}

void SpeckleFilter3x3(const BitMask& in, BitMask* out) {
  // Keep set pixels with >= 2 of 8 neighbours set, set clear ones with >= 6.
  Neighbourhood3x3(
      in, false,
      [](uint64_t centre, uint64_t, uint64_t c1, uint64_t c2, uint64_t c3) {
        const uint64_t ge2 = c1 | c2 | c3, ge6 = c3 | (c2 & c1);
        return (centre & ge2) | (~centre & ge6);
      },
      out);
}

void Dilate3x3(const BitMask& in, BitMask* out) {
  const int w = in.width(), h = in.height(), nw = in.words_per_row();
  out->Reset(w, h);
  const uint64_t last_mask = (w % 64) ? ((uint64_t{1} << (w % 64)) - 1) : ~uint64_t{0};
  std::vector<uint64_t> horiz(static_cast<size_t>(nw) * h);
  for (int y = 0; y < h; ++y) {
    const uint64_t* r = in.Row(y);
    for (int k = 0; k < nw; ++k) {
      const uint64_t prev = k > 0 ? r[k - 1] : 0, next = k + 1 < nw ? r[k + 1] : 0;
      horiz[static_cast<size_t>(y) * nw + k] =
          r[k] | (r[k] << 1) | (prev >> 63) | (r[k] >> 1) | (next << 63);
    }
  }
  for (int y = 0; y < h; ++y) {
    uint64_t* dst = out->Row(y);
    for (int k = 0; k < nw; ++k) {
      uint64_t v = horiz[static_cast<size_t>(y) * nw + k];
      if (y > 0) v |= horiz[static_cast<size_t>(y - 1) * nw + k];
      if (y + 1 < h) v |= horiz[static_cast<size_t>(y + 1) * nw + k];
      if (k == nw - 1) v &= last_mask;
      dst[k] = v;
    }
  }
}

void Erode3x3(const BitMask& in, BitMask* out) {
  const int w = in.width(), h = in.height(), nw = in.words_per_row();
  out->Reset(w, h);
  if (h < 3) return;  // every pixel touches the border
  const uint64_t last_mask = (w % 64) ? ((uint64_t{1} << (w % 64)) - 1) : ~uint64_t{0};
  // Outside the image counts as background: the first and last columns go.
  std::vector<uint64_t> horiz(static_cast<size_t>(nw) * h);
  for (int y = 0; y < h; ++y) {
    const uint64_t* r = in.Row(y);
    for (int k = 0; k < nw; ++k) {
      const uint64_t cur = k == nw - 1 ? r[k] & last_mask : r[k];
      const uint64_t prev = k > 0 ? r[k - 1] : 0, next = k + 1 < nw ? r[k + 1] : 0;
      horiz[static_cast<size_t>(y) * nw + k] = cur & ((cur << 1) | (prev >> 63)) & ((cur >> 1) | (next << 63));
    }
  }
  for (int y = 1; y + 1 < h; ++y) {
    uint64_t* dst = out->Row(y);
    for (int k = 0; k < nw; ++k) {
      dst[k] = horiz[static_cast<size_t>(y) * nw + k] & horiz[static_cast<size_t>(y - 1) * nw + k] &
               horiz[static_cast<size_t>(y + 1) * nw + k];
    }
  }
}

namespace {

// Sets to `value` the pixels of `m` in components of `parts` (nonzero
// pixels, `connectivity` 4 or 8) smaller than `min_area` pixels.
void FillSmallComponents(const cv::Mat& parts, int connectivity, int min_area, uint8_t value,
                         cv::Mat* m) {
  cv::Mat labels, stats, centroids;
  const int n =
      cv::connectedComponentsWithStats(parts, labels, stats, centroids, connectivity, CV_32S);
  for (int y = 0; y < m->rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uint8_t* r = m->ptr<uint8_t>(y);
    for (int x = 0; x < m->cols; ++x) {
      if (l[x] > 0 && l[x] < n && stats.at<int>(l[x], cv::CC_STAT_AREA) < min_area) r[x] = value;
    }
  }
}

}  // namespace

void CleanBlobs(BitMask* mask, int min_blob, int max_hole) {
  cv::Mat m = mask->ToMat();
  if (min_blob > 0) FillSmallComponents(m.clone(), 8, min_blob, 0, &m);
  if (max_hole > 0) {
    const cv::Mat holes = m == 0;
    FillSmallComponents(holes, 4, max_hole, 255, &m);
  }
  *mask = BitMask::FromMat(m);
}

}  // namespace voxcap
