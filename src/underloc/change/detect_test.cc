#include "underloc/change/detect.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "underloc/change/compare.h"
#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"

namespace underloc::change {
namespace {

// Seafloor-like texture: smoothed noise (sand grains and ripples) on a sand colour, seeded.
cv::Mat Texture(cv::Size size, uint64_t seed, cv::Vec3f base, double amplitude) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> n(0.0f, 1.0f);
  cv::Mat noise(size, CV_32F);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) noise.at<float>(y, x) = n(rng);
  cv::GaussianBlur(noise, noise, cv::Size(), 1.5);
  cv::normalize(noise, noise, 0, 1, cv::NORM_MINMAX);
  cv::Mat img(size, CV_8UC3);
  for (int y = 0; y < size.height; ++y) {
    for (int x = 0; x < size.width; ++x) {
      const float t = noise.at<float>(y, x) - 0.5f;
      const float ripple = 0.3f * std::sin(0.4f * x);
      for (int c = 0; c < 3; ++c)
        img.at<cv::Vec3b>(y, x)[c] =
            cv::saturate_cast<uchar>(base[c] + amplitude * (t + ripple) * (1.0f + 0.2f * c));
    }
  }
  return img;
}

// The same scene under other light: gain rising from left to right and an offset, per channel.
cv::Mat Relight(const cv::Mat& img, double gain0, double gain1, cv::Vec3d offset) {
  cv::Mat out(img.size(), CV_8UC3);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const double g = gain0 + (gain1 - gain0) * x / (img.cols - 1.0);
      for (int c = 0; c < 3; ++c)
        out.at<cv::Vec3b>(y, x)[c] =
            cv::saturate_cast<uchar>(g * img.at<cv::Vec3b>(y, x)[c] + offset[c]);
    }
  return out;
}

double Iou(const cv::Mat& a, const cv::Mat& b) {
  const double i = cv::countNonZero(a & b), u = cv::countNonZero(a | b);
  return u == 0 ? 1.0 : i / u;
}

const cv::Size kSize(320, 240);

TEST(DetectChange, FindsChangedDiskUnderGainAndOffset) {
  const cv::Mat db = Texture(kSize, 11, {120, 160, 180}, 60);
  cv::Mat query = Relight(db, 0.8, 1.1, {12, -5, 8});
  // A colony appeared: a disk of another colour and texture.
  cv::Mat truth = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(truth, {200, 110}, 35, 255, cv::FILLED);
  Texture(kSize, 99, {70, 60, 150}, 80).copyTo(query, truth);
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  const DetectResult r = DetectChange(db, query, overlap, DetectOptions{});
  EXPECT_GT(Iou(r.changed, truth), 0.85);
  EXPECT_EQ(r.regions, 1);
  EXPECT_EQ(r.changed_px, cv::countNonZero(r.changed));
  EXPECT_GT(r.norm_inlier_fraction, 0.7);
}

TEST(DetectChange, FindsBleachedDisk) {
  // Same texture, colour lost (bleaching): only the colour score sees it.
  cv::Mat db = Texture(kSize, 5, {120, 160, 180}, 50);
  cv::Mat truth = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(truth, {100, 120}, 30, 255, cv::FILLED);
  const cv::Mat colony = Texture(kSize, 6, {60, 70, 170}, 60);
  colony.copyTo(db, truth);
  cv::Mat query = db.clone();
  cv::Mat bleached = Relight(colony, 1.0, 1.0, {150, 140, 60});
  bleached.copyTo(query, truth);
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  const DetectResult r = DetectChange(db, Relight(query, 1.1, 0.9, {0, 6, -6}), overlap, {});
  EXPECT_GT(Iou(r.changed, truth), 0.85);
}

