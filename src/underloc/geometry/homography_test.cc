#include "underloc/geometry/homography.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/calib3d.hpp>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"
#include "underloc/core/fs.h"

using underloc::testing::ExpectJsonError;
using underloc::testing::ExpectOptionError;

namespace underloc {
namespace {

const cv::Matx33d kH(0.9, 0.15, 30, -0.1, 1.05, 12, 2e-4, -1e-4, 1);

std::vector<cv::Point2d> Grid(int n) {
  std::vector<cv::Point2d> p;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 600);
  for (int i = 0; i < n; ++i) p.emplace_back(u(rng), u(rng) * 0.8);
  return p;
}

TEST(Reprojection, GoldenTranslation) {
  // p2 = p1 + (10, 5) + d with |d| = 1 for every point: forward and backward RMSE are exactly 1.
  const cv::Matx33d H(1, 0, 10, 0, 1, 5, 0, 0, 1);
  std::vector<cv::Point2d> p1 = {{0, 0}, {10, 0}, {0, 10}, {7, 3}};
  std::vector<cv::Point2d> d = {{1, 0}, {0, 1}, {-1, 0}, {0.6, -0.8}};
  std::vector<cv::Point2d> p2;
  for (int i = 0; i < 4; ++i) p2.push_back(p1[i] + cv::Point2d(10, 5) + d[i]);
  const auto e = BidirectionalReprojectionError(H, p1, p2);
  EXPECT_DOUBLE_EQ(e.forward_rmse_px, 1.0);
  EXPECT_NEAR(e.backward_rmse_px, 1.0, 1e-12);
  EXPECT_NEAR(e.bidirectional_px, 1.0, 1e-12);
  EXPECT_EQ(e.count, 4);
}

TEST(Reprojection, GoldenScaleIsAsymmetric) {
  // H = 2x: offsets of length 2 in image 2 are length 1 back in image 1 -> e_r = (2 + 1) / 2.
  const cv::Matx33d H(2, 0, 0, 0, 2, 0, 0, 0, 1);
  std::vector<cv::Point2d> p1 = {{1, 1}, {5, 2}}, p2 = {{4, 2}, {10, 6}};
  const auto e = BidirectionalReprojectionError(H, p1, p2);
  EXPECT_NEAR(e.forward_rmse_px, 2.0, 1e-12);
  EXPECT_NEAR(e.backward_rmse_px, 1.0, 1e-12);
  EXPECT_NEAR(e.bidirectional_px, 1.5, 1e-12);
  // Mask selects the first point only.
  EXPECT_EQ(BidirectionalReprojectionError(H, p1, p2, {1, 0}).count, 1);
}

TEST(Reprojection, ProjectiveDivisionIncluded) {
  std::vector<cv::Point2d> p1 = Grid(50), p2;
  for (const auto& p : p1) p2.push_back(ApplyHomography(kH, p));
  const auto e = BidirectionalReprojectionError(kH, p1, p2);
  EXPECT_LT(e.bidirectional_px, 1e-9);
  const auto singular = BidirectionalReprojectionError(cv::Matx33d::zeros(), p1, p2);
  EXPECT_TRUE(std::isinf(singular.bidirectional_px));
  EXPECT_EQ(BidirectionalReprojectionError(kH, {}, {}).count, 0);
}

TEST(Homography, ExactNoiseAndOutliers) {
  std::vector<cv::Point2d> p1 = Grid(300), p2;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0, 0.5);
  std::uniform_real_distribution<double> u(0, 600);
  std::vector<bool> outlier(p1.size());
  for (std::size_t i = 0; i < p1.size(); ++i) {
    outlier[i] = i % 10 < 4;  // 40 % outliers
    p2.push_back(outlier[i] ? cv::Point2d(u(rng), u(rng))
                            : ApplyHomography(kH, p1[i]) + cv::Point2d(noise(rng), noise(rng)));
  }
  for (const char* method : {"magsac", "ransac"}) {
    HomographyOptions o;
    o.method = method;
    const auto r = EstimateHomography(p1, p2, o);
    ASSERT_TRUE(r.success) << method << r.failure;
    EXPECT_LT(MeanCornerError(r.H, kH, 640, 480), 1.0) << method;
    int wrong = 0;
    for (std::size_t i = 0; i < p1.size(); ++i) wrong += outlier[i] && r.inlier_mask[i];
    EXPECT_LE(wrong, 3) << method;
    EXPECT_GE(r.num_inliers, 160) << method;
    // Over the inliers the bidirectional error is of the order of the noise (sigma 0.5, 2-D).
    const auto e = BidirectionalReprojectionError(r.H, p1, p2, r.inlier_mask);
    EXPECT_LT(e.bidirectional_px, 1.0) << method;
    EXPECT_GT(e.bidirectional_px, 0.4) << method;
  }
}

