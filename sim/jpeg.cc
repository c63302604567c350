#include "sim/jpeg.h"

#include <turbojpeg.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>

namespace voxcap {
namespace {

struct Handle {
  tjhandle h = nullptr;
  explicit Handle(bool compress) : h(compress ? tjInitCompress() : tjInitDecompress()) {}
  ~Handle() {
    if (h) tjDestroy(h);
  }
};

}  // namespace

Status EncodeJpeg(const cv::Mat& bgr, int quality, std::vector<uint8_t>* out) {
  if (bgr.type() != CV_8UC3 || !bgr.isContinuous()) {
    return InvalidArgumentError("EncodeJpeg: expected a continuous 8-bit BGR image");
  }
  thread_local Handle handle(true);
  if (!handle.h) return InternalError("tjInitCompress failed");
  unsigned char* buf = nullptr;
  unsigned long size = 0;  // NOLINT(runtime/int): TurboJPEG's type
  if (tjCompress2(handle.h, bgr.data, bgr.cols, 0, bgr.rows, TJPF_BGR, &buf, &size, TJSAMP_420,
                  quality, TJFLAG_FASTDCT) != 0) {
    std::string msg = tjGetErrorStr2(handle.h);
    if (buf) tjFree(buf);
    return InternalError("JPEG encode: " + msg);
  }
  out->assign(buf, buf + size);
  tjFree(buf);
  return OkStatus();
}

StatusOr<cv::Mat> JpegRoundTrip(const cv::Mat& bgr, int quality) {
  thread_local std::vector<uint8_t> jpg;
  VOXCAP_RETURN_IF_ERROR(EncodeJpeg(bgr, quality, &jpg));
  return DecodeJpeg(jpg.data(), jpg.size());
}

StatusOr<cv::Mat> DecodeJpeg(const uint8_t* data, size_t size) {
  thread_local Handle handle(false);
  if (!handle.h) return InternalError("tjInitDecompress failed");
  int w = 0, h = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(handle.h, data, size, &w, &h, &subsamp, &colorspace) != 0) {
    return InvalidArgumentError(std::string("not a JPEG: ") + tjGetErrorStr2(handle.h));
  }
  if (w <= 0 || h <= 0 || w > 16384 || h > 16384) {
    return InvalidArgumentError("JPEG size out of range: " + std::to_string(w) + "x" +
                                std::to_string(h));
  }
  cv::Mat bgr(h, w, CV_8UC3);
  if (tjDecompress2(handle.h, data, size, bgr.data, w, 0, h, TJPF_BGR, TJFLAG_FASTDCT) != 0 &&
      tjGetErrorCode(handle.h) == TJERR_FATAL) {
    return InvalidArgumentError(std::string("corrupt JPEG: ") + tjGetErrorStr2(handle.h));
  }
  return bgr;
}

Status WriteFileAtomic(const std::string& path, const void* data, size_t size) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return UnavailableError(path + ": cannot open for writing");
    out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
    if (!out.flush()) return UnavailableError(path + ": write failed (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return UnavailableError(path + ": " + ec.message());
  return OkStatus();
}

StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(path + ": cannot open");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return bytes;
}

}  // namespace voxcap