// A change larger than the local correction's window, cut by the frame (a bleached colony filling
// a corner): the local median alone would take it for lighting; the bounded correction and the
// refit without the first pass's detection keep it.
TEST(DetectChange, FindsChangeLargerThanTheLocalWindow) {
  cv::Mat db = Texture(kSize, 31, {120, 160, 180}, 50);
  cv::Mat truth = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(truth, {40, 200}, 80, 255, cv::FILLED);
  const cv::Mat colony = Texture(kSize, 32, {70, 90, 100}, 50);
  colony.copyTo(db, truth);
  cv::Mat query = db.clone();
  Relight(colony, 1.0, 1.0, {45, 40, 35}).copyTo(query, truth);
  query = Relight(query, 0.9, 1.05, {6, 0, -4});
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  const DetectResult r = DetectChange(db, query, overlap, DetectOptions{});
  DetectOptions single;
  single.refit_passes = 0;
  single.local_max_correction = 0;
  const DetectResult r1 = DetectChange(db, query, overlap, single);
  EXPECT_GT(Iou(r.changed, truth), 0.9);
  EXPECT_GT(Iou(r.changed, truth), Iou(r1.changed, truth) + 0.3);
}

TEST(DetectChange, PureGainAndOffsetIsNoChange) {
  const cv::Mat db = Texture(kSize, 3, {110, 150, 170}, 60);
  const cv::Mat query = Relight(db, 0.7, 1.2, {20, 10, -10});
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  const DetectResult r = DetectChange(db, query, overlap, DetectOptions{});
  EXPECT_EQ(r.changed_px, 0);
  EXPECT_EQ(r.regions, 0);
  EXPECT_GT(r.norm_inlier_fraction, 0.9);
}

TEST(DetectChange, NothingOutsideTheOverlap) {
  const cv::Mat db = Texture(kSize, 21, {120, 160, 180}, 60);
  cv::Mat query = db.clone();
  cv::Mat truth = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(truth, {160, 120}, 40, 255, cv::FILLED);
  query.setTo(cv::Scalar(30, 200, 40), truth);
  cv::Mat overlap = cv::Mat::zeros(kSize, CV_8U);
  overlap(cv::Rect(0, 0, 160, 240)).setTo(255);  // the left half of the disk is seen by both
  // Outside the overlap the warped query is black (what a warp leaves there).
  query.setTo(cv::Scalar::all(0), overlap == 0);
  const DetectResult r = DetectChange(db, query, overlap, DetectOptions{});
  EXPECT_EQ(cv::countNonZero(r.changed & (overlap == 0)), 0);
  EXPECT_GT(Iou(r.changed, truth & overlap), 0.85);
}

TEST(DetectChange, MinimumRegionAreaInPixelsAndSquareMetres) {
  const cv::Mat db = Texture(kSize, 31, {120, 160, 180}, 60);
  cv::Mat query = db.clone();
  cv::Mat truth = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(truth, {80, 80}, 6, 255, cv::FILLED);  // 113 px
  cv::circle(truth, {220, 150}, 25, 255, cv::FILLED);
  query.setTo(cv::Scalar(30, 200, 40), truth);
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  DetectOptions o;
  o.min_region_px = 300;
  DetectResult r = DetectChange(db, query, overlap, o);
  EXPECT_EQ(r.regions, 1);
  EXPECT_EQ(r.min_region_px, 300);
  o.min_region_px = 50;
  r = DetectChange(db, query, overlap, o);
  EXPECT_EQ(r.regions, 2);
  // With a known scale the area in m^2 decides: 0.01 m^2 at 5 mm/px = 400 px.
  o.min_region_m2 = 0.01;
  r = DetectChange(db, query, overlap, o, 0.005);
  EXPECT_EQ(r.min_region_px, 400);
  EXPECT_EQ(r.regions, 1);
}

TEST(DetectChange, OtsuThresholdFindsTheDiskToo) {
  const cv::Mat db = Texture(kSize, 41, {120, 160, 180}, 60);
  cv::Mat query = Relight(db, 0.9, 1.0, {5, 5, 5});
  cv::Mat truth = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(truth, {120, 100}, 40, 255, cv::FILLED);
  Texture(kSize, 42, {60, 90, 60}, 70).copyTo(query, truth);
  DetectOptions o;
  o.threshold = ThresholdMethod::kOtsu;
  const DetectResult r = DetectChange(db, query, cv::Mat(kSize, CV_8U, cv::Scalar(255)), o);
  EXPECT_GE(r.threshold_high, o.z_low);
  EXPECT_GT(Iou(r.changed, truth), 0.8);
}

