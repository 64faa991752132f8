#include "underloc/change/compare.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"

namespace underloc::change {
namespace {

cv::Mat Mask(cv::Size size, std::initializer_list<cv::Rect> rects) {
  cv::Mat m = cv::Mat::zeros(size, CV_8U);
  for (const auto& r : rects) m(r).setTo(255);
  return m;
}

TEST(Warp, IntegerTranslationMovesAMaskExactly) {
  cv::Mat src = cv::Mat::zeros(30, 40, CV_8U);
  cv::circle(src, {15, 12}, 7, 255, cv::FILLED);
  src.at<uchar>(0, 0) = 255;
  const cv::Matx33d H(1, 0, 3, 0, 1, -2, 0, 0, 1);  // query (x, y) -> db (x + 3, y - 2)
  const cv::Mat dst = WarpNearest(src, H, src.size());
  for (int y = 0; y < dst.rows; ++y) {
    for (int x = 0; x < dst.cols; ++x) {
      const int sx = x - 3, sy = y + 2;
      const uchar expect = (sx >= 0 && sx < 40 && sy >= 0 && sy < 30) ? src.at<uchar>(sy, sx) : 0;
      ASSERT_EQ(dst.at<uchar>(y, x), expect) << x << "," << y;
    }
  }
  const cv::Mat frame = WarpedFrameMask(src.size(), H, src.size());
  EXPECT_EQ(cv::countNonZero(frame), 37 * 28);
  EXPECT_EQ(frame.at<uchar>(0, 2), 0);
  EXPECT_EQ(frame.at<uchar>(0, 3), 255);
  EXPECT_EQ(frame.at<uchar>(27, 39), 255);
  EXPECT_EQ(frame.at<uchar>(28, 39), 0);
}

TEST(Warp, QuarterTurnFollowsThePixelCentreConvention) {
  // (x, y) -> (h - 1 - y, x) is a clockwise quarter turn only when pixel centres are integers.
  cv::Mat src(30, 40, CV_16U);
  cv::randu(src, 0, 1000);
  const cv::Matx33d H(0, -1, 29, 1, 0, 0, 0, 0, 1);
  cv::Mat rot;
  cv::rotate(src, rot, cv::ROTATE_90_CLOCKWISE);
  const cv::Mat dst = WarpNearest(src, H, rot.size());
  EXPECT_EQ(cv::countNonZero(dst != rot), 0);
  EXPECT_EQ(cv::countNonZero(WarpedFrameMask(src.size(), H, rot.size())), 1200);
}

TEST(Warp, Outline) {
  const auto o = WarpedFrameOutline({4, 3}, cv::Matx33d(1, 0, 10, 0, 1, 20, 0, 0, 1));
  ASSERT_EQ(o.size(), 4u);
  EXPECT_EQ(o[0], cv::Point2d(9.5, 19.5));
  EXPECT_EQ(o[2], cv::Point2d(13.5, 22.5));
}

TEST(Iou, GoldenCasesByHand) {
  const cv::Size s(6, 4);
  // A: 2x2 at (0,0) = 4 px; B: 3x2 at (1,0) = 6 px; A&B = 1x2 = 2 px; A|B = 8 px.
  const cv::Mat a = Mask(s, {{0, 0, 2, 2}}), b = Mask(s, {{1, 0, 3, 2}});
  const IouStats st = MaskIou(a, b);
  EXPECT_EQ(st.a_px, 4);
  EXPECT_EQ(st.b_px, 6);
  EXPECT_EQ(st.intersection_px, 2);
  EXPECT_EQ(st.union_px, 8);
  EXPECT_DOUBLE_EQ(st.iou, 0.25);
  EXPECT_FALSE(st.both_empty);
  // Restricted to columns 1..5: A = 2, B = 6, A&B = 2, A|B = 6.
  EXPECT_DOUBLE_EQ(MaskIou(a, b, Mask(s, {{1, 0, 5, 4}})).iou, 2.0 / 6.0);
  // Empty vs empty: 1.0 with the flag; empty vs non-empty: 0.
  const cv::Mat e = cv::Mat::zeros(s, CV_8U);
  const IouStats ee = MaskIou(e, e);
  EXPECT_DOUBLE_EQ(ee.iou, 1.0);
  EXPECT_TRUE(ee.both_empty);
  EXPECT_DOUBLE_EQ(MaskIou(e, a).iou, 0.0);
  EXPECT_FALSE(MaskIou(e, a).both_empty);
  // Masks present but outside the region: empty there.
  EXPECT_TRUE(MaskIou(a, b, Mask(s, {{4, 2, 2, 2}})).both_empty);
}

ClassTable ThreeClasses() {
  ClassTable t;
  t.classes = {{0, "sand", {}}, {1, "coral", {}}, {2, "algae", {}}, {3, "rock", {}}};
  return t;
}

TEST(Classes, TransitionMatrixAndPerClassIouByHand) {
  // db:    0 0 1 1     query: 0 1 1 2      region: all but column 3 of row 1
  //        1 1 2 2            1 2 2 2
  cv::Mat db = (cv::Mat_<uint16_t>(2, 4) << 0, 0, 1, 1, 1, 1, 2, 2);
  cv::Mat q = (cv::Mat_<uint16_t>(2, 4) << 0, 1, 1, 2, 1, 2, 2, 2);
  cv::Mat region = cv::Mat(2, 4, CV_8U, cv::Scalar(255));
  region.at<uchar>(1, 3) = 0;
  const TransitionMatrix t = ClassTransitions(db, q, region, ThreeClasses());
  ASSERT_EQ(t.ids, (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(t.At(0, 0), 1);  // (0,0)
  EXPECT_EQ(t.At(0, 1), 1);  // (1,0)
  EXPECT_EQ(t.At(1, 1), 2);  // (2,0), (0,1)
  EXPECT_EQ(t.At(1, 2), 2);  // (3,0), (1,1)
  EXPECT_EQ(t.At(2, 2), 1);  // (2,1); (3,1) is outside the region
  EXPECT_EQ(t.At(2, 1), 0);
  EXPECT_EQ(t.Total(), 7);
  EXPECT_EQ(t.Unchanged(), 4);
  const auto pc = PerClassIou(db, q, region, ThreeClasses());
  ASSERT_EQ(pc.size(), 4u);
  // sand: q {(0,0)}, db {(0,0),(1,0)} -> 1/2. coral: q {(1,0),(2,0),(0,1)}, db {(2,0),(3,0),(0,1),
  // (1,1)} -> 2/5. algae: q {(3,0),(1,1),(2,1)}, db {(2,1)} -> 1/3. rock: absent -> 1.0, flagged.
  EXPECT_DOUBLE_EQ(pc[0].stats.iou, 0.5);
  EXPECT_DOUBLE_EQ(pc[1].stats.iou, 0.4);
  EXPECT_DOUBLE_EQ(pc[2].stats.iou, 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(pc[3].stats.iou, 1.0);
  EXPECT_TRUE(pc[3].stats.both_empty);
  EXPECT_EQ(pc[1].name, "coral");
  cv::Mat bad = q.clone();
  bad.at<uint16_t>(0, 0) = 9;
  EXPECT_THROW(ClassTransitions(db, bad, region, ThreeClasses()), Error);
}

TEST(Classes, MergeTablesByIdAndRejectConflicts) {
  ClassTable a = ThreeClasses(), b;
  b.classes = {{1, "coral", {}}, {7, "urchin", {}}};
  const ClassTable m = MergeClassTables(a, b);
  ASSERT_EQ(m.classes.size(), 5u);
  EXPECT_EQ(m.classes.back().name, "urchin");
  b.classes[0].name = "sponge";
  EXPECT_THROW(MergeClassTables(a, b), Error);
}

TEST(Ssim, ConstantImagesByHand) {
  const double c1 = std::pow(0.01 * 255, 2);  // 6.5025
  const cv::Mat a(8, 8, CV_8U, cv::Scalar(100)), b(8, 8, CV_8U, cv::Scalar(50));
  const SsimResult r = Ssim(a, b, cv::Mat(), SsimOptions{});
  // Zero variances: SSIM = (2 mu_a mu_b + C1) / (mu_a^2 + mu_b^2 + C1).
  EXPECT_NEAR(r.mean, (2 * 100 * 50 + c1) / (100 * 100 + 50 * 50 + c1), 1e-7);
  EXPECT_EQ(r.pixels, 64);
  EXPECT_NEAR(Ssim(a, a, cv::Mat(), SsimOptions{}).mean, 1.0, 1e-7);
}

TEST(Ssim, TwoValueImageWithUniformWindowByHand) {
  // 2x1 images, a 3x3 uniform window covers both pixels from either: mu_a = 50, mu_b = 25,
  // var_a = 2500, var_b = 625, cov = 1250 (population).
  const cv::Mat a = (cv::Mat_<uchar>(1, 2) << 0, 100), b = (cv::Mat_<uchar>(1, 2) << 0, 50);
  SsimOptions o;
  o.gaussian = false;
  o.window_px = 3;
  const double c1 = std::pow(0.01 * 255, 2), c2 = std::pow(0.03 * 255, 2);
  const double expect =
      ((2 * 50 * 25 + c1) * (2 * 1250 + c2)) / ((2500 + 625 + c1) * (2500 + 625 + c2));
  const SsimResult r = Ssim(a, b, cv::Mat(), o);
  EXPECT_NEAR(r.mean, expect, 1e-6);
  EXPECT_NEAR(r.map.at<float>(0, 0), expect, 1e-6);
  // Anti-correlated: b = 100 - a -> cov = -2500.
  const cv::Mat c = (cv::Mat_<uchar>(1, 2) << 100, 0);
  EXPECT_NEAR(Ssim(a, c, cv::Mat(), o).mean,
              ((2 * 50 * 50 + c1) * (-2 * 2500 + c2)) / ((2 * 2500 + c1) * (2 * 2500 + c2)), 1e-6);
}

TEST(Ssim, RegionExcludesPixelsFromTheStatistics) {
  // Right half differs wildly but is outside the region: SSIM over the left half is 1.
  cv::Mat a(10, 20, CV_8U, cv::Scalar(80)), b = a.clone();
  cv::randu(a(cv::Rect(0, 0, 10, 10)), 0, 255);
  a(cv::Rect(0, 0, 10, 10)).copyTo(b(cv::Rect(0, 0, 10, 10)));
  cv::randu(b(cv::Rect(10, 0, 10, 10)), 0, 255);
  const SsimResult r = Ssim(a, b, Mask({20, 10}, {{0, 0, 10, 10}}), SsimOptions{});
  EXPECT_EQ(r.pixels, 100);
  EXPECT_NEAR(r.mean, 1.0, 1e-6);
  SsimOptions bad;
  bad.window_px = 4;
  EXPECT_THROW(bad.Check(), OptionError);
}

// A textured query image and a database image that is the query shifted by (+6, -4).
struct Pair {
  cv::Mat query, db;
  cv::Matx33d H = cv::Matx33d(1, 0, 6, 0, 1, -4, 0, 0, 1);
};

Pair MakePair() {
  Pair p;
  p.query.create(60, 80, CV_8UC3);
  cv::randu(p.query, 0, 255);
  cv::GaussianBlur(p.query, p.query, {5, 5}, 1.5);
  p.db = WarpNearest(p.query, p.H, p.query.size());
  return p;
}

TEST(Compare, TranslatedPairWithExactMasks) {
  const Pair p = MakePair();
  MaskPair masks;
  masks.query = MasksFromBinary(Mask(p.query.size(), {{10, 10, 20, 20}}), "q");  // 400 px
  // Database: the same square moved by H (at (16, 6)) plus a new 10x10 blob at (50, 30).
  masks.db = MasksFromBinary(Mask(p.db.size(), {{16, 6, 20, 20}, {50, 30, 10, 10}}), "d");
  ChangeOptions o;
  o.scale_m_per_px = 0.01;
  const ChangeResult r = CompareRegisteredPair(p.query, p.db, p.H, masks, o);
  EXPECT_EQ(r.overlap_px, 74 * 56);
  EXPECT_EQ(r.iou.intersection_px, 400);
  EXPECT_EQ(r.iou.union_px, 500);
  EXPECT_DOUBLE_EQ(r.iou.iou, 0.8);
  EXPECT_DOUBLE_EQ(r.overlap_iou.iou, 0.8);
  EXPECT_EQ(r.changed_px, 100);
  ASSERT_TRUE(r.changed_area_m2.has_value());
  EXPECT_NEAR(*r.changed_area_m2, 0.01, 1e-12);
  // The images agree exactly inside the overlap.
  EXPECT_NEAR(r.ssim.mean, 1.0, 1e-6);
  EXPECT_NEAR(r.mean_abs_diff, 0.0, 1e-3);
  EXPECT_EQ(r.ssim_changed_px, 0);
  EXPECT_FALSE(r.has_classes);
}

TEST(Compare, OutsideTheOverlapIsNotChange) {
  const Pair p = MakePair();
  MaskPair masks;
  masks.query = MasksFromBinary(Mask(p.query.size(), {{10, 10, 20, 20}}), "q");
  // A db-only blob in the strip the query never saw (x < 6): counts against the paper IoU only.
  masks.db = MasksFromBinary(Mask(p.db.size(), {{16, 6, 20, 20}, {0, 30, 5, 10}}), "d");
  const ChangeResult r = CompareRegisteredPair(p.query, p.db, p.H, masks, ChangeOptions{});
  EXPECT_DOUBLE_EQ(r.iou.iou, 400.0 / 450.0);
  EXPECT_DOUBLE_EQ(r.overlap_iou.iou, 1.0);
  EXPECT_EQ(r.changed_px, 0);
  EXPECT_FALSE(r.changed_area_m2.has_value());
}

TEST(Compare, EmptyMasksGiveIouOneFlagged) {
  const Pair p = MakePair();
  MaskPair masks;
  masks.query = MasksFromBinary(cv::Mat::zeros(p.query.size(), CV_8U), "q");
  masks.db = MasksFromBinary(cv::Mat::zeros(p.db.size(), CV_8U), "d");
  const ChangeResult r = CompareRegisteredPair(p.query, p.db, p.H, masks, ChangeOptions{});
  EXPECT_DOUBLE_EQ(r.iou.iou, 1.0);
  EXPECT_TRUE(r.iou.both_empty);
  EXPECT_TRUE(r.overlap_iou.both_empty);
  const nlohmann::json j = ChangeResultToJson(r, ChangeOptions{});
  EXPECT_EQ(j["iou"]["both_empty"], true);
  EXPECT_TRUE(j["changed_area_m2"].is_null());
}

TEST(Compare, LabelMapsGiveTransitions) {
  const Pair p = MakePair();
  ClassTable t = ThreeClasses();
  cv::Mat lq = cv::Mat::zeros(p.query.size(), CV_16U), ld = lq.clone();
  lq(cv::Rect(10, 10, 20, 20)).setTo(1);  // coral in the query
  ld(cv::Rect(16, 6, 20, 20)).setTo(2);   // algae at the same place in the db
  ld(cv::Rect(16, 6, 10, 20)).setTo(1);   // half of it still coral
  MaskPair masks;
  masks.query = MasksFromLabels(lq, t, "q");
  masks.db = MasksFromLabels(ld, t, "d");
  const ChangeResult r = CompareRegisteredPair(p.query, p.db, p.H, masks, ChangeOptions{});
  ASSERT_TRUE(r.has_classes);
  EXPECT_EQ(r.transitions.At(1, 1), 200);  // coral stayed coral
  EXPECT_EQ(r.transitions.At(2, 1), 200);  // db algae where the query had coral
  EXPECT_EQ(r.transitions.At(0, 0), 74 * 56 - 400);
  EXPECT_EQ(r.label_changed_px, 200);
  EXPECT_DOUBLE_EQ(r.per_class[1].stats.iou, 0.5);
  EXPECT_DOUBLE_EQ(r.iou.iou, 1.0);  // merged masks agree: structure stayed structure
  const nlohmann::json j = ChangeResultToJson(r, ChangeOptions{});
  EXPECT_EQ(j["transitions"]["counts"][2][1], 200);
}

TEST(Compare, SizeMismatchAndBadHThrow) {
  const Pair p = MakePair();
  MaskPair masks;
  masks.query = MasksFromBinary(cv::Mat::zeros(10, 10, CV_8U), "q");
  masks.db = MasksFromBinary(cv::Mat::zeros(p.db.size(), CV_8U), "d");
  EXPECT_THROW(CompareRegisteredPair(p.query, p.db, p.H, masks, ChangeOptions{}), Error);
  masks.query = MasksFromBinary(cv::Mat::zeros(p.query.size(), CV_8U), "q");
  EXPECT_THROW(CompareRegisteredPair(p.query, p.db, cv::Matx33d::zeros(), masks, ChangeOptions{}),
               Error);
  ChangeOptions bad;
  bad.scale_m_per_px = -1;
  EXPECT_THROW(CompareRegisteredPair(p.query, p.db, p.H, masks, bad), OptionError);
}

TEST(ChangeCsv, HeaderAndRow) {
  ChangeResult r;
  r.iou.iou = 0.25;
  r.overlap_iou.iou = 0.5;
  r.ssim.mean = 0.75;
  r.changed_px = 12;
  r.changed_area_m2 = 0.0012;
  r.overlap_px = 100;
  r.iou.both_empty = false;
  EXPECT_EQ(ChangeCsvHeader(),
            "query,db,iou,overlap_iou,ssim,changed_px,changed_m2,overlap_px,iou_both_empty,"
            "mean_abs_diff\n");
  EXPECT_EQ(ChangeCsvRow("q,1.png", "d.png", r),
            "\"q,1.png\",d.png,0.25,0.5,0.75,12,0.0012,100,0,0\n");
}

}  // namespace
}  // namespace underloc::change