TEST(Homography, RestartsGiveTheSameModelOnAnyNumberOfThreads) {
  std::vector<cv::Point2d> p1 = Grid(300), p2;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 1.0);
  std::uniform_real_distribution<double> u(0, 600);
  for (std::size_t i = 0; i < p1.size(); ++i)
    p2.push_back(i % 2 ? cv::Point2d(u(rng), u(rng))
                       : ApplyHomography(kH, p1[i]) + cv::Point2d(noise(rng), noise(rng)));
  HomographyOptions o;
  o.restarts = 6;
  const auto one = EstimateHomography(p1, p2, o);
  ASSERT_TRUE(one.success) << one.failure;
  for (int threads : {2, 3, 8}) {
    o.threads = threads;
    const auto r = EstimateHomography(p1, p2, o);
    ASSERT_TRUE(r.success) << r.failure;
    for (int e = 0; e < 9; ++e) EXPECT_EQ(r.H.val[e], one.H.val[e]) << threads;
    EXPECT_EQ(r.inlier_mask, one.inlier_mask) << threads;
  }
  o.threads = 0;
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(Homography, FailuresAreReportsNotThrows) {
  HomographyOptions o;
  auto r = EstimateHomography({{0, 0}, {1, 0}, {0, 1}}, {{0, 0}, {1, 0}, {0, 1}}, o);
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure.find("too few"), std::string::npos);
  // All points on a line: degenerate.
  std::vector<cv::Point2d> line1, line2;
  for (int i = 0; i < 40; ++i) {
    line1.emplace_back(i, 2 * i);
    line2.emplace_back(i + 1, 2 * i + 1);
  }
  r = EstimateHomography(line1, line2, o);
  EXPECT_FALSE(r.success && HomographyDegeneracy(r.H, 640, 480).empty());
  EXPECT_THROW(EstimateHomography({{0, 0}}, {}, o), Error);
  o.method = "lmeds";
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(Homography, Degeneracy) {
  EXPECT_EQ(HomographyDegeneracy(kH, 640, 480), "");
  EXPECT_NE(HomographyDegeneracy(cv::Matx33d::zeros(), 640, 480), "");
  EXPECT_NE(HomographyDegeneracy(cv::Matx33d(-1, 0, 640, 0, 1, 0, 0, 0, 1), 640, 480),
            "");  // mirror
  EXPECT_NE(HomographyDegeneracy(cv::Matx33d(20, 0, 0, 0, 20, 0, 0, 0, 1), 640, 480), "");  // scale
  EXPECT_NE(HomographyDegeneracy(cv::Matx33d(1, 0, 0, 0, 1, 0, -0.01, 0, 1), 640, 480), "");
}

TEST(Homography, CheckRejectsSingularAndNonFinite) {
  CheckHomography(kH, "H");
  EXPECT_THROW(CheckHomography(cv::Matx33d(1, 0, 0, 1, 0, 0, 0, 0, 1), "H"), Error);
  EXPECT_THROW(CheckHomography(cv::Matx33d(NAN, 0, 0, 0, 1, 0, 0, 0, 1), "H"), Error);
  EXPECT_THROW(CheckHomography(cv::Matx33d::zeros(), "H"), Error);
}

