#include "underloc/change/cover.h"

#include <gtest/gtest.h>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"

namespace underloc::change {
namespace {

ClassTable Table() {
  ClassTable t;
  t.classes = {{0, "sand", {0, 0, 0}}, {1, "coral", {0, 0, 255}}, {2, "algae", {0, 255, 0}}};
  t.background_id = 0;
  return t;
}

// 200 x 100: coral in columns 0..59 (30 %), algae in columns 60..79 (10 %), sand elsewhere.
cv::Mat Labels() {
  cv::Mat l(100, 200, CV_16U, cv::Scalar(0));
  l(cv::Rect(0, 0, 60, 100)).setTo(1);
  l(cv::Rect(60, 0, 20, 100)).setTo(2);
  return l;
}

TEST(Cover, LabelMapCensusIsExact) {
  const CoverTable t = CoverFromLabels(Labels(), cv::Mat(), Table());
  EXPECT_FALSE(t.by_points);
  EXPECT_EQ(t.total, 20000);
  EXPECT_DOUBLE_EQ(t.Find(1)->fraction, 0.3);
  EXPECT_DOUBLE_EQ(t.Find(2)->fraction, 0.1);
  EXPECT_DOUBLE_EQ(t.Find(0)->fraction, 0.6);
  EXPECT_DOUBLE_EQ(t.Find(1)->ci_low, 0.3);
  // Inside a region: the left half only (coral 60 %, algae 20 %).
  cv::Mat half = cv::Mat::zeros(100, 200, CV_8U);
  half(cv::Rect(0, 0, 100, 100)).setTo(255);
  const CoverTable h = CoverFromLabels(Labels(), half, Table());
  EXPECT_EQ(h.total, 10000);
  EXPECT_DOUBLE_EQ(h.Find(1)->fraction, 0.6);
  cv::Mat bad = Labels();
  bad.at<uint16_t>(5, 7) = 9;
  try {
    CoverFromLabels(bad, cv::Mat(), Table());
    ADD_FAILURE() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("label 9 at (7, 5)"), std::string::npos) << e.what();
  }
}

TEST(Cover, WilsonIntervalByHand) {
  // k = 30 of n = 100 at 95 %: z = 1.95996, centre (0.3 + z^2/200) / (1 + z^2/100).
  const auto [lo, hi] = WilsonInterval(30, 100, 0.95);
  EXPECT_NEAR(lo, 0.2189, 1e-4);
  EXPECT_NEAR(hi, 0.3958, 1e-4);
  const auto [lo0, hi0] = WilsonInterval(0, 50, 0.95);
  EXPECT_DOUBLE_EQ(lo0, 0.0);
  EXPECT_NEAR(hi0, 0.0713, 1e-4);
  EXPECT_EQ(WilsonInterval(0, 0, 0.95), std::make_pair(0.0, 1.0));
  EXPECT_THROW(WilsonInterval(1, 2, 0.2), OptionError);
}

TEST(Cover, PointCountsAreSeededAndCoverTheTruth) {
  CoverPointOptions o;
  o.points = 200;  // a 20 x 10 grid on 200 x 100
  for (CoverSampling s :
       {CoverSampling::kStratified, CoverSampling::kRandom, CoverSampling::kGrid}) {
    o.sampling = s;
    const auto pts = SampleCoverPoints({200, 100}, cv::Mat(), o);
    ASSERT_EQ(pts.size(), 200u) << CoverSamplingName(s);
    EXPECT_EQ(pts, SampleCoverPoints({200, 100}, cv::Mat(), o));  // deterministic
    const CoverTable t = CoverFromPoints(Labels(), pts, Table(), 0.95);
    EXPECT_TRUE(t.by_points);
    EXPECT_EQ(t.total, 200);
    for (int id : {0, 1, 2}) {
      const ClassCover* c = t.Find(id);
      const double truth = id == 0 ? 0.6 : id == 1 ? 0.3 : 0.1;
      EXPECT_LE(c->ci_low, truth) << CoverSamplingName(s) << " class " << id;
      EXPECT_GE(c->ci_high, truth) << CoverSamplingName(s) << " class " << id;
    }
  }
  o.sampling = CoverSampling::kStratified;
  CoverPointOptions other = o;
  other.seed = 2;
  EXPECT_NE(SampleCoverPoints({200, 100}, cv::Mat(), o),
            SampleCoverPoints({200, 100}, cv::Mat(), other));
  // Points only inside the region.
  cv::Mat region = cv::Mat::zeros(100, 200, CV_8U);
  region(cv::Rect(100, 0, 100, 100)).setTo(255);
  o.sampling = CoverSampling::kRandom;
  for (const auto& p : SampleCoverPoints({200, 100}, region, o)) EXPECT_GE(p.x, 100);
}

TEST(Cover, VisitPoolsImages) {
  const CoverTable a = CoverFromLabels(Labels(), cv::Mat(), Table());
  CoverTable v = a;
  v.Add(CoverFromLabels(cv::Mat(100, 200, CV_16U, cv::Scalar(2)), cv::Mat(), Table()));
  EXPECT_EQ(v.total, 40000);
  EXPECT_DOUBLE_EQ(v.Find(2)->fraction, (2000.0 + 20000.0) / 40000.0);
  CoverTable pts = CoverFromPoints(Labels(), {{0, 0}, {70, 0}}, Table());
  EXPECT_THROW(v.Add(pts), Error);
  EXPECT_EQ(v.ToJson()["classes"].size(), 3u);
}

TEST(Cover, ChangeOverTheOverlapOnly) {
  const cv::Mat db = Labels();
  cv::Mat q = db.clone();
  q(cv::Rect(0, 0, 30, 100)).setTo(0);    // half of the coral died (inside the overlap)
  q(cv::Rect(150, 0, 50, 100)).setTo(2);  // algae outside the overlap: not counted
  cv::Mat overlap = cv::Mat::zeros(100, 200, CV_8U);
  overlap(cv::Rect(0, 0, 150, 100)).setTo(255);
  const auto ch = CoverChangeInOverlap(db, q, overlap, Table());
  ASSERT_EQ(ch.size(), 3u);
  EXPECT_DOUBLE_EQ(ch[1].db_fraction, 60.0 / 150.0);
  EXPECT_DOUBLE_EQ(ch[1].query_fraction, 30.0 / 150.0);
  EXPECT_DOUBLE_EQ(ch[1].change, -30.0 / 150.0);
  EXPECT_DOUBLE_EQ(ch[2].change, 0.0);
}

TEST(Cover, Options) {
  CoverPointOptions o;
  o.points = 25;
  o.sampling = CoverSampling::kGrid;
  o.seed = 9;
  EXPECT_EQ(CoverPointOptions::FromJson(o.ToJson()).ToJson(), o.ToJson());
  testing::ExpectOptionError([] { CoverPointOptions::FromJson({{"points", 0}}); }, "points");
  testing::ExpectJsonError(
      [] {
        CoverPointOptions::FromJson({{"sampling", "poisson"}});
      },
      {"cover_points.sampling", "poisson"});
  testing::ExpectJsonError(
      [] {
        CoverPointOptions::FromJson({{"points", "9"}});
      },
      {"cover_points.points"});
}

}  // namespace
}  // namespace underloc::change
