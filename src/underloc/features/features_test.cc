#include "underloc/features/features.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

PreparedImage Textured(int seed) {
  cv::Mat img(240, 320, CV_8UC3);
  cv::RNG rng(seed);  // local RNG, explicit seed
  img.setTo(cv::Scalar::all(90));
  for (int i = 0; i < 150; ++i) {
    const cv::Point c(rng.uniform(0, 320), rng.uniform(0, 240));
    cv::circle(img, c, rng.uniform(3, 15), cv::Scalar::all(rng.uniform(0, 255)), cv::FILLED);
  }
  return Preprocess(img, PreprocessOptions{});
}

TEST(Features, RootSiftIsUnitNormAndDeterministic) {
  FeatureOptions o;
  auto ex = CreateFeatureExtractor(o);
  const auto img = Textured(1);
  auto a = ex->Extract(img);
  auto b = ex->Extract(img);
  ASSERT_GT(a.size(), 50);
  EXPECT_LE(a.size(), o.max_keypoints);
  EXPECT_EQ(a.descriptors.cols, 128);
  for (int i = 0; i < a.descriptors.rows; ++i)
    EXPECT_NEAR(cv::norm(a.descriptors.row(i)), 1.0, 1e-4);
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_INF), 0.0);
}

TEST(Features, AllBuiltinsRunAndBlankImageGivesZeroKeypoints) {
  cv::Mat blank(240, 320, CV_8UC3, cv::Scalar::all(128));
  const auto pb = Preprocess(blank, PreprocessOptions{});
  for (const char* t : {"sift", "rootsift", "orb", "akaze"}) {
    FeatureOptions o;
    o.type = t;
    o.max_keypoints = 500;
    auto ex = CreateFeatureExtractor(o);
    EXPECT_GT(ex->Extract(Textured(2)).size(), 10) << t;
    EXPECT_LE(ex->Extract(Textured(2)).size(), 500) << t;
    EXPECT_EQ(ex->Extract(pb).size(), 0) << t;
  }
}

TEST(Features, UnknownTypeNamesKnownOnes) {
  FeatureOptions o;
  o.type = "surf";
  try {
    CreateFeatureExtractor(o);
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("surf"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("rootsift"), std::string::npos);
  }
}

TEST(Features, FileRoundTripAndCorruption) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "features";
  fs::create_directories(d);
  FeatureOptions o;
  auto f = CreateFeatureExtractor(o)->Extract(Textured(3));
  WriteFeatureFile(d / "a.ulf", f, {{"tag", o.Tag()}});
  nlohmann::json prov;
  auto g = ReadFeatureFile(d / "a.ulf", &prov);
  EXPECT_EQ(prov["tag"], o.Tag());
  ASSERT_EQ(g.size(), f.size());
  EXPECT_EQ(g.type, "rootsift");
  EXPECT_EQ(g.keypoints[7], f.keypoints[7]);
  EXPECT_EQ(cv::norm(g.descriptors, f.descriptors, cv::NORM_INF), 0.0);
  EXPECT_EQ(g.frame.work_width, f.frame.work_width);
  // Truncate the file: reading must fail with the file name.
  fs::resize_file(d / "a.ulf", fs::file_size(d / "a.ulf") - 10);
  try {
    ReadFeatureFile(d / "a.ulf");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("a.ulf"), std::string::npos);
  }
}

}  // namespace
}  // namespace underloc
