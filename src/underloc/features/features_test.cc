#include "underloc/features/features.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"
#include "underloc/core/fs.h"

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

// The JSON header length a feature file records.
std::size_t HeaderLength(const fs::path& p) {
  const std::string s = ReadFileToString(p);
  uint32_t hlen = 0;
  std::memcpy(&hlen, s.data() + 8, 4);
  return hlen;
}

nlohmann::json Header(const fs::path& p) {
  return nlohmann::json::parse(ReadFileToString(p).substr(12, HeaderLength(p)));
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
  EXPECT_EQ(g.scores, f.scores);
  // RootSIFT is stored as bytes: back within half a quantisation step of the values written.
  EXPECT_EQ(g.descriptors.type(), CV_32F);
  const double scale = DescriptorQuantisationScale(f.descriptors);
  ASSERT_GE(scale, 255.0);
  EXPECT_LE(cv::norm(g.descriptors, f.descriptors, cv::NORM_INF), 0.5 / scale + 1e-7);
  EXPECT_EQ(fs::file_size(d / "a.ulf"), 12 + HeaderLength(d / "a.ulf") + f.size() * (12 + 128));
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

LocalFeatures FloatFeatures(int n, int dim, float lo, float hi) {
  LocalFeatures f;
  f.type = "test";
  cv::RNG rng(7);
  for (int i = 0; i < n; ++i) {
    f.keypoints.emplace_back(static_cast<float>(i), 2.f * i);
    f.scores.push_back(static_cast<float>(n - i));
  }
  f.descriptors.create(n, dim, CV_32F);
  rng.fill(f.descriptors, cv::RNG::UNIFORM, lo, hi);
  return f;
}

// In memory as from a file: the values a feature file reads back, bit for bit; descriptors that
// would be stored raw are left as they are.
TEST(Features, RoundTripDescriptorsGivesWhatAFileReadsBack) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "features";
  fs::create_directories(d);
  for (const auto& [lo, hi] : {std::pair{0.f, 0.7f}, std::pair{-0.5f, 0.5f}}) {
    LocalFeatures f = FloatFeatures(40, 64, lo, hi);
    WriteFeatureFile(d / "round_trip.ulf", f, {});
    const LocalFeatures from_file = ReadFeatureFile(d / "round_trip.ulf");
    const cv::Mat before = f.descriptors.clone();
    RoundTripDescriptors(&f);
    ASSERT_EQ(f.descriptors.type(), CV_32F);
    EXPECT_EQ(cv::norm(f.descriptors, from_file.descriptors, cv::NORM_INF), 0.0) << lo;
    if (lo < 0) {
      EXPECT_EQ(cv::norm(f.descriptors, before, cv::NORM_INF), 0.0);  // stored raw: unchanged
    } else {
      EXPECT_GT(cv::norm(f.descriptors, before, cv::NORM_INF), 0.0);  // quantised
    }
  }
}

TEST(Features, QuantisationScaleMapsTheLargestValueToByte255) {
  EXPECT_EQ(DescriptorQuantisationScale(cv::Mat(2, 2, CV_32F, cv::Scalar(0.5f))), 510.0);
  EXPECT_EQ(DescriptorQuantisationScale(cv::Mat(2, 2, CV_32F, cv::Scalar(0.f))), 255.0);
  EXPECT_EQ(DescriptorQuantisationScale(cv::Mat(2, 2, CV_32F, cv::Scalar(1.f))), 255.0);
  cv::Mat m(2, 2, CV_32F, cv::Scalar(0.25f));
  m.at<float>(1, 1) = -0.01f;  // negative: stays float
  EXPECT_EQ(DescriptorQuantisationScale(m), 0.0);
  m.at<float>(1, 1) = 1.01f;  // above 1
  EXPECT_EQ(DescriptorQuantisationScale(m), 0.0);
  m.at<float>(1, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(DescriptorQuantisationScale(m), 0.0);
  EXPECT_EQ(DescriptorQuantisationScale(cv::Mat(0, 128, CV_32F)), 0.0);
  EXPECT_EQ(DescriptorQuantisationScale(cv::Mat(2, 32, CV_8U, cv::Scalar(3))), 0.0);
}

// The header records the encoding chosen from the values: bytes for [0, 1], float32 (bit-exact)
// for descriptors with other values, binary ones as they are.
TEST(Features, FileEncodingIsChosenFromTheDescriptorValues) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "features";
  fs::create_directories(d);
  const LocalFeatures unit = FloatFeatures(300, 64, 0.f, 0.4f);
  WriteFeatureFile(d / "unit.ulf", unit, {});
  const auto hu = Header(d / "unit.ulf");
  EXPECT_EQ(hu["schema_version"], kFeatureFileSchema);
  EXPECT_EQ(hu["descriptor_dtype"], "float32");
  EXPECT_EQ(hu["descriptor_encoding"], "uint8_scaled");
  const double scale = hu["descriptor_scale"].get<double>();
  EXPECT_EQ(scale, DescriptorQuantisationScale(unit.descriptors));
  EXPECT_GT(scale, 255.0 / 0.4 - 1e-9);
  const LocalFeatures u = ReadFeatureFile(d / "unit.ulf");
  ASSERT_EQ(u.descriptors.type(), CV_32F);
  EXPECT_LE(cv::norm(u.descriptors, unit.descriptors, cv::NORM_INF), 0.5 / scale + 1e-7);
  EXPECT_EQ(fs::file_size(d / "unit.ulf"), 12 + HeaderLength(d / "unit.ulf") + 300 * (12 + 64));

  const LocalFeatures learned = FloatFeatures(50, 64, -0.3f, 0.3f);
  WriteFeatureFile(d / "learned.ulf", learned, {});
  EXPECT_EQ(Header(d / "learned.ulf")["descriptor_encoding"], "raw");
  EXPECT_FALSE(Header(d / "learned.ulf").contains("descriptor_scale"));
  EXPECT_EQ(
      cv::norm(ReadFeatureFile(d / "learned.ulf").descriptors, learned.descriptors, cv::NORM_INF),
      0.0);

  FeatureOptions o;
  o.type = "orb";
  const LocalFeatures orb = CreateFeatureExtractor(o)->Extract(Textured(2));
  ASSERT_GT(orb.size(), 10);
  WriteFeatureFile(d / "orb.ulf", orb, {});
  EXPECT_EQ(Header(d / "orb.ulf")["descriptor_dtype"], "uint8");
  EXPECT_EQ(Header(d / "orb.ulf")["descriptor_encoding"], "raw");
  const LocalFeatures b = ReadFeatureFile(d / "orb.ulf");
  ASSERT_TRUE(b.binary());
  EXPECT_EQ(cv::norm(b.descriptors, orb.descriptors, cv::NORM_HAMMING), 0.0);
}

