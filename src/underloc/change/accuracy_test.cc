#include "underloc/change/accuracy.h"

#include <gtest/gtest.h>

#include "underloc/core/error.h"

namespace underloc::change {
namespace {

TEST(Accuracy, CountsByHand) {
  // predicted: 1 1 0 0 1      truth: 1 0 1 0 1      region: all but the last pixel
  const cv::Mat p = (cv::Mat_<uchar>(1, 5) << 255, 255, 0, 0, 255);
  const cv::Mat t = (cv::Mat_<uchar>(1, 5) << 255, 0, 255, 0, 255);
  const cv::Mat r = (cv::Mat_<uchar>(1, 5) << 1, 1, 1, 1, 0);
  const DetectionScores s = ScoreChangeDetection(p, t, r);
  EXPECT_EQ(s.tp, 1);
  EXPECT_EQ(s.fp, 1);
  EXPECT_EQ(s.fn, 1);
  EXPECT_EQ(s.tn, 1);
  EXPECT_DOUBLE_EQ(s.precision, 0.5);
  EXPECT_DOUBLE_EQ(s.recall, 0.5);
  EXPECT_DOUBLE_EQ(s.f1, 0.5);
  EXPECT_DOUBLE_EQ(s.iou, 1.0 / 3.0);
  const DetectionScores all = ScoreChangeDetection(p, t);  // no region: the last pixel is a TP
  EXPECT_DOUBLE_EQ(all.precision, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(all.recall, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(all.iou, 0.5);
}

TEST(Accuracy, EmptySetsAreDefined) {
  const cv::Mat z = cv::Mat::zeros(2, 2, CV_8U), one = (cv::Mat_<uchar>(2, 2) << 0, 1, 0, 0);
  const DetectionScores none = ScoreChangeDetection(z, z);
  EXPECT_DOUBLE_EQ(none.precision, 1.0);
  EXPECT_DOUBLE_EQ(none.recall, 1.0);
  EXPECT_DOUBLE_EQ(none.f1, 1.0);
  EXPECT_DOUBLE_EQ(none.iou, 1.0);
  EXPECT_TRUE(none.no_prediction && none.no_truth);
  const DetectionScores missed = ScoreChangeDetection(z, one);
  EXPECT_DOUBLE_EQ(missed.precision, 0.0);
  EXPECT_DOUBLE_EQ(missed.recall, 0.0);
  EXPECT_DOUBLE_EQ(missed.f1, 0.0);
  EXPECT_DOUBLE_EQ(missed.iou, 0.0);
  const DetectionScores false_alarm = ScoreChangeDetection(one, z);
  EXPECT_DOUBLE_EQ(false_alarm.precision, 0.0);
  EXPECT_DOUBLE_EQ(false_alarm.recall, 0.0);
  EXPECT_TRUE(false_alarm.no_truth);
}

TEST(Accuracy, PoolingAddsCounts) {
  DetectionScores a;
  a.tp = 3;
  a.fp = 1;
  a.Recompute();
  DetectionScores b;
  b.fn = 2;
  b.tp = 1;
  b.Recompute();
  a.Add(b);
  EXPECT_EQ(a.tp, 4);
  EXPECT_DOUBLE_EQ(a.precision, 0.8);
  EXPECT_DOUBLE_EQ(a.recall, 4.0 / 6.0);
  EXPECT_EQ(DetectionScoresToJson(a)["tp"], 4);
}

TEST(Accuracy, BadInputThrows) {
  EXPECT_THROW(ScoreChangeDetection(cv::Mat::zeros(2, 2, CV_8U), cv::Mat::zeros(2, 3, CV_8U)),
               Error);
  EXPECT_THROW(ScoreChangeDetection(cv::Mat::zeros(2, 2, CV_16U), cv::Mat::zeros(2, 2, CV_16U)),
               Error);
  EXPECT_THROW(ScoreChangeDetection(cv::Mat::zeros(2, 2, CV_8U), cv::Mat::zeros(2, 2, CV_8U),
                                    cv::Mat::zeros(3, 3, CV_8U)),
               Error);
}

TEST(Accuracy, ScoresEveryMethodOfAComparison) {
  cv::Mat img(40, 50, CV_8UC3, cv::Scalar(90, 120, 150));
  cv::Mat mq = cv::Mat::zeros(img.size(), CV_8U), md = mq.clone();
  mq(cv::Rect(10, 10, 10, 10)).setTo(255);
  md(cv::Rect(10, 10, 20, 10)).setTo(255);  // 100 px of new structure at x 20..29
  MaskPair m{MasksFromBinary(mq, "q"), MasksFromBinary(md, "d")};
  const ChangeResult r = CompareRegisteredPair(img, img, cv::Matx33d::eye(), m, ChangeOptions{});
  cv::Mat truth = cv::Mat::zeros(img.size(), CV_8U);
  truth(cv::Rect(20, 10, 10, 5)).setTo(255);  // the truth: only half of it changed
  const auto s = ScoreChangeMethods(r, truth);
  ASSERT_EQ(s.size(), 4u);
  EXPECT_EQ(s[0].method, "default");  // identical images: nothing detected
  EXPECT_TRUE(s[0].scores.no_prediction);
  EXPECT_EQ(s[1].method, "mask_xor");
  EXPECT_DOUBLE_EQ(s[1].scores.precision, 0.5);
  EXPECT_DOUBLE_EQ(s[1].scores.recall, 1.0);
  EXPECT_EQ(s[2].method, "ssim");  // identical images: nothing flagged
  EXPECT_TRUE(s[2].scores.no_prediction);
  EXPECT_EQ(s[3].method, "photometric");
  EXPECT_THROW(ScoreChangeMethods(r, cv::Mat::zeros(3, 3, CV_8U)), Error);
}

}  // namespace
}  // namespace underloc::change
