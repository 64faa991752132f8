#include "underloc/change/amg.h"

#include <gtest/gtest.h>

#include <functional>

#include "underloc/change/mask_source.h"
#include "underloc/core/error.h"

namespace underloc::change {
namespace {

struct FakeEmbedding : ImageEmbedding {
  int tag = 42;
};

class FakeEncoder : public ImageEncoder {
 public:
  int calls = 0;
  std::shared_ptr<const ImageEmbedding> Encode(const cv::Mat&) override {
    ++calls;
    return std::make_shared<FakeEmbedding>();
  }
};

// For each point, returns masks_per_point logit maps made by `make(point, k, &iou)`.
class FakeDecoder : public PromptDecoder {
 public:
  using MakeFn = std::function<cv::Mat(const cv::Point2f&, int, float*)>;
  FakeDecoder(int masks_per_point, MakeFn make) : mpp_(masks_per_point), make_(std::move(make)) {}
  std::vector<int> batch_sizes;
  DecodedMasks Decode(const ImageEmbedding& embedding, cv::Size,
                      std::span<const cv::Point2f> points) override {
    EXPECT_EQ(dynamic_cast<const FakeEmbedding&>(embedding).tag, 42);
    batch_sizes.push_back(static_cast<int>(points.size()));
    DecodedMasks out;
    out.masks_per_point = mpp_;
    for (const auto& p : points) {
      for (int k = 0; k < mpp_; ++k) {
        float iou = 0.0f;
        out.logits.push_back(make_(p, k, &iou));
        out.iou_predictions.push_back(iou);
      }
    }
    return out;
  }

