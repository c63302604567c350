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

}  // namespace
}  // namespace voxcap
