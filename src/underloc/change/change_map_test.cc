#include "underloc/change/change_map.h"

#include <gtest/gtest.h>

#include "underloc/core/error.h"

namespace underloc::change {
namespace {

ChangeResult TranslatedResult(const cv::Mat& query, const cv::Mat& db) {
  cv::Mat mq = cv::Mat::zeros(query.size(), CV_8U), md = cv::Mat::zeros(db.size(), CV_8U);
  mq(cv::Rect(10, 10, 10, 10)).setTo(255);  // -> (15, 10) in the db
  md(cv::Rect(20, 10, 10, 10)).setTo(255);
  MaskPair m{MasksFromBinary(mq, "q"), MasksFromBinary(md, "d")};
  return CompareRegisteredPair(query, db, cv::Matx33d(1, 0, 5, 0, 1, 0, 0, 0, 1), m,
                               ChangeOptions{});
}

TEST(ChangeMap, Fig4ColoursAndDimming) {
  const cv::Mat query(40, 50, CV_8UC3, cv::Scalar(100, 100, 100)), db = query.clone();
  const ChangeResult r = TranslatedResult(query, db);
  ChangeMapOptions o;
  o.alpha = 1.0;
  o.outline_px = 0;
  o.outside_dim = 0.5;
  const cv::Mat map = RenderChangeMap(db, r, o);
  EXPECT_EQ(map.at<cv::Vec3b>(12, 17), kQueryOnlyBgr);             // query only: x 15..19
  EXPECT_EQ(map.at<cv::Vec3b>(12, 22), kIntersectionBgr);          // both: x 20..24
  EXPECT_EQ(map.at<cv::Vec3b>(12, 27), kDbOnlyBgr);                // db only: x 25..29
  EXPECT_EQ(map.at<cv::Vec3b>(30, 30), cv::Vec3b(100, 100, 100));  // inside overlap, no mask
  EXPECT_EQ(map.at<cv::Vec3b>(30, 2), cv::Vec3b(50, 50, 50));      // x < 5: outside, dimmed
  o.outline_px = 1;
  const cv::Mat outlined = RenderChangeMap(db, r, o);
  EXPECT_NE(outlined.at<cv::Vec3b>(30, 4), map.at<cv::Vec3b>(30, 4));  // frame edge at x = 4.5
  o.alpha = 2.0;
  EXPECT_THROW(RenderChangeMap(db, r, o), OptionError);
}

TEST(ChangeMap, WarpOverlayBlendsAndDrawsKeypoints) {
  cv::Mat query(40, 50, CV_8UC3, cv::Scalar(200, 200, 200)), db(40, 50, CV_8UC3, cv::Scalar(0));
  const ChangeResult r = TranslatedResult(query, db);
  ChangeMapOptions o;
  o.outline_px = 0;
  const cv::Mat plain = RenderWarpOverlay(db, r, {}, o);
  EXPECT_EQ(plain.at<cv::Vec3b>(20, 30), cv::Vec3b(100, 100, 100));
  EXPECT_EQ(plain.at<cv::Vec3b>(20, 2), cv::Vec3b(0, 0, 0));
  const cv::Mat kp = RenderWarpOverlay(db, r, {{{20, 20}, {30, 25}}}, o);
  EXPECT_GT(cv::norm(kp, plain, cv::NORM_L1), 0.0);
  EXPECT_THROW(RenderWarpOverlay(cv::Mat(10, 10, CV_8UC3), r, {}, o), Error);
}

TEST(ChangeMap, RenderLabelsUsesTableColours) {
  ClassTable t;
  t.classes = {{0, "sand", {1, 2, 3}}, {4, "coral", {9, 8, 7}}};
  cv::Mat l = (cv::Mat_<uint16_t>(1, 3) << 0, 4, 5);
  const cv::Mat c = RenderLabels(l, t);
  EXPECT_EQ(c.at<cv::Vec3b>(0, 0), cv::Vec3b(1, 2, 3));
  EXPECT_EQ(c.at<cv::Vec3b>(0, 1), cv::Vec3b(9, 8, 7));
  EXPECT_EQ(c.at<cv::Vec3b>(0, 2), cv::Vec3b(0, 0, 0));
}

}  // namespace
}  // namespace underloc::change