 private:
  int mpp_;
  MakeFn make_;
};

const cv::Size kSize(40, 30);

cv::Mat Logits(const cv::Rect& r, float inside, float outside = -10.0f) {
  cv::Mat m(kSize, CV_32F, cv::Scalar(outside));
  m(r & cv::Rect(0, 0, kSize.width, kSize.height)).setTo(inside);
  return m;
}

cv::Rect Around(const cv::Point2f& p, int half) {
  return cv::Rect(static_cast<int>(p.x) - half, static_cast<int>(p.y) - half, 2 * half, 2 * half);
}

TEST(Amg, DefaultsAreSam2s) {
  const AmgOptions o;
  EXPECT_EQ(o.points_per_side, 32);
  EXPECT_EQ(o.points_per_batch, 64);
  EXPECT_DOUBLE_EQ(o.pred_iou_thresh, 0.8);
  EXPECT_DOUBLE_EQ(o.stability_score_thresh, 0.95);
  EXPECT_DOUBLE_EQ(o.stability_score_offset, 1.0);
  EXPECT_DOUBLE_EQ(o.mask_threshold, 0.0);
  EXPECT_DOUBLE_EQ(o.box_nms_thresh, 0.7);
  EXPECT_EQ(o.crop_n_layers, 0);
  EXPECT_EQ(o.min_mask_region_area, 0);
  EXPECT_NO_THROW(o.Check());
  AmgOptions bad = o;
  bad.crop_n_layers = 1;
  EXPECT_THROW(bad.Check(), OptionError);
  bad = o;
  bad.box_nms_thresh = 0.0;
  EXPECT_THROW(bad.Check(), OptionError);
  bad = o;
  bad.points_per_batch = 0;
  EXPECT_THROW(bad.Check(), OptionError);
}

TEST(Amg, PointGridIsSam2s) {
  const auto g = AmgPointGrid(2, kSize);
  ASSERT_EQ(g.size(), 4u);
  EXPECT_EQ(g[0], cv::Point2f(10.0f, 7.5f));
  EXPECT_EQ(g[1], cv::Point2f(30.0f, 7.5f));
  EXPECT_EQ(g[2], cv::Point2f(10.0f, 22.5f));
  EXPECT_EQ(g[3], cv::Point2f(30.0f, 22.5f));
  EXPECT_EQ(AmgPointGrid(32, {640, 480}).size(), 1024u);
}

TEST(Amg, StabilityScoreByHand) {
  // Core of 4x4 = 16 px at logit 5, a ring to 6x6 (20 more px) at 0.5: |>1| = 16, |>-1| = 36.
  cv::Mat m(kSize, CV_32F, cv::Scalar(-5.0f));
  m(cv::Rect(10, 10, 6, 6)).setTo(0.5f);
  m(cv::Rect(11, 11, 4, 4)).setTo(5.0f);
  EXPECT_FLOAT_EQ(StabilityScore(m, 0.0, 1.0), 16.0f / 36.0f);
  EXPECT_FLOAT_EQ(StabilityScore(m, 0.0, 0.25), 1.0f);
  EXPECT_FLOAT_EQ(StabilityScore(cv::Mat(kSize, CV_32F, cv::Scalar(-5.0f)), 0.0, 1.0), 0.0f);
}

TEST(Amg, MaskBoxAndBoxIouFollowSam2) {
  cv::Mat m = cv::Mat::zeros(kSize, CV_8U);
  m.at<uchar>(2, 3) = 255;
  EXPECT_EQ(MaskBox(m), cv::Rect2i(3, 2, 0, 0));
  m.at<uchar>(5, 9) = 255;
  EXPECT_EQ(MaskBox(m), cv::Rect2i(3, 2, 6, 3));
  EXPECT_EQ(MaskBox(cv::Mat::zeros(kSize, CV_8U)), cv::Rect2i(0, 0, 0, 0));
  EXPECT_DOUBLE_EQ(BoxIou({0, 0, 10, 10}, {0, 0, 10, 7}), 0.7);
  EXPECT_DOUBLE_EQ(BoxIou({0, 0, 10, 10}, {5, 0, 10, 10}), 50.0 / 150.0);
  EXPECT_DOUBLE_EQ(BoxIou({0, 0, 0, 0}, {0, 0, 0, 0}), 0.0);
}

TEST(Amg, BoxNmsSuppressesAboveThresholdOnly) {
  const std::vector<cv::Rect2i> boxes = {
      {0, 0, 10, 7}, {0, 0, 10, 10}, {0, 0, 10, 8}, {20, 20, 5, 5}};
  const std::vector<float> scores = {0.5f, 0.9f, 0.6f, 0.1f};
  // Box 1 first (0.9); box 2 has IoU 0.8 with it -> gone; box 0 has IoU exactly 0.7 -> kept.
  EXPECT_EQ(BoxNms(boxes, scores, 0.7), (std::vector<int>{1, 0, 3}));
  EXPECT_EQ(BoxNms(boxes, scores, 0.9), (std::vector<int>{1, 2, 0, 3}));
}

TEST(Amg, FiltersByPredictedIouAndStabilityInBatches) {
  // Per point: k=0 a crisp 6x6 box (IoU 0.9, kept), k=1 the same with IoU exactly 0.8 (gone:
  // strict), k=2 a soft mask (logit 0.5 everywhere inside: stability 0, gone).
  FakeDecoder dec(3, [](const cv::Point2f& p, int k, float* iou) {
    *iou = k == 0 ? 0.9f : (k == 1 ? 0.8f : 0.95f);
    return Logits(Around(p, 3), k == 2 ? 0.5f : 10.0f);
  });
  FakeEncoder enc;
  AmgOptions o;
  o.points_per_side = 4;  // 16 points: spacing 10 x 7.5 px, boxes 6x6 do not overlap
  o.points_per_batch = 5;
  const AmgResult r = GenerateMasks(enc, dec, cv::Mat(kSize, CV_8UC3, cv::Scalar(0)), o);
  EXPECT_EQ(enc.calls, 1);
  EXPECT_EQ(dec.batch_sizes, (std::vector<int>{5, 5, 5, 1}));
  EXPECT_EQ(r.stats.prompts, 16);
  EXPECT_EQ(r.stats.decoder_calls, 4);
  EXPECT_EQ(r.stats.candidates, 48);
  EXPECT_EQ(r.stats.removed_pred_iou, 16);
  EXPECT_EQ(r.stats.removed_stability, 16);
  EXPECT_EQ(r.stats.removed_nms, 0);
  EXPECT_EQ(r.stats.kept, 16);
  ASSERT_EQ(r.instances.size(), 16u);
  for (const auto& inst : r.instances) {
    EXPECT_EQ(inst.area_px, 36);
    EXPECT_FLOAT_EQ(inst.stability, 1.0f);
    EXPECT_EQ(inst.box.width, 5);  // SAM2 box: max - min column
  }
  const ImageMasks m = AmgToImageMasks(r, kSize);
  EXPECT_EQ(cv::countNonZero(m.merged), 16 * 36);
  EXPECT_EQ(CountInstances(m.instances), 16);
  EXPECT_EQ(m.instance_scores.size(), 16u);
}

TEST(Amg, NmsKeepsTheBestOfOverlappingMasks) {
  // Every point returns the same 20x20 square with IoU rising with x + y: one survives, the one
  // from the last grid point (highest score).
  FakeDecoder dec(1, [](const cv::Point2f& p, int, float* iou) {
    *iou = 0.81f + 0.001f * (p.x + p.y);
    return Logits(cv::Rect(5, 5, 20, 20), 10.0f);
  });
  FakeEncoder enc;
  AmgOptions o;
  o.points_per_side = 4;
  const AmgResult r = GenerateMasks(enc, dec, cv::Mat(kSize, CV_8UC3, cv::Scalar(0)), o);
  EXPECT_EQ(r.stats.removed_nms, 15);
  ASSERT_EQ(r.instances.size(), 1u);
  EXPECT_EQ(r.instances[0].point, cv::Point2f(35.0f, 26.25f));
}

TEST(Amg, NestedMasksBothSurviveWhenBoxesDiffer) {
  // Two masks per point only at the first point: a big box and a small box inside it (box IoU
  // 0.25 < 0.7): both kept, ordered by IoU, and the small one painted over the big one.
  FakeDecoder dec(2, [](const cv::Point2f& p, int k, float* iou) {
    if (p != cv::Point2f(10.0f, 7.5f)) {
      *iou = 0.1f;
      return Logits(cv::Rect(0, 0, 1, 1), 10.0f);
    }
    *iou = k == 0 ? 0.85f : 0.9f;
    return Logits(k == 0 ? cv::Rect(0, 0, 21, 21) : cv::Rect(5, 5, 11, 11), 10.0f);
  });
  FakeEncoder enc;
  AmgOptions o;
  o.points_per_side = 2;
  const AmgResult r = GenerateMasks(enc, dec, cv::Mat(kSize, CV_8UC3, cv::Scalar(0)), o);
  ASSERT_EQ(r.instances.size(), 2u);
  EXPECT_FLOAT_EQ(r.instances[0].predicted_iou, 0.9f);
  EXPECT_EQ(r.instances[0].area_px, 121);
  const ImageMasks m = AmgToImageMasks(r, kSize);
  EXPECT_EQ(m.instances.at<uint16_t>(10, 10), 1);  // small (id 1) on top
  EXPECT_EQ(m.instances.at<uint16_t>(1, 1), 2);
  EXPECT_EQ(cv::countNonZero(m.merged), 441);
}

TEST(Amg, MinRegionAreaRemovesIslandsAndHoles) {
  cv::Mat m = cv::Mat::zeros(kSize, CV_8U);
  m(cv::Rect(5, 5, 10, 10)).setTo(255);
  m.at<uchar>(8, 8) = 0;                 // 1-px hole
  m(cv::Rect(30, 20, 2, 2)).setTo(255);  // 4-px island
  cv::Mat a = m.clone();
  EXPECT_TRUE(RemoveSmallRegions(a, 5, /*holes=*/true));
  EXPECT_EQ(a.at<uchar>(8, 8), 255);
  EXPECT_TRUE(RemoveSmallRegions(a, 5, /*holes=*/false));
  EXPECT_EQ(cv::countNonZero(a), 100);
  EXPECT_FALSE(RemoveSmallRegions(a, 5, false));
  // All islands small: SAM2 keeps the largest.
  cv::Mat b = cv::Mat::zeros(kSize, CV_8U);
  b(cv::Rect(0, 0, 2, 2)).setTo(255);
  b(cv::Rect(10, 10, 3, 1)).setTo(255);
  EXPECT_TRUE(RemoveSmallRegions(b, 50, false));
  EXPECT_EQ(cv::countNonZero(b), 4);

  // In the loop: the island-bearing mask changes, so the post-NMS prefers the unchanged copy.
  FakeDecoder dec(2, [&](const cv::Point2f& p, int k, float* iou) {
    if (p != cv::Point2f(10.0f, 7.5f)) {
      *iou = 0.1f;
      return Logits(cv::Rect(0, 0, 1, 1), 10.0f);
    }
    *iou = k == 0 ? 0.99f : 0.85f;
    cv::Mat l = Logits(cv::Rect(5, 5, 10, 10), 10.0f);
    if (k == 0) l(cv::Rect(16, 5, 1, 1)).setTo(10.0f);  // island widens the box a little
    return l;
  });
  FakeEncoder enc;
  AmgOptions o;
  o.points_per_side = 2;
  o.box_nms_thresh = 0.95;  // first NMS keeps both (box IoU 81/99)
  o.min_mask_region_area = 5;
  const AmgResult r = GenerateMasks(enc, dec, cv::Mat(kSize, CV_8UC3, cv::Scalar(0)), o);
  EXPECT_EQ(r.stats.removed_nms, 0);
  EXPECT_EQ(r.stats.removed_postprocess_nms, 1);
  ASSERT_EQ(r.instances.size(), 1u);
  EXPECT_FLOAT_EQ(r.instances[0].predicted_iou, 0.85f);  // the unchanged one wins
}

TEST(Amg, DecoderContractViolationsThrow) {
  FakeDecoder dec(1, [](const cv::Point2f&, int, float* iou) {
    *iou = 0.9f;
    return cv::Mat(5, 5, CV_32F, cv::Scalar(1.0f));  // wrong size
  });
  FakeEncoder enc;
  AmgOptions o;
  o.points_per_side = 2;
  EXPECT_THROW(GenerateMasks(enc, dec, cv::Mat(kSize, CV_8UC3, cv::Scalar(0)), o), Error);
}

TEST(Amg, Sam2MaskSourceWrapsTheLoop) {
  auto dec = std::make_shared<FakeDecoder>(1, [](const cv::Point2f& p, int, float* iou) {
    *iou = 0.9f;
    return Logits(Around(p, 2), 10.0f);
  });
  MaskSourceOptions o;
  o.name = "sam2";
  o.amg.points_per_side = 2;
  o.sam2_encoder = std::make_shared<FakeEncoder>();
  o.sam2_decoder = dec;
  auto src = MaskSource::Create(o);
  EXPECT_EQ(src->Name(), "sam2:amg");
  const ImageMasks m = src->Masks(cv::Mat(kSize, CV_8UC3, cv::Scalar(0)), "a.png");
  EXPECT_EQ(CountInstances(m.instances), 4);
  EXPECT_EQ(cv::countNonZero(m.merged), 4 * 16);
}

}  // namespace
}  // namespace underloc::change