// A feature file with this header and these body bytes.
fs::path CraftedFeatureFile(const std::string& name, const nlohmann::json& header,
                            const std::string& body) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "features";
  fs::create_directories(d);
  const std::string h = header.dump();
  std::string s("ULFEAT\0\0", 8);
  const uint32_t hlen = static_cast<uint32_t>(h.size());
  s.append(reinterpret_cast<const char*>(&hlen), 4);
  s += h;
  s += body;
  std::ofstream(d / name, std::ios::binary) << s;
  return d / name;
}

// A feature file with this header and `body_bytes` zero bytes after it.
fs::path CraftedFeatureFile(const std::string& name, const nlohmann::json& header,
                            std::size_t body_bytes) {
  return CraftedFeatureFile(name, header, std::string(body_bytes, '\0'));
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
  auto encoding = FeatureHeader(1, 2);
  encoding["descriptor_encoding"] = "float16";
  ExpectCorruptFeatureFile(CraftedFeatureFile("encoding.ulf", encoding, 20), "float16");
  auto scale = FeatureHeader(1, 2);
  scale["descriptor_encoding"] = "uint8_scaled";
  ExpectCorruptFeatureFile(CraftedFeatureFile("no_scale.ulf", scale, 14), "descriptor_scale");
  scale["descriptor_scale"] = -1;
  ExpectCorruptFeatureFile(CraftedFeatureFile("neg_scale.ulf", scale, 14), "descriptor_scale -1");
  scale["descriptor_scale"] = 255;
  // 1 keypoint of 2 bytes is 14 bytes; the 20 of a float32 body are refused.
  ExpectCorruptFeatureFile(CraftedFeatureFile("scaled_size.ulf", scale, 20), "size");
  EXPECT_EQ(ReadFeatureFile(CraftedFeatureFile("scaled.ulf", scale, 14)).descriptors.type(),
            CV_32F);
  // The limits themselves are accepted: a well-formed empty file reads back.
  EXPECT_EQ(ReadFeatureFile(CraftedFeatureFile("empty.ulf", FeatureHeader(0, 128), 0)).size(), 0);
}

// Schema 1 (every descriptor raw, no descriptor_encoding) is read as it was written; a newer
// schema is refused with the file's name.
TEST(Features, SchemaOneFilesAreReadAndNewerOnesRefused) {
  auto h = FeatureHeader(2, 2);
  h["schema_version"] = 1;
  // A schema-1 file cannot claim an encoding: the field is ignored, the body read as float32.
  h["descriptor_encoding"] = "uint8_scaled";
  std::string body;
  const float values[] = {1.f, 2.f, 3.f, 4.f, 0.5f, 0.25f, 0.75f, 1.5f, -2.f, 8.f};
  body.append(reinterpret_cast<const char*>(values), sizeof(values));
  ASSERT_EQ(body.size(), 2u * (12 + 2 * 4));
  const LocalFeatures f = ReadFeatureFile(CraftedFeatureFile("v1.ulf", h, body));
  ASSERT_EQ(f.size(), 2);
  EXPECT_EQ(f.keypoints[1], cv::Point2f(3.f, 4.f));
  EXPECT_EQ(f.scores[1], 0.25f);
  EXPECT_EQ(f.descriptors.at<float>(1, 0), -2.f);
  EXPECT_EQ(f.descriptors.at<float>(1, 1), 8.f);
  h["schema_version"] = kFeatureFileSchema + 1;
  ExpectJsonError([&] { ReadFeatureFile(CraftedFeatureFile("v3.ulf", h, body)); },
                  {"v3.ulf", "schema version " + std::to_string(kFeatureFileSchema + 1)});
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
