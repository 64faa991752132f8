#include "underloc/onnx/sam2.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"

namespace fs = std::filesystem;
using namespace underloc;
using namespace underloc::onnx;

namespace {
const fs::path kData = UNDERLOC_ONNX_TESTDATA;
const fs::path kEncoder = kData / "sam2" / "sam2_fake_encoder.onnx";
const fs::path kDecoder = kData / "sam2" / "sam2_fake_decoder.onnx";
#define NEED_TESTDATA()                                 \
  if (!fs::exists(kEncoder) || !fs::exists(kDecoder))   \
  GTEST_SKIP() << "SAM2 test models missing (" << kData \
               << "): install python3-onnx (apt install python3-onnx) and rebuild"

// The fake decoder (testdata_gen/make_sam2_models.py): mask k is positive inside a disc of
// radius kRadius1024[k] (1024-resized frame) around the prompt, slope 4 per 1024-frame pixel.
constexpr double kRadius1024[2] = {64.0, 32.0};

// 200x100 image (non-square): resized to 1024x512, scale 5.12 on both axes.
cv::Mat Uniform(cv::Size s) { return cv::Mat(s, CV_8UC3, cv::Scalar(0, 128, 255)); }

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}
}  // namespace

TEST(Sam2Geometry, ResizedSizeKeepsAspectLongestSide1024) {
  EXPECT_EQ(Sam2ResizedSize({200, 100}), cv::Size(1024, 512));
  EXPECT_EQ(Sam2ResizedSize({640, 480}), cv::Size(1024, 768));
  EXPECT_EQ(Sam2ResizedSize({100, 300}), cv::Size(341, 1024));  // 341.33 -> 341
  EXPECT_EQ(Sam2ResizedSize({1024, 1024}), cv::Size(1024, 1024));
  EXPECT_THROW(Sam2ResizedSize({0, 10}), Error);
}

TEST(Sam2Geometry, PreprocessNormalisesRgbAndZeroPadsBottom) {
  const std::vector<float> in = Sam2Preprocess(Uniform({200, 100}));
  ASSERT_EQ(in.size(), 3u * 1024 * 1024);
  const size_t plane = 1024 * 1024;
  const float r = (1.0f - 0.485f) / 0.229f, g = (128 / 255.f - 0.456f) / 0.224f,
              b = (0.0f - 0.406f) / 0.225f;
  for (int y : {0, 300, 511}) {
    for (int x : {0, 700, 1023}) {
      EXPECT_NEAR(in[0 * plane + y * 1024 + x], r, 1e-5) << x << "," << y;
      EXPECT_NEAR(in[1 * plane + y * 1024 + x], g, 1e-5);
      EXPECT_NEAR(in[2 * plane + y * 1024 + x], b, 1e-5);
    }
  }
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(in[c * plane + 512 * 1024 + 3], 0.0f);
    EXPECT_EQ(in[c * plane + 1023 * 1024 + 1023], 0.0f);
  }
  EXPECT_THROW(Sam2Preprocess(cv::Mat(10, 10, CV_8UC1)), Error);
}

TEST(Sam2Geometry, UpsampleCropsTheValidRegion) {
  // Low-res rows 0..127 (the valid half of a 1024x512 input) positive, the padding negative:
  // after the crop every pixel of the 200x100 image is positive (a stretch would halve it).
  cv::Mat low(256, 256, CV_32F, cv::Scalar(-1.0f));
  low.rowRange(0, 128).setTo(1.0f);
  cv::Mat up = Sam2UpsampleLogits(low, {200, 100});
  ASSERT_EQ(up.size(), cv::Size(200, 100));
  double mn = 0, mx = 0;
  cv::minMaxLoc(up, &mn, &mx);
  EXPECT_GT(mn, 0.0);
  EXPECT_NEAR(up.at<float>(0, 0), 1.0f, 1e-6);
  EXPECT_NEAR(up.at<float>(50, 100), 1.0f, 1e-6);
  // Left half of the columns positive: the edge at 1024-frame x = 512 is x = 100 here.
  cv::Mat left(256, 256, CV_32F, cv::Scalar(-1.0f));
  left.colRange(0, 128).setTo(1.0f);
  up = Sam2UpsampleLogits(left, {200, 100});
  EXPECT_GT(up.at<float>(50, 98), 0.0f);
  EXPECT_LT(up.at<float>(50, 101), 0.0f);
  EXPECT_NEAR(up.at<float>(50, 0), 1.0f, 1e-6);
  EXPECT_NEAR(up.at<float>(50, 199), -1.0f, 1e-6);
}

TEST(Sam2Encoder, RunsTheContractWithKnownOutputs) {
  NEED_TESTDATA();
  Sam2OnnxEncoder enc(kEncoder);
  const Sam2Embedding emb = enc.Encode(Uniform({200, 100}));
  EXPECT_EQ(emb.image_size, cv::Size(200, 100));
  EXPECT_EQ(emb.resized_size, cv::Size(1024, 512));
  ASSERT_EQ(emb.image_embed.shape, (std::vector<int64_t>{1, 3, 64, 64}));
  ASSERT_EQ(emb.high_res_feats_0.shape, (std::vector<int64_t>{1, 3, 256, 256}));
  ASSERT_EQ(emb.high_res_feats_1.shape, (std::vector<int64_t>{1, 3, 128, 128}));
  // image_embed = 16x16 average of the input: valid rows 0..31, padding rows 32..63.
  const float r = (1.0f - 0.485f) / 0.229f;
  EXPECT_NEAR(emb.image_embed.f[10 * 64 + 10], r, 1e-4);
  EXPECT_NEAR(emb.image_embed.f[31 * 64 + 63], r, 1e-4);
  EXPECT_NEAR(emb.image_embed.f[32 * 64 + 0], 0.0f, 1e-6);
  EXPECT_THROW(enc.Encode(cv::Mat()), Error);
}