TEST(HomographyFile, TextAndEveryJsonForm) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "geometry_homography_file_test";
  fs::remove_all(dir);
  WriteFileAtomic(dir / "flat.json", R"({"H": [1, 0, 3, 0, 1, -2, 0, 0, 1]})");
  WriteFileAtomic(dir / "nested.json", R"({"H": [[1, 0, 3], [0, 1, -2], [0, 0, 1]], "x": 1})");
  WriteFileAtomic(dir / "h.txt", "1 0 3\n0, 1, -2\n0 0 1\n");
  // The Oxford H1toNp layout: three lines of three, extra blanks, no trailing newline.
  WriteFileAtomic(dir / "H1to3p", "   1.0   0.0   3.0\n  0 1 -2\r\n0.0e0 0 1");
  // `underloc query`'s homographies.json with one accepted pair.
  WriteFileAtomic(dir / "homographies.json",
                  R"({"schema_version": 1, "pairs": [{"query": "q.png", "db": "d.png",
                      "H": [1, 0, 3, 0, 1, -2, 0, 0, 1], "H_working": [2, 0, 0, 0, 2, 0, 0, 0, 1]}]})");
  const cv::Matx33d expect(1, 0, 3, 0, 1, -2, 0, 0, 1);
  for (const char* f : {"flat.json", "nested.json", "h.txt", "H1to3p", "homographies.json"}) {
    EXPECT_EQ(cv::norm(ReadHomographyFile(dir / f) - expect), 0.0) << f;
  }
  EXPECT_EQ(cv::norm(ReadHomographyFile(dir / "H1to3p") - expect), 0.0);
  WriteFileAtomic(dir / "short.txt", "1 0 3 0 1 -2 0 0\n");
  WriteFileAtomic(dir / "nokey.json", R"({"h": [1]})");
  WriteFileAtomic(dir / "word.txt", "1 0 3 0 one -2 0 0 1\n");
  WriteFileAtomic(dir / "singular.txt", "1 2 0 2 4 0 0 0 1\n");
  WriteFileAtomic(dir / "row.json", R"({"H": [[1, 0], [0, 1, -2], [0, 0, 1]]})");
  WriteFileAtomic(
      dir / "two_pairs.json",
      R"({"pairs": [{"H": [1, 0, 0, 0, 1, 0, 0, 0, 1]}, {"H": [1, 0, 0, 0, 1, 0, 0, 0, 1]}]})");
  WriteFileAtomic(dir / "no_pairs.json", R"({"pairs": []})");
  for (const char* f : {"short.txt", "nokey.json", "word.txt", "singular.txt", "row.json",
                        "two_pairs.json", "no_pairs.json", "missing.txt"}) {
    try {
      ReadHomographyFile(dir / f);
      ADD_FAILURE() << f;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
    }
  }
}

TEST(Homography, CornerErrorGolden) {
  const cv::Matx33d T(1, 0, 3, 0, 1, 4, 0, 0, 1);
  EXPECT_DOUBLE_EQ(MeanCornerError(T, cv::Matx33d::eye(), 640, 480), 5.0);
}

// ---- options <-> JSON -------------------------------------------------------------------------

HomographyOptions NonDefaultHomography() {
  HomographyOptions o;
  o.method = "ransac";
  o.threshold_px = 2.25;
  o.confidence = 0.9995;
  o.max_iterations = 5000;
  o.min_inliers = 20;
  o.restarts = 2;
  o.threads = 4;
  return o;
}

// The prediction against the corner errors of many least-squares fits to noisy correspondences
// of a known H: points in the left third of a 640 x 480 image only, so the right corners are
// extrapolated and uncertain.
TEST(Homography, PredictedCornerErrorMatchesMonteCarlo) {
  const int w = 640, h = 480;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> ux(0, 210), uy(0, 479);
  std::normal_distribution<double> noise(0, 0.5);
  double predicted = 0, actual = 0;
  const int trials = 300;
  for (int t = 0; t < trials; ++t) {
    std::vector<cv::Point2d> p1, p2;
    for (int i = 0; i < 60; ++i) {
      const cv::Point2d p(ux(rng), uy(rng));
      p1.push_back(p);
      p2.push_back(ApplyHomography(kH, p) + cv::Point2d(noise(rng), noise(rng)));
    }
    const cv::Matx33d fit(cv::findHomography(p1, p2, 0));  // least squares, all points
    predicted += PredictedCornerError(fit, p1, p2, {}, w, h);
    actual += MeanCornerError(fit, kH, w, h);
  }
  predicted /= trials, actual /= trials;
  std::printf("mean corner error %.4f px, predicted %.4f px\n", actual, predicted);
  EXPECT_GT(actual, 0.5);  // the extrapolated corners are well off: something to predict
  EXPECT_NEAR(predicted / actual, 1.0, 0.1);
  // The same points spread over the whole image pin the corners down better.
  std::uniform_real_distribution<double> wide(0, 639);
  std::vector<cv::Point2d> p1, p2;
  for (int i = 0; i < 60; ++i) {
    const cv::Point2d p(wide(rng), uy(rng));
    p1.push_back(p);
    p2.push_back(ApplyHomography(kH, p) + cv::Point2d(noise(rng), noise(rng)));
  }
  const cv::Matx33d fit(cv::findHomography(p1, p2, 0));
  EXPECT_LT(PredictedCornerError(fit, p1, p2, {}, w, h), 0.5 * predicted);
  // Gross outliers masked out change nothing.
  std::vector<cv::Point2d> o1 = p1, o2 = p2;
  std::vector<unsigned char> inliers(p1.size(), 1);
  for (int i = 0; i < 10; ++i) {
    o1.emplace_back(30 * i, 40 * i);
    o2.emplace_back(600 - 50 * i, 20 * i);
    inliers.push_back(0);
  }
  EXPECT_NEAR(PredictedCornerError(fit, o1, o2, inliers, w, h),
              PredictedCornerError(fit, p1, p2, {}, w, h), 1e-12);
  // Collinear points leave the fit unconstrained.
  std::vector<cv::Point2d> l1, l2;
  for (int i = 0; i < 20; ++i) {
    l1.emplace_back(10 + 30 * i, 50 + 20 * i);
    l2.push_back(ApplyHomography(kH, l1.back()) + cv::Point2d(noise(rng), noise(rng)));
  }
  EXPECT_TRUE(std::isnan(PredictedCornerError(kH, l1, l2, {}, w, h)));
  // Exact correspondences: nothing to be uncertain about. Masked out or too few: NaN.
  std::vector<cv::Point2d> q2;
  for (const auto& p : p1) q2.push_back(ApplyHomography(kH, p));
  EXPECT_LT(PredictedCornerError(kH, p1, q2, {}, w, h), 1e-6);
  std::vector<unsigned char> four(p1.size(), 0);
  std::fill(four.begin(), four.begin() + 4, 1);
  EXPECT_TRUE(std::isnan(PredictedCornerError(kH, p1, q2, four, w, h)));
}