TEST(DetectChange, EmptyOverlapAndBadInput) {
  const cv::Mat db = Texture(kSize, 1, {120, 160, 180}, 60);
  const DetectResult r = DetectChange(db, db, cv::Mat::zeros(kSize, CV_8U), DetectOptions{});
  EXPECT_EQ(r.changed_px, 0);
  EXPECT_EQ(r.changed.size(), kSize);
  EXPECT_THROW(DetectChange(db, cv::Mat(10, 10, CV_8UC3), cv::Mat::zeros(kSize, CV_8U), {}), Error);
  EXPECT_THROW(DetectChange(db, db, cv::Mat::zeros(10, 10, CV_8U), {}), Error);
}

TEST(DetectChange, Deterministic) {
  const cv::Mat db = Texture(kSize, 51, {120, 160, 180}, 60);
  cv::Mat query = Relight(db, 0.9, 1.1, {3, 2, 1});
  cv::circle(query, {100, 100}, 30, cv::Scalar(20, 30, 200), cv::FILLED);
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  const DetectResult a = DetectChange(db, query, overlap, {}),
                     b = DetectChange(db, query, overlap, {});
  EXPECT_EQ(cv::countNonZero(a.changed != b.changed), 0);
}

// Adds independent Gaussian noise of `sigma` grey levels, seeded.
cv::Mat AddNoise(const cv::Mat& img, uint64_t seed, double sigma) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> n(0.0f, static_cast<float>(sigma));
  cv::Mat out = img.clone();
  for (int y = 0; y < out.rows; ++y)
    for (int x = 0; x < out.cols; ++x)
      for (int c = 0; c < 3; ++c)
        out.at<cv::Vec3b>(y, x)[c] = cv::saturate_cast<uchar>(out.at<cv::Vec3b>(y, x)[c] + n(rng));
  return out;
}

// A turbid revisit: the query's contrast flattened to 0.4 of the database image's, the same
// sensor noise in both. Fitted with the noisy query as the regressor, the gain is attenuated and
// the high-contrast colony, unchanged, is detected; regressing the query on the database image
// (what kAuto chooses) restores it.
TEST(DetectChange, TurbidQueryIsRegressedOnTheDatabaseImage) {
  cv::Mat scene = Texture(kSize, 61, {110, 130, 120}, 40);
  cv::Mat colony_mask = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(colony_mask, {90, 120}, 50, 255, cv::FILLED);
  Texture(kSize, 62, {120, 150, 140}, 220).copyTo(scene, colony_mask);
  cv::Mat truth = cv::Mat::zeros(kSize, CV_8U);
  cv::circle(truth, {240, 110}, 30, 255, cv::FILLED);
  cv::Mat changed_scene = scene.clone();
  Texture(kSize, 63, {60, 70, 170}, 60).copyTo(changed_scene, truth);
  const cv::Mat db = AddNoise(scene, 64, 4.0);
  const cv::Mat query = AddNoise(Relight(changed_scene, 0.4, 0.4, {80, 75, 70}), 65, 4.0);
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  const DetectResult r = DetectChange(db, query, overlap, DetectOptions{});
  DetectOptions forward;
  forward.norm_fit = NormFit::kDatabaseOnQuery;
  const DetectResult rf = DetectChange(db, query, overlap, forward);
  EXPECT_EQ(r.norm_fit, NormFit::kQueryOnDatabase);
  EXPECT_EQ(rf.norm_fit, NormFit::kDatabaseOnQuery);
  EXPECT_EQ(rf.contrast_ratio, 0.0);  // measured only to choose under kAuto
  EXPECT_LT(r.contrast_ratio, 0.6);
  EXPECT_GT(Iou(r.changed, truth), 0.85);
  EXPECT_GT(Iou(r.changed, truth), Iou(rf.changed, truth) + 0.2);
  // What the forward fit gets wrong is the unchanged colony.
  const int colony_px = cv::countNonZero(colony_mask);
  EXPECT_GT(cv::countNonZero(rf.changed & colony_mask), colony_px / 10);
  EXPECT_LT(cv::countNonZero(r.changed & colony_mask), colony_px / 100);
  // The other way round (the database visit was the turbid one) kAuto keeps the query as the
  // regressor.
  const DetectResult swapped = DetectChange(query, db, overlap, DetectOptions{});
  EXPECT_EQ(swapped.norm_fit, NormFit::kDatabaseOnQuery);
  EXPECT_GT(swapped.contrast_ratio, 1.5);
  EXPECT_GT(Iou(swapped.changed, truth), 0.85);
}

