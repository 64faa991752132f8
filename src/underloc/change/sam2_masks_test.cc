// SAM2's ONNX models (onnx/sam2.h) through the change stage: the automatic mask generator loop
// and the "sam2" mask source, on the small models of onnx/testdata_gen/make_sam2_models.py.
#include "underloc/change/sam2_masks.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <numbers>

#include "underloc/change/amg.h"
#include "underloc/change/mask_source.h"
#include "underloc/core/error.h"

namespace underloc::change {
namespace {
namespace fs = std::filesystem;

const fs::path kData = UNDERLOC_ONNX_TESTDATA;
const fs::path kEncoder = kData / "sam2" / "sam2_fake_encoder.onnx";
const fs::path kDecoder = kData / "sam2" / "sam2_fake_decoder.onnx";
#define NEED_TESTDATA()                                 \
  if (!fs::exists(kEncoder) || !fs::exists(kDecoder))   \
  GTEST_SKIP() << "SAM2 test models missing (" << kData \
               << "): install python3-onnx (apt install python3-onnx) and rebuild"

// 200x100 image (non-square): resized to 1024x512, scale 5.12 on both axes. The fake decoder's
// mask k is a disc of radius 64 / 5.12 = 12.5 px (k = 0) or 6.25 px (k = 1) around the prompt,
// predicted IoU 0.95, 0.9 and 0.5 (mask 2, never positive).
cv::Mat Uniform(cv::Size s) { return cv::Mat(s, CV_8UC3, cv::Scalar(0, 128, 255)); }

TEST(Sam2Glue, DecodesThroughTheChangeInterfaces) {
  NEED_TESTDATA();
  const Sam2Models m = LoadSam2(kEncoder, kDecoder);
  const cv::Size size(200, 100);
  const auto emb = m.encoder->Encode(Uniform(size));
  ASSERT_NE(dynamic_cast<const Sam2ImageEmbedding*>(emb.get()), nullptr);
  const std::vector<cv::Point2f> pts = {{50.5f, 30.5f}};
  const DecodedMasks d = m.decoder->Decode(*emb, size, pts);
  EXPECT_EQ(d.masks_per_point, 3);
  ASSERT_EQ(d.logits.size(), 3u);
  ASSERT_EQ(d.iou_predictions.size(), 3u);
  EXPECT_FLOAT_EQ(d.iou_predictions[0], 0.95f);
  EXPECT_EQ(d.logits[0].size(), size);
  EXPECT_GT(d.logits[0].at<float>(30, 50), 0.0f);
  EXPECT_TRUE(m.decoder->Decode(*emb, size, {}).logits.empty());
}

TEST(Sam2Glue, RejectsForeignEmbeddingsSizeMismatchAndMissingFiles) {
  NEED_TESTDATA();
  const Sam2Models m = LoadSam2(kEncoder, kDecoder);
  const auto emb = m.encoder->Encode(Uniform({200, 100}));
  const std::vector<cv::Point2f> pts = {{10.f, 10.f}};
  EXPECT_THROW(m.decoder->Decode(*emb, {100, 200}, pts), Error);
  ImageEmbedding other;
  EXPECT_THROW(m.decoder->Decode(other, {200, 100}, pts), Error);
  EXPECT_THROW(LoadSam2(kDecoder, kEncoder), Error);  // swapped
  EXPECT_THROW(LoadSam2(kData / "sam2" / "missing.onnx", kDecoder), Error);
}

TEST(Sam2Amg, GenerateMasksThroughTheOnnxModels) {
  NEED_TESTDATA();
  const Sam2Models m = LoadSam2(kEncoder, kDecoder);
  AmgOptions o;
  o.points_per_side = 2;  // prompts (50, 25), (150, 25), (50, 75), (150, 75)
  o.points_per_batch = 3;
  const cv::Size size(200, 100);
  const AmgResult r = GenerateMasks(*m.encoder, *m.decoder, Uniform(size), o);
  EXPECT_EQ(r.stats.prompts, 4);
  EXPECT_EQ(r.stats.decoder_calls, 2);
  EXPECT_EQ(r.stats.candidates, 12);
  EXPECT_EQ(r.stats.removed_pred_iou, 4);  // mask 2 (IoU 0.5)
  EXPECT_EQ(r.stats.removed_stability, 0);
  EXPECT_EQ(r.stats.removed_nms, 0);  // concentric discs: box IoU 0.25
  ASSERT_EQ(r.stats.kept, 8);
  ASSERT_EQ(r.instances.size(), 8u);
  for (const auto& inst : r.instances) {
    const cv::Point px(static_cast<int>(inst.point.x), static_cast<int>(inst.point.y));
    EXPECT_EQ(inst.mask.at<uint8_t>(px), 255) << inst.point;
    const double radius = inst.predicted_iou > 0.92f ? 12.5 : 6.25;
    const double area = std::numbers::pi * radius * radius;
    EXPECT_NEAR(static_cast<double>(inst.area_px), area, 0.1 * area) << inst.point;
    // Box centred on the prompt, as wide as high (no aspect distortion).
    EXPECT_NEAR(inst.box.x + inst.box.width / 2.0, inst.point.x - 0.5, 1.0);
    EXPECT_NEAR(inst.box.y + inst.box.height / 2.0, inst.point.y - 0.5, 1.0);
    EXPECT_NEAR(inst.box.width, inst.box.height, 1.0);
  }
}

TEST(Sam2Amg, Sam2MaskSourceMergesInstances) {
  NEED_TESTDATA();
  const Sam2Models m = LoadSam2(kEncoder, kDecoder);
  MaskSourceOptions o;
  o.name = "sam2";
  o.amg.points_per_side = 2;
  o.sam2_encoder = m.encoder;
  o.sam2_decoder = m.decoder;
  auto src = MaskSource::Create(o);
  EXPECT_EQ(src->Name(), "sam2:amg");
  const ImageMasks masks = src->Masks(Uniform({200, 100}), "frame.png");
  ASSERT_EQ(masks.size(), cv::Size(200, 100));
  const double area = 4 * std::numbers::pi * 12.5 * 12.5;  // union: the four larger discs
  EXPECT_NEAR(cv::countNonZero(masks.merged), area, 0.1 * area);
  ASSERT_TRUE(masks.HasInstances());
  double mx = 0;
  cv::minMaxLoc(masks.instances, nullptr, &mx);
  EXPECT_EQ(mx, 8.0);
  EXPECT_EQ(masks.instance_scores.size(), 8u);
  EXPECT_EQ(masks.merged.at<uint8_t>(25, 50), 255);
  EXPECT_EQ(masks.merged.at<uint8_t>(50, 100), 0);
}

}  // namespace
}  // namespace underloc::change
