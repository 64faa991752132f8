#include "underloc/features/features.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"

using underloc::testing::ExpectJsonError;
using underloc::testing::ExpectOptionError;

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

TEST(Features, AsiftFindsMoreThanSiftRootNormalisedAndStrongestFirst) {
  FeatureOptions o;
  o.type = "asift";
  o.max_keypoints = 4000;
  FeatureOptions s;
  s.max_keypoints = 4000;
  const auto img = Textured(3);
  const LocalFeatures a = CreateFeatureExtractor(o)->Extract(img);
  const LocalFeatures b = CreateFeatureExtractor(s)->Extract(img);
  EXPECT_GT(a.size(), b.size());  // keypoints of the simulated tilts too
  EXPECT_LE(a.size(), o.max_keypoints);
  EXPECT_EQ(a.descriptors.cols, 128);
  for (int i = 0; i < a.descriptors.rows; ++i)
    EXPECT_NEAR(cv::norm(a.descriptors.row(i)), 1.0, 1e-4);
  for (int i = 1; i < a.size(); ++i) ASSERT_GE(a.scores[i - 1], a.scores[i]);
  EXPECT_NE(o.Tag(), s.Tag());
}

TEST(Features, AllBuiltinsRunAndBlankImageGivesZeroKeypoints) {
  cv::Mat blank(240, 320, CV_8UC3, cv::Scalar::all(128));
  const auto pb = Preprocess(blank, PreprocessOptions{});
  for (const char* t : {"sift", "rootsift", "orb", "akaze", "asift"}) {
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

// A feature file with this header and `body_bytes` zero bytes after it.
fs::path CraftedFeatureFile(const std::string& name, const nlohmann::json& header,
                            std::size_t body_bytes) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "features";
  fs::create_directories(d);
  const std::string h = header.dump();
  std::string s("ULFEAT\0\0", 8);
  const uint32_t hlen = static_cast<uint32_t>(h.size());
  s.append(reinterpret_cast<const char*>(&hlen), 4);
  s += h;
  s.append(body_bytes, '\0');
  std::ofstream(d / name, std::ios::binary) << s;
  return d / name;
}

nlohmann::json FeatureHeader(const nlohmann::json& num_keypoints,
                             const nlohmann::json& descriptor_dim) {
  return {{"schema_version", kFeatureFileSchema}, {"type", "rootsift"},
          {"num_keypoints", num_keypoints},       {"descriptor_dim", descriptor_dim},
          {"descriptor_dtype", "float32"},        {"frame", ImageFrame{}.ToJson()}};
}

void ExpectCorruptFeatureFile(const fs::path& p, const std::string& fragment) {
  ExpectJsonError([&] { ReadFeatureFile(p); }, {p.filename().string(), fragment});
}

// Corrupt headers and the size limits (fuzz/ulf_fuzzer.cc fuzzes this reader): each is refused
// with the file's name before anything is allocated or copied.
TEST(Features, FileHeadersWithBadCountsAreRefused) {
  // 5 keypoints of dimension -3: 5 * (12 + -3 * 4) = 0 bytes matched the empty body, and 40 bytes
  // of keypoints were then copied from past the end of the file.
  ExpectCorruptFeatureFile(CraftedFeatureFile("neg_dim.ulf", FeatureHeader(5, -3), 0),
                           "descriptor_dim -3");
  ExpectCorruptFeatureFile(CraftedFeatureFile("huge.ulf", FeatureHeader(1000000000000LL, 128), 0),
                           "num_keypoints 1000000000000");
  ExpectCorruptFeatureFile(CraftedFeatureFile("neg_n.ulf", FeatureHeader(-1, 128), 0),
                           "num_keypoints -1");
  ExpectCorruptFeatureFile(CraftedFeatureFile("str_n.ulf", FeatureHeader("7", 128), 0),
                           "num_keypoints \"7\"");
  ExpectCorruptFeatureFile(CraftedFeatureFile("big_dim.ulf", FeatureHeader(1, 1 << 20), 0),
                           "descriptor_dim 1048576");
  auto dtype = FeatureHeader(1, 2);
  dtype["descriptor_dtype"] = "float64";
  ExpectCorruptFeatureFile(CraftedFeatureFile("dtype.ulf", dtype, 20), "float64");
  ExpectCorruptFeatureFile(CraftedFeatureFile("array.ulf", nlohmann::json::array({1, 2}), 0),
                           "not a JSON object");
  auto no_type = FeatureHeader(0, 0);
  no_type.erase("type");
  ExpectCorruptFeatureFile(CraftedFeatureFile("no_type.ulf", no_type, 0), "type");
  // The limits themselves are accepted: a well-formed empty file reads back.
  EXPECT_EQ(ReadFeatureFile(CraftedFeatureFile("empty.ulf", FeatureHeader(0, 128), 0)).size(), 0);
}

// ---- options <-> JSON -------------------------------------------------------------------------

FeatureOptions NonDefaultFeatures() {
  FeatureOptions o;
  o.type = "orb";
  o.max_keypoints = 4096;
  o.sift_contrast_threshold = 0.035;
  o.orb_fast_threshold = 17;
  o.akaze_threshold = 0.00125;
  o.model_dir = "/data/models";
  return o;
}

TEST(FeaturesJson, RoundTripsEveryField) {
  const FeatureOptions o = NonDefaultFeatures();
  const FeatureOptions d;
  EXPECT_NE(o.type, d.type);
  EXPECT_NE(o.max_keypoints, d.max_keypoints);
  EXPECT_NE(o.sift_contrast_threshold, d.sift_contrast_threshold);
  EXPECT_NE(o.orb_fast_threshold, d.orb_fast_threshold);
  EXPECT_NE(o.akaze_threshold, d.akaze_threshold);
  EXPECT_NE(o.model_dir, d.model_dir);
  const nlohmann::json j = o.ToJson();
  EXPECT_EQ(j.at("tag"), o.Tag());
  for (const nlohmann::json& in : {j, nlohmann::json::parse(j.dump())}) {
    const FeatureOptions r = FeatureOptions::FromJson(in);
    EXPECT_EQ(r, o);
    EXPECT_EQ(r.Tag(), o.Tag());
  }
}

TEST(FeaturesJson, MissingKeysKeepDefaultsUnknownAndTagIgnored) {
  EXPECT_EQ(FeatureOptions::FromJson(nlohmann::json::object()), FeatureOptions{});
  FeatureOptions want;
  want.max_keypoints = 1024;
  EXPECT_EQ(FeatureOptions::FromJson({{"max_keypoints", 1024}, {"tag", "orb,n9"}, {"x", 1}}), want);
}

TEST(FeaturesJson, WrongTypesNameTheField) {
  ExpectJsonError(
      [] {
        FeatureOptions::FromJson({{"type", 3}});
      },
      {"features.type", "expected a string"});
  ExpectJsonError(
      [] {
        FeatureOptions::FromJson({{"max_keypoints", "2048"}});
      },
      {"features.max_keypoints", "expected an integer"});
  ExpectJsonError(
      [] {
        FeatureOptions::FromJson({{"sift_contrast_threshold", false}});
      },
      {"features.sift_contrast_threshold", "expected a number"});
  ExpectJsonError(
      [] {
        FeatureOptions::FromJson({{"orb_fast_threshold", 10.5}});
      },
      {"features.orb_fast_threshold", "expected an integer"});
  ExpectJsonError(
      [] {
        FeatureOptions::FromJson({{"akaze_threshold", nullptr}});
      },
      {"features.akaze_threshold", "expected a number, got null"});
  ExpectJsonError(
      [] {
        FeatureOptions::FromJson({{"model_dir", {"a"}}});
      },
      {"features.model_dir", "expected a string"});
  ExpectOptionError(
      [] {
        FeatureOptions::FromJson({{"max_keypoints", 8}});
      },
      "features.max_keypoints must be in [16, 100000]");
}

TEST(FeaturesJson, ClassicalExtractorTagIsTheOptionsTag) {
  for (const char* type : {"rootsift", "sift", "orb", "akaze"}) {
    FeatureOptions o;
    o.type = type;
    const auto x = CreateFeatureExtractor(o);
    EXPECT_EQ(x->ModelId(), "") << type;
    EXPECT_EQ(ExtractorTag(*x, o), o.Tag()) << type;
  }
}

}  // namespace
}  // namespace underloc