// A query that shares nothing with the database image and has less contrast (flat grey and
// noise): the inverse fit's gain nears zero, and the forward fit is used instead of dividing by it.
TEST(DetectChange, UninvertibleGainFallsBackToTheForwardFit) {
  const cv::Mat db = Texture(kSize, 71, {120, 160, 180}, 80);
  const cv::Mat query = AddNoise(cv::Mat(kSize, CV_8UC3, cv::Scalar(60, 90, 100)), 72, 3.0);
  const cv::Mat overlap(kSize, CV_8U, cv::Scalar(255));
  const DetectResult r = DetectChange(db, query, overlap, DetectOptions{});
  EXPECT_LT(r.contrast_ratio, 1.0);
  EXPECT_EQ(r.norm_fit, NormFit::kDatabaseOnQuery);
  DetectOptions inverse;
  inverse.norm_fit = NormFit::kQueryOnDatabase;
  EXPECT_EQ(DetectChange(db, query, overlap, inverse).norm_fit, NormFit::kDatabaseOnQuery);
  // The forward fit maps the query near the database image's mean; dividing by the inverse
  // fit's gain would have spread it over the whole grey range.
  cv::Scalar mean_n, sd_n, mean_d, sd_d;
  cv::meanStdDev(r.query_normalised, mean_n, sd_n);
  cv::meanStdDev(db, mean_d, sd_d);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(mean_n[c], mean_d[c], 5.0) << c;
    EXPECT_LT(sd_n[c], sd_d[c]) << c;
  }
}

TEST(DetectOptions, CheckAndJsonRoundTrip) {
  DetectOptions o;
  o.norm_degree = 1;
  o.threshold = ThresholdMethod::kOtsu;
  o.z_high = 6;
  o.min_region_px = 77;
  o.min_region_m2 = 0.02;
  o.local_max_correction = 12;
  o.refit_passes = 2;
  o.refit_margin_px = 3;
  o.noise_from_unchanged = false;
  o.norm_fit = NormFit::kQueryOnDatabase;
  const DetectOptions back = DetectOptions::FromJson(o.ToJson());
  EXPECT_EQ(back.ToJson(), o.ToJson());
  EXPECT_EQ(DetectOptions::FromJson(nlohmann::json::object()).ToJson(), DetectOptions{}.ToJson());
  using testing::ExpectJsonError;
  using testing::ExpectOptionError;
  ExpectJsonError([] { DetectOptions::FromJson({{"z_high", "5"}}); }, {"change_detect.z_high"});
  ExpectJsonError(
      [] {
        DetectOptions::FromJson({{"threshold", "median"}});
      },
      {"change_detect.threshold", "median"});
  ExpectJsonError(
      [] {
        DetectOptions::FromJson({{"norm_fit", "both"}});
      },
      {"change_detect.norm_fit", "both"});
  ExpectOptionError([] { DetectOptions::FromJson({{"z_low", 9.0}}); }, "z_low");
  DetectOptions bad;
  bad.scales = 9;
  ExpectOptionError([&] { bad.Check(); }, "scales");
  bad = {};
  bad.norm_degree = 4;
  ExpectOptionError([&] { bad.Check(); }, "norm_degree");
  bad = {};
  bad.refit_passes = 4;
  ExpectOptionError([&] { bad.Check(); }, "refit_passes");
  bad = {};
  bad.local_max_correction = -1;
  ExpectOptionError([&] { bad.Check(); }, "local_max_correction");
  ChangeOptions co;
  co.detect.min_region_px = -1;
  ExpectOptionError([&] { co.Check(); }, "min_region_px");
}

}  // namespace
}  // namespace underloc::change
