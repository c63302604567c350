// Clean-up of bit-packed masks, 64 pixels per word operation: 3x3 majority
// and speckle filters, dilation, erosion, small-blob and hole removal.
#pragma once

#include "pipeline/segment/bitmask.h"

namespace voxcap {

// 3x3 majority vote, 64 pixels per word operation (removes speckle, fills pinholes).
void MajorityFilter3x3(const BitMask& in, BitMask* out);
// Drops foreground pixels with < 2 foreground neighbours, fills background
// pixels with >= 6 (of 8), 64 pixels per word operation.
void SpeckleFilter3x3(const BitMask& in, BitMask* out);
// 3x3 dilation (OR of the 8-neighbourhood), 64 pixels per word operation.
void Dilate3x3(const BitMask& in, BitMask* out);
// 3x3 erosion (AND of the 8-neighbourhood; outside the image is background).
void Erode3x3(const BitMask& in, BitMask* out);
// Removes foreground blobs below min_blob pixels and fills holes below max_hole.
void CleanBlobs(BitMask* mask, int min_blob, int max_hole);

}  // namespace voxcap
