#include "underloc/change/classical.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "underloc/core/error.h"

namespace underloc::change {
namespace {

// Sandy background with pixel noise, plus dark/coloured blobs whose union is returned in *truth.
cv::Mat SyntheticSeafloor(cv::Mat* truth, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0.0f, 6.0f);
  cv::Mat img(240, 320, CV_8UC3);
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3f sand(120, 170, 190);  // BGR
      cv::Vec3b& p = img.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) p[c] = cv::saturate_cast<uchar>(sand[c] + noise(rng));
    }
  }
  *truth = cv::Mat::zeros(img.size(), CV_8U);
  cv::circle(*truth, {80, 70}, 30, 255, cv::FILLED);
  cv::circle(*truth, {230, 160}, 40, 255, cv::FILLED);
  cv::rectangle(*truth, cv::Rect(40, 170, 60, 40), 255, cv::FILLED);
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      if (!truth->at<uchar>(y, x)) continue;
      const cv::Vec3f coral(90, 60, 160);
      cv::Vec3b& p = img.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) p[c] = cv::saturate_cast<uchar>(coral[c] + 2.0f * noise(rng));
    }
  }
  return img;
}

double Iou(const cv::Mat& a, const cv::Mat& b) {
  const double i = cv::countNonZero(a & b), u = cv::countNonZero(a | b);
  return u == 0 ? 1.0 : i / u;
}

TEST(Classical, FindsBlobsOnSand) {
  cv::Mat truth;
  const cv::Mat img = SyntheticSeafloor(&truth, 7);
  const ImageMasks m = SegmentClassical(img, ClassicalOptions{});
  ASSERT_EQ(m.merged.size(), img.size());
  EXPECT_GT(Iou(m.merged, truth), 0.85);
  EXPECT_EQ(CountInstances(m.instances), 3);
  ASSERT_TRUE(m.HasLabels());
  EXPECT_EQ(cv::countNonZero(m.labels == 1), cv::countNonZero(m.merged));
  EXPECT_EQ(m.source, "classical:slic");
}

TEST(Classical, IlluminationFlatteningKeepsBlobs) {
  // A strong left-to-right brightness ramp on top of the scene.
  cv::Mat truth;
  cv::Mat img = SyntheticSeafloor(&truth, 5);
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const double g = 0.6 + 0.8 * x / img.cols;
      cv::Vec3b& p = img.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) p[c] = cv::saturate_cast<uchar>(p[c] * g);
    }
  }
  ClassicalOptions o;
  o.flatten_sigma_frac = 0.15;
  EXPECT_GT(Iou(SegmentClassical(img, o).merged, truth), 0.7);
}

TEST(Classical, UniformSandGivesNoStructure) {
  cv::Mat truth;
  cv::Mat img = SyntheticSeafloor(&truth, 3);
  cv::Mat sand(img.size(), CV_8UC3, cv::Scalar(120, 170, 190));
  const ImageMasks m = SegmentClassical(sand, ClassicalOptions{});
  EXPECT_EQ(cv::countNonZero(m.merged), 0);
}

TEST(Classical, DeterministicAndChecksInput) {
  cv::Mat truth;
  const cv::Mat img = SyntheticSeafloor(&truth, 11);
  const ImageMasks a = SegmentClassical(img, ClassicalOptions{});
  const ImageMasks b = SegmentClassical(img, ClassicalOptions{});
  EXPECT_EQ(cv::countNonZero(a.merged != b.merged), 0);
  EXPECT_THROW(SegmentClassical(cv::Mat(10, 10, CV_8U), ClassicalOptions{}), Error);
  ClassicalOptions bad;
  bad.region_size_px = 2;
  EXPECT_THROW(bad.Check(), OptionError);
  bad = ClassicalOptions{};
  bad.flatten_sigma_frac = 2.0;
  EXPECT_THROW(bad.Check(), OptionError);
}

}  // namespace
}  // namespace underloc::change