TEST(HomographyJson, RoundTripsEveryField) {
  const HomographyOptions o = NonDefaultHomography();
  const HomographyOptions d;
  EXPECT_NE(o.method, d.method);
  EXPECT_NE(o.threshold_px, d.threshold_px);
  EXPECT_NE(o.confidence, d.confidence);
  EXPECT_NE(o.max_iterations, d.max_iterations);
  EXPECT_NE(o.min_inliers, d.min_inliers);
  EXPECT_NE(o.restarts, d.restarts);
  EXPECT_NE(o.threads, d.threads);
  const nlohmann::json j = o.ToJson();
  EXPECT_EQ(HomographyOptions::FromJson(j), o);
  EXPECT_EQ(HomographyOptions::FromJson(nlohmann::json::parse(j.dump())), o);
}

TEST(HomographyJson, MissingKeysKeepDefaultsUnknownIgnored) {
  EXPECT_EQ(HomographyOptions::FromJson(nlohmann::json::object()), HomographyOptions{});
  HomographyOptions want;
  want.restarts = 1;
  EXPECT_EQ(HomographyOptions::FromJson({{"restarts", 1}, {"unknown", "x"}}), want);
}

TEST(HomographyJson, WrongTypesNameTheField) {
  ExpectJsonError(
      [] {
        HomographyOptions::FromJson({{"method", 1}});
      },
      {"homography.method", "expected a string"});
  ExpectJsonError(
      [] {
        HomographyOptions::FromJson({{"threshold_px", "3"}});
      },
      {"homography.threshold_px", "expected a number"});
  ExpectJsonError(
      [] {
        HomographyOptions::FromJson({{"confidence", true}});
      },
      {"homography.confidence", "expected a number"});
  ExpectJsonError(
      [] {
        HomographyOptions::FromJson({{"max_iterations", 1e4}});
      },
      {"homography.max_iterations", "expected an integer"});
  ExpectJsonError(
      [] {
        HomographyOptions::FromJson({{"min_inliers", "15"}});
      },
      {"homography.min_inliers", "expected an integer"});
  ExpectJsonError(
      [] {
        HomographyOptions::FromJson({{"restarts", nullptr}});
      },
      {"homography.restarts", "expected an integer"});
  ExpectJsonError(
      [] {
        HomographyOptions::FromJson({{"threads", -3000000000LL}});
      },
      {"homography.threads", "expected an integer in ["});
  ExpectOptionError(
      [] {
        HomographyOptions::FromJson({{"restarts", 0}});
      },
      "homography.restarts must be in [1, 64]");
}

TEST(ReprojectionError, MeanAndRmseByHand) {
  // Identity H; point errors 5 (3-4-5) and 0 in both directions.
  const std::vector<cv::Point2d> p1 = {{0, 0}, {10, 10}}, p2 = {{3, 4}, {10, 10}};
  const ReprojectionError e = BidirectionalReprojectionError(cv::Matx33d::eye(), p1, p2);
  EXPECT_DOUBLE_EQ(e.forward_mean_px, 2.5);
  EXPECT_DOUBLE_EQ(e.backward_mean_px, 2.5);
  EXPECT_DOUBLE_EQ(e.mean_bidirectional_px, 2.5);
  EXPECT_DOUBLE_EQ(e.forward_rmse_px, std::sqrt(12.5));
  EXPECT_DOUBLE_EQ(e.bidirectional_px, std::sqrt(12.5));
}

}  // namespace
}  // namespace underloc
