#include "pipeline/codec/codec.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace voxcap {
namespace {

cv::Mat Pattern(int w, int h) {
  cv::Mat img(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img.at<cv::Vec3b>(y, x) = cv::Vec3b(x % 256, y % 256, (x + y) % 256);
  return img;
}

TEST(Codec, JpegHeaderAndDecode) {
  const cv::Mat img = Pattern(320, 200);
  std::vector<uint8_t> jpg;
  ASSERT_TRUE(EncodeJpeg(img, 90, &jpg).ok());
  auto info = ProbeImage(ImageEncoding::kJpeg, jpg.data(), jpg.size());
  ASSERT_TRUE(info.ok()) << info.status().ToString();
  EXPECT_EQ(info->width, 320);
  EXPECT_EQ(info->height, 200);
  auto dec = DecodeImage(ImageEncoding::kJpeg, jpg.data(), jpg.size());
  ASSERT_TRUE(dec.ok());
  EXPECT_LT(cv::norm(*dec, img, cv::NORM_L1) / img.total() / 3, 4.0);
}

TEST(Codec, PngHeaderAndDecodeIsLossless) {
  const cv::Mat img = Pattern(64, 48);
  std::vector<uint8_t> png;
  ASSERT_TRUE(cv::imencode(".png", img, png));
  auto info = ProbeImage(ImageEncoding::kPng, png.data(), png.size());
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->width, 64);
  EXPECT_EQ(info->height, 48);
  auto dec = DecodeImage(ImageEncoding::kPng, png.data(), png.size());
  ASSERT_TRUE(dec.ok());
  EXPECT_EQ(cv::norm(*dec, img, cv::NORM_INF), 0);
}

TEST(Codec, RawFormats) {
  const cv::Mat img = Pattern(8, 4);
  auto bgr = DecodeImage(ImageEncoding::kRawBgr8, img.data, img.total() * 3, 8, 4);
  ASSERT_TRUE(bgr.ok());
  EXPECT_EQ(cv::norm(*bgr, img, cv::NORM_INF), 0);
  cv::Mat rgb;
  cv::cvtColor(img, rgb, cv::COLOR_BGR2RGB);
  auto from_rgb = DecodeImage(ImageEncoding::kRawRgb8, rgb.data, rgb.total() * 3, 8, 4);
  ASSERT_TRUE(from_rgb.ok());
  EXPECT_EQ(cv::norm(*from_rgb, img, cv::NORM_INF), 0);
  const std::vector<uint8_t> gray(32, 7);
  auto g = DecodeImage(ImageEncoding::kRawGray8, gray.data(), gray.size(), 8, 4);
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(g->type(), CV_8UC3);
  EXPECT_EQ(g->at<cv::Vec3b>(3, 7), cv::Vec3b(7, 7, 7));
}

TEST(Codec, BadInputIsRefusedWithAMessage) {
  const std::vector<uint8_t> junk(100, 0x42);
  for (ImageEncoding e : {ImageEncoding::kJpeg, ImageEncoding::kPng}) {
    auto r = DecodeImage(e, junk.data(), junk.size());
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("not a"), std::string::npos) << r.status().message();
  }
  EXPECT_FALSE(DecodeImage(ImageEncoding::kJpeg, nullptr, 0).ok());
  // Raw: the byte count must match the stated size.
  auto r = DecodeImage(ImageEncoding::kRawBgr8, junk.data(), junk.size(), 8, 4);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("needs 96 bytes, got 100"), std::string::npos);
  EXPECT_FALSE(ProbeImage(ImageEncoding::kRawGray8, junk.data(), 0, 0, 0).ok());
  // A PNG header claiming a huge image is refused before decoding.
  std::vector<uint8_t> png;
  ASSERT_TRUE(cv::imencode(".png", Pattern(4, 4), png));
  png[16] = 0x7f;  // width's top byte
  auto p = ProbeImage(ImageEncoding::kPng, png.data(), png.size());
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find("out of range"), std::string::npos);
}

TEST(Codec, TruncatedJpegHeaderIsRefused) {
  const cv::Mat img = Pattern(64, 64);
  std::vector<uint8_t> jpg;
  ASSERT_TRUE(EncodeJpeg(img, 90, &jpg).ok());
  auto r = DecodeImage(ImageEncoding::kJpeg, jpg.data(), 40);
  EXPECT_FALSE(r.ok());
}

// A JPEG whose frame header claims w x h (the rest is the original's).
std::vector<uint8_t> Claiming(std::vector<uint8_t> jpg, int w, int h) {
  for (size_t i = 2; i + 9 < jpg.size(); ++i) {
    if (jpg[i] == 0xFF && jpg[i + 1] == 0xC0) {
      jpg[i + 5] = static_cast<uint8_t>(h >> 8);
      jpg[i + 6] = static_cast<uint8_t>(h);
      jpg[i + 7] = static_cast<uint8_t>(w >> 8);
      jpg[i + 8] = static_cast<uint8_t>(w);
      break;
    }
  }
  return jpg;
}

TEST(Codec, ABadJpegNeverPoisonsTheThreadsDecoder) {
  const cv::Mat img = Pattern(64, 48);
  std::vector<uint8_t> good;
  ASSERT_TRUE(EncodeJpeg(img, 90, &good).ok());
  const std::vector<uint8_t> header_only(good.begin(), good.begin() + 300);
  const std::vector<std::vector<uint8_t>> bad = {Claiming(good, 65535, 65535), Claiming(good, 0, 0), header_only,
                                                 {0xFF, 0xD8, 0xFF, 0xD8}, {0xFF}};
  for (const auto& b : bad) {
    static_cast<void>(DecodeImage(ImageEncoding::kJpeg, b.data(), b.size()));
    static_cast<void>(ProbeImage(ImageEncoding::kJpeg, b.data(), b.size()));
    // The next good image on this thread decodes exactly as before.
    auto r = DecodeImage(ImageEncoding::kJpeg, good.data(), good.size());
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(r->cols, 64);
    EXPECT_EQ(r->rows, 48);
    EXPECT_LT(cv::norm(*r, img, cv::NORM_INF), 64);
  }
}

}  // namespace
}  // namespace voxcap
