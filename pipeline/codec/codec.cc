#include "pipeline/codec/codec.h"

#include <turbojpeg.h>

#include <cstring>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace voxcap {
namespace {

struct Handle {
  tjhandle h = nullptr;
  explicit Handle(bool compress) : h(compress ? tjInitCompress() : tjInitDecompress()) {}
  ~Handle() {
    if (h) tjDestroy(h);
  }
};

// The thread's decompressor. libjpeg keeps state between calls, so a handle
// that saw a failure (a header it refused, data that ended early) can refuse
// the next good image ("two SOI markers"); Discard() replaces it, and every
// failing path below calls it, so one bad image never poisons the next.
struct Decompressor {
  static tjhandle Get() { return Slot().h; }
  static void Discard() {
    Handle& slot = Slot();
    if (slot.h) tjDestroy(slot.h);
    slot.h = tjInitDecompress();
  }

 private:
  static Handle& Slot() {
    thread_local Handle handle(false);
    return handle;
  }
};

Status CheckSide(int w, int h, const char* what) {
  if (w <= 0 || h <= 0 || w > kMaxImageSide || h > kMaxImageSide) {
    return InvalidArgumentError(std::string(what) + " size out of range: " + std::to_string(w) +
                                "x" + std::to_string(h));
  }
  return OkStatus();
}

uint32_t BigEndian32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
}

StatusOr<ImageInfo> ProbePng(const uint8_t* data, size_t size) {
  static const uint8_t kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  // Signature, then the IHDR chunk: length, "IHDR", width, height.
  if (size < 24 || std::memcmp(data, kSig, 8) != 0 || std::memcmp(data + 12, "IHDR", 4) != 0) {
    return InvalidArgumentError("not a PNG (no PNG signature and IHDR header)");
  }
  const uint32_t w = BigEndian32(data + 16), h = BigEndian32(data + 20);
  if (w > static_cast<uint32_t>(kMaxImageSide) || h > static_cast<uint32_t>(kMaxImageSide)) {
    return InvalidArgumentError("PNG size out of range: " + std::to_string(w) + "x" + std::to_string(h));
  }
  VOXCAP_RETURN_IF_ERROR(CheckSide(static_cast<int>(w), static_cast<int>(h), "PNG"));
  return ImageInfo{static_cast<int>(w), static_cast<int>(h)};
}

int RawChannels(ImageEncoding e) { return e == ImageEncoding::kRawGray8 ? 1 : 3; }

}  // namespace

const char* ImageEncodingName(ImageEncoding e) {
  switch (e) {
    case ImageEncoding::kJpeg: return "JPEG";
    case ImageEncoding::kPng: return "PNG";
    case ImageEncoding::kRawBgr8: return "raw BGR8";
    case ImageEncoding::kRawRgb8: return "raw RGB8";
    case ImageEncoding::kRawGray8: return "raw GRAY8";
  }
  return "?";
}

StatusOr<ImageInfo> ProbeImage(ImageEncoding encoding, const uint8_t* data, size_t size,
                               int raw_width, int raw_height) {
  switch (encoding) {
    case ImageEncoding::kJpeg: {
      if (size == 0) return InvalidArgumentError("not a JPEG: empty");
      tjhandle h = Decompressor::Get();
      if (!h) return InternalError("tjInitDecompress failed");
      int w = 0, ht = 0, subsamp = 0, colorspace = 0;
      if (tjDecompressHeader3(h, data, static_cast<unsigned long>(size), &w, &ht,  // NOLINT
                              &subsamp, &colorspace) != 0) {
        const std::string msg = tjGetErrorStr2(h);
        Decompressor::Discard();
        return InvalidArgumentError("not a JPEG: " + msg);
      }
      Status side = CheckSide(w, ht, "JPEG");
      if (!side.ok()) {
        Decompressor::Discard();
        return side;
      }
      return ImageInfo{w, ht};
    }
    case ImageEncoding::kPng:
      return ProbePng(data, size);
    case ImageEncoding::kRawBgr8:
    case ImageEncoding::kRawRgb8:
    case ImageEncoding::kRawGray8: {
      VOXCAP_RETURN_IF_ERROR(CheckSide(raw_width, raw_height, ImageEncodingName(encoding)));
      const size_t want = static_cast<size_t>(raw_width) * raw_height * RawChannels(encoding);
      if (size != want) {
        return InvalidArgumentError(std::string(ImageEncodingName(encoding)) + " " +
                                    std::to_string(raw_width) + "x" + std::to_string(raw_height) +
                                    " needs " + std::to_string(want) + " bytes, got " +
                                    std::to_string(size));
      }
      return ImageInfo{raw_width, raw_height};
    }
  }
  return InvalidArgumentError("unknown image encoding");
}

StatusOr<cv::Mat> DecodeImage(ImageEncoding encoding, const uint8_t* data, size_t size,
                              int raw_width, int raw_height) {
  VOXCAP_ASSIGN_OR_RETURN(ImageInfo info, ProbeImage(encoding, data, size, raw_width, raw_height));
  switch (encoding) {
    case ImageEncoding::kJpeg:
      return DecodeJpeg(data, size);
    case ImageEncoding::kPng: {
      const cv::Mat buf(1, static_cast<int>(size), CV_8U, const_cast<uint8_t*>(data));
      cv::Mat img;
      try {
        img = cv::imdecode(buf, cv::IMREAD_COLOR);
      } catch (const cv::Exception& e) {
        return InvalidArgumentError(std::string("corrupt PNG: ") + e.what());
      }
      if (img.empty() || img.cols != info.width || img.rows != info.height) {
        return InvalidArgumentError("corrupt PNG: the image data does not decode");
      }
      return img;
    }
    case ImageEncoding::kRawBgr8:
      return cv::Mat(info.height, info.width, CV_8UC3, const_cast<uint8_t*>(data)).clone();
    case ImageEncoding::kRawRgb8: {
      cv::Mat bgr;
      cv::cvtColor(cv::Mat(info.height, info.width, CV_8UC3, const_cast<uint8_t*>(data)), bgr,
                   cv::COLOR_RGB2BGR);
      return bgr;
    }
    case ImageEncoding::kRawGray8: {
      cv::Mat bgr;
      cv::cvtColor(cv::Mat(info.height, info.width, CV_8UC1, const_cast<uint8_t*>(data)), bgr,
                   cv::COLOR_GRAY2BGR);
      return bgr;
    }
  }
  return InvalidArgumentError("unknown image encoding");
}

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
  VOXCAP_ASSIGN_OR_RETURN(ImageInfo info, ProbeImage(ImageEncoding::kJpeg, data, size));
  tjhandle h = Decompressor::Get();
  cv::Mat bgr(info.height, info.width, CV_8UC3);
  // A warning (e.g. a premature end of data that libjpeg pads) still gives
  // an image; only fatal errors are refused. Either way the handle is
  // replaced after a non-zero return.
  if (tjDecompress2(h, data, static_cast<unsigned long>(size), bgr.data, info.width, 0,  // NOLINT
                    info.height, TJPF_BGR, TJFLAG_FASTDCT) != 0) {
    const bool fatal = tjGetErrorCode(h) == TJERR_FATAL;
    const std::string msg = tjGetErrorStr2(h);
    Decompressor::Discard();
    if (fatal) return InvalidArgumentError("corrupt JPEG: " + msg);
  }
  return bgr;
}

}  // namespace voxcap