TEST(Sam2Decoder, DiscAroundThePromptOnANonSquareImage) {
  NEED_TESTDATA();
  Sam2OnnxEncoder enc(kEncoder);
  Sam2OnnxDecoder dec(kDecoder);
  const cv::Size size(200, 100);
  const Sam2Embedding emb = enc.Encode(Uniform(size));
  // SAM continuous coordinates: pixel (50, 30) has its centre at (50.5, 30.5).
  const std::vector<cv::Point2f> pts = {{50.5f, 30.5f}, {150.5f, 80.5f}};
  const Sam2DecodedMasks d = dec.Decode(emb, size, pts);
  ASSERT_EQ(d.masks_per_point, 3);
  ASSERT_EQ(d.logits.size(), 6u);
  ASSERT_EQ(d.iou_predictions.size(), 6u);
  const float ious[3] = {0.95f, 0.9f, 0.5f};
  const double scale = 5.12;  // 1024 / 200 = 512 / 100
  for (size_t p = 0; p < pts.size(); ++p) {
    const cv::Point2d c(pts[p].x - 0.5, pts[p].y - 0.5);  // pixel-centre frame
    for (int k = 0; k < 3; ++k) {
      const cv::Mat& l = d.logits[p * 3 + k];
      ASSERT_EQ(l.size(), size);
      ASSERT_EQ(l.type(), CV_32F);
      EXPECT_FLOAT_EQ(d.iou_predictions[p * 3 + k], ious[k]);
      if (k == 2) {
        double mx = 0;
        cv::minMaxLoc(l, nullptr, &mx);
        EXPECT_LT(mx, 0.0);
        continue;
      }
      const double r = kRadius1024[k] / scale;  // 12.5 px, 6.25 px
      // The apex: 4 * R at the prompt, less the bilinear rounding of the cone's tip.
      EXPECT_NEAR(l.at<float>(static_cast<int>(c.y), static_cast<int>(c.x)), 4 * kRadius1024[k],
                  20.0);
      int wrong = 0;
      for (int y = 0; y < size.height; ++y) {
        for (int x = 0; x < size.width; ++x) {
          const double dist = std::hypot(x - c.x, y - c.y);
          const float v = l.at<float>(y, x);
          if (dist < r - 1.0 && v <= 0) ++wrong;
          if (dist > r + 1.0 && v > 0) ++wrong;
        }
      }
      EXPECT_EQ(wrong, 0) << "point " << p << " mask " << k;
      // Isotropic on the non-square image: as far in y as in x.
      EXPECT_GT(l.at<float>(static_cast<int>(c.y), static_cast<int>(c.x + r - 1.5)), 0.0f);
      EXPECT_GT(l.at<float>(static_cast<int>(c.y - r + 1.5), static_cast<int>(c.x)), 0.0f);
      EXPECT_LT(l.at<float>(static_cast<int>(c.y - r - 1.5), static_cast<int>(c.x)), 0.0f);
    }
  }
  EXPECT_TRUE(dec.Decode(emb, size, {}).logits.empty());
}

TEST(Sam2Decoder, RejectsASizeMismatch) {
  NEED_TESTDATA();
  Sam2OnnxEncoder enc(kEncoder);
  Sam2OnnxDecoder dec(kDecoder);
  const Sam2Embedding emb = enc.Encode(Uniform({200, 100}));
  const std::vector<cv::Point2f> pts = {{10.f, 10.f}};
  EXPECT_THROW(dec.Decode(emb, {100, 200}, pts), Error);
}

TEST(Sam2Contract, WrongInputNameOrSizeIsAClearError) {
  NEED_TESTDATA();
  try {
    Sam2OnnxDecoder dec(kData / "sam2_bad" / "decoder_wrong_name.onnx");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_TRUE(Contains(m, "decoder_wrong_name.onnx")) << m;
    EXPECT_TRUE(Contains(m, "point_coords")) << m;
    EXPECT_TRUE(Contains(m, "SAM2 prompt decoder")) << m;
  }
  try {
    Sam2OnnxEncoder enc(kData / "sam2_bad" / "encoder_512.onnx");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_TRUE(Contains(m, "encoder_512.onnx")) << m;
    EXPECT_TRUE(Contains(m, "1024")) << m;
  }
  // Encoder and decoder swapped.
  EXPECT_THROW(Sam2OnnxEncoder{kDecoder}, Error);
  EXPECT_THROW(Sam2OnnxDecoder{kEncoder}, Error);
  EXPECT_THROW(Sam2OnnxEncoder{kData / "sam2" / "missing.onnx"}, Error);
}
