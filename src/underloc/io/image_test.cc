#include "underloc/io/image.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"

using underloc::testing::ExpectJsonError;
using underloc::testing::ExpectOptionError;

namespace underloc {
namespace {
namespace fs = std::filesystem;

fs::path TmpDir(const std::string& name) {
  fs::path d = fs::path(UNDERLOC_TEST_TMP) / "io" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(Image, FrameRoundTripAndPixelCentres) {
  ImageFrame f{800, 640, 600, 480, 0.75, 0.75};
  const cv::Point2d o(123.25, 77.5);
  const auto w = f.ToWorking(o);
  EXPECT_NEAR(f.ToOriginal(w).x, o.x, 1e-12);
  EXPECT_NEAR(f.ToOriginal(w).y, o.y, 1e-12);
  // The outer edge of the image (-0.5) maps to the outer edge.
  EXPECT_NEAR(f.ToWorking({-0.5, -0.5}).x, -0.5, 1e-12);
  EXPECT_NEAR(f.ToWorking({799.5, 0}).x, 599.5, 1e-12);
  const cv::Matx33d A = f.OriginalToWorking() * f.WorkingToOriginal();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(A(i, j), i == j ? 1.0 : 0.0, 1e-12);
}

TEST(Image, PreprocessFitsAndKeepsAspect) {
  cv::Mat img(640, 800, CV_8UC3, cv::Scalar(10, 20, 30));
  PreprocessOptions opt;
  auto p = Preprocess(img, opt);
  EXPECT_EQ(p.bgr.cols, 600);
  EXPECT_EQ(p.bgr.rows, 480);
  EXPECT_EQ(p.gray.type(), CV_8U);
  cv::Mat portrait(1920, 1080, CV_8UC3, cv::Scalar::all(0));
  p = Preprocess(portrait, opt);
  EXPECT_EQ(p.bgr.rows, 640);
  EXPECT_EQ(p.bgr.cols, 360);
  cv::Mat small(100, 120, CV_8UC3, cv::Scalar::all(0));
  p = Preprocess(small, opt);
  EXPECT_EQ(p.bgr.cols, 120);  // no upscale by default
}

TEST(Image, OptionsCheckNamesField) {
  PreprocessOptions opt;
  opt.max_long_side = 3;
  try {
    opt.Check();
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("max_long_side"), std::string::npos);
  }
}

TEST(Image, BadFilesGiveErrorsNamingTheFile) {
  const auto d = TmpDir("bad");
  std::ofstream(d / "zero.jpg").close();
  std::ofstream(d / "text.png") << "this is not a png";
  cv::Mat img(64, 64, CV_8UC3, cv::Scalar(1, 2, 3));
  std::vector<uchar> buf;
  cv::imencode(".jpg", img, buf);
  std::ofstream(d / "trunc.jpg", std::ios::binary)
      .write(reinterpret_cast<const char*>(buf.data()), buf.size() / 2);
  cv::imwrite((d / "good.png").string(), img);
  for (const char* name : {"zero.jpg", "text.png", "trunc.jpg", "missing.jpg"}) {
    try {
      LoadImageBgr(d / name);
      FAIL() << name;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(LoadImageBgr(d / "good.png").cols, 64);
}

TEST(Image, ListingSkipsNonImagesAndRejectsEmptyFolders) {
  const auto d = TmpDir("list");
  std::ofstream(d / "b.jpg") << "x";
  std::ofstream(d / "a.PNG") << "x";
  std::ofstream(d / "notes.txt") << "x";
  auto l = ListImages(d);
  ASSERT_EQ(l.images.size(), 2u);
  EXPECT_EQ(l.images[0].filename(), "a.PNG");
  ASSERT_EQ(l.skipped.size(), 1u);
  const auto e = TmpDir("empty");
  EXPECT_THROW(ListImages(e), Error);
}

TEST(Image, ListingRecursiveSkipsHiddenAndMayBeEmpty) {
  const auto d = TmpDir("list_recursive");
  fs::create_directories(d / "sub" / "deeper");
  fs::create_directories(d / ".cache");
  std::ofstream(d / "top.jpg") << "x";
  std::ofstream(d / "sub" / "b.png") << "x";
  std::ofstream(d / "sub" / "deeper" / "a.tif") << "x";
  std::ofstream(d / "sub" / "readme.md") << "x";
  std::ofstream(d / "sub" / "._b.png") << "x";   // hidden file
  std::ofstream(d / ".cache" / "c.jpg") << "x";  // inside a hidden folder
  // Not recursive: the top level only.
  auto flat = ListImages(d);
  ASSERT_EQ(flat.images.size(), 1u);
  EXPECT_EQ(flat.images[0], d / "top.jpg");
  ListImagesOptions o;
  o.recursive = true;
  const auto all = ListImages(d, o);
  ASSERT_EQ(all.images.size(), 3u);
  EXPECT_EQ(all.images[0], d / "sub" / "b.png");  // sorted by path
  EXPECT_EQ(all.images[1], d / "sub" / "deeper" / "a.tif");
  EXPECT_EQ(all.images[2], d / "top.jpg");
  ASSERT_EQ(all.skipped.size(), 1u);
  EXPECT_EQ(all.skipped[0].filename(), "readme.md");
  // An image-less folder: Error, or an empty listing with allow_empty; never a non-folder.
  const auto e = TmpDir("list_empty_ok");
  EXPECT_THROW(ListImages(e, o), Error);
  o.allow_empty = true;
  EXPECT_TRUE(ListImages(e, o).images.empty());
  EXPECT_THROW(ListImages(d / "top.jpg", o), Error);
  EXPECT_THROW(ListImages(d / "missing", o), Error);
}

// ---- options <-> JSON ---------------------------------------------------------------------------

PinholeCalibration SomeCalibration() {
  PinholeCalibration c;
  c.fx = 812.5;
  c.fy = 810.25;
  c.cx = 399.5;
  c.cy = 300.125;
  c.k1 = -0.28;
  c.k2 = 0.07;
  c.p1 = 1e-4;
  c.p2 = -2e-4;
  c.k3 = 0.0123456789012345;
  c.width = 800;
  c.height = 600;
  c.fps = 29.97;
  return c;
}

PreprocessOptions NonDefaultPreprocess() {
  PreprocessOptions o;
  o.max_long_side = 1024;
  o.max_short_side = 768;
  o.allow_upscale = true;
  o.clahe = true;
  o.clahe_clip = 3.5;
  o.clahe_tiles = 4;
  o.calibration = SomeCalibration();
  return o;
}

TEST(ImageJson, CalibrationRoundTrips) {
  const PinholeCalibration c = SomeCalibration();
  const nlohmann::json j = c.ToJson();
  for (const char* k :
       {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "width", "height", "fps"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_EQ(PinholeCalibration::FromJson(j), c);
  EXPECT_EQ(PinholeCalibration::FromJson(nlohmann::json::parse(j.dump())), c);
  EXPECT_EQ(PinholeCalibration::FromJson(nlohmann::json::object()), PinholeCalibration{});
  ExpectJsonError(
      [] {
        PinholeCalibration::FromJson({{"width", 800.5}});
      },
      {"calibration.width", "expected an integer"});
}

TEST(ImageJson, PreprocessRoundTripsEveryField) {
  const PreprocessOptions o = NonDefaultPreprocess();
  const PreprocessOptions d;  // every field differs from the default
  EXPECT_NE(o.max_long_side, d.max_long_side);
  EXPECT_NE(o.max_short_side, d.max_short_side);
  EXPECT_NE(o.allow_upscale, d.allow_upscale);
  EXPECT_NE(o.clahe, d.clahe);
  EXPECT_NE(o.clahe_clip, d.clahe_clip);
  EXPECT_NE(o.clahe_tiles, d.clahe_tiles);
  EXPECT_NE(o.calibration, d.calibration);
  const nlohmann::json j = o.ToJson();
  // The keys readers of artefacts use are still there, and the full calibration too.
  EXPECT_EQ(j.at("undistort"), true);
  EXPECT_EQ(j.at("tag"), o.Tag());
  EXPECT_EQ(j.at("calibration").at("fx"), 812.5);
  EXPECT_EQ(j.at("calibration").at("height"), 600);
  for (const nlohmann::json& in : {j, nlohmann::json::parse(j.dump())}) {
    const PreprocessOptions r = PreprocessOptions::FromJson(in);
    EXPECT_EQ(r, o);
    EXPECT_EQ(r.Tag(), o.Tag());
  }
  // Without a calibration, and with one that has no distortion (kept, yet no undistortion).
  PreprocessOptions none;
  EXPECT_TRUE(none.ToJson().at("calibration").is_null());
  EXPECT_EQ(PreprocessOptions::FromJson(none.ToJson()), none);
  PreprocessOptions pinhole;
  pinhole.calibration = PinholeCalibration{500, 500, 320, 240, 0, 0, 0, 0, 0, 640, 480, 10};
  EXPECT_EQ(pinhole.ToJson().at("undistort"), false);
  EXPECT_EQ(PreprocessOptions::FromJson(pinhole.ToJson()), pinhole);
  EXPECT_EQ(PreprocessOptions::FromJson(pinhole.ToJson()).Tag(), pinhole.Tag());
}

TEST(ImageJson, TagIsUnchanged) {
  // Artefacts already store these tags.
  EXPECT_EQ(PreprocessOptions{}.Tag(), "fit640x480");
  EXPECT_EQ(NonDefaultPreprocess().Tag(), "fit1024x768+up,clahe3.5/4,undistort");
}

TEST(ImageJson, PreprocessMissingKeysKeepDefaults) {
  EXPECT_EQ(PreprocessOptions::FromJson(nlohmann::json::object()), PreprocessOptions{});
  // JSON without "calibration" (as artefacts of undistortion-free runs hold) loads.
  nlohmann::json j = {{"max_long_side", 800}, {"undistort", false}, {"tag", "fit800x480"}};
  PreprocessOptions want;
  want.max_long_side = 800;
  EXPECT_EQ(PreprocessOptions::FromJson(j), want);
  // Unknown keys and the derived "tag" are ignored on input.
  j["future_option"] = {1, 2, 3};
  j["tag"] = "anything";
  EXPECT_EQ(PreprocessOptions::FromJson(j), want);
  // A calibration with only some keys keeps 0 for the others.
  const auto r = PreprocessOptions::FromJson({{"calibration", {{"fx", 100.0}, {"k1", -0.1}}}});
  ASSERT_TRUE(r.calibration.has_value());
  EXPECT_EQ(r.calibration->fx, 100.0);
  EXPECT_EQ(r.calibration->k1, -0.1);
  EXPECT_EQ(r.calibration->fy, 0.0);
  EXPECT_EQ(r.calibration->width, 0);
}

TEST(ImageJson, PreprocessWrongTypesNameTheField) {
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"max_long_side", "640"}});
      },
      {"preprocess.max_long_side", "expected an integer", "string \"640\""});
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"max_short_side", 479.5}});
      },
      {"preprocess.max_short_side", "expected an integer"});
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"max_long_side", 10000000000LL}});
      },
      {"preprocess.max_long_side", "expected an integer in [-2147483648, 2147483647]"});
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"allow_upscale", 1}});
      },
      {"preprocess.allow_upscale", "expected a boolean"});
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"clahe_clip", "2"}});
      },
      {"preprocess.clahe_clip", "expected a number"});
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"clahe_tiles", nullptr}});
      },
      {"preprocess.clahe_tiles", "expected an integer, got null"});
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"calibration", {1, 2}}});
      },
      {"preprocess.calibration", "expected a JSON object, got array"});
  ExpectJsonError(
      [] {
        PreprocessOptions::FromJson({{"calibration", {{"k2", true}}}});
      },
      {"preprocess.calibration.k2", "expected a number"});
  ExpectJsonError([] { PreprocessOptions::FromJson(nlohmann::json::array()); },
                  {"preprocess", "expected a JSON object"});
  // A number where a double is expected may be written as an integer.
  EXPECT_EQ(PreprocessOptions::FromJson({{"clahe_clip", 3}}).clahe_clip, 3.0);
}

TEST(ImageJson, PreprocessRefusesWhatCheckRefuses) {
  try {
    PreprocessOptions::FromJson({{"max_long_side", 8}});
    FAIL() << "expected an OptionError";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("preprocess.max_long_side must be in [16, 16384]"),
              std::string::npos)
        << e.what();
  }
}

TEST(ImageJson, PreprocessDerivedKeysAreIgnored) {
  // "undistort" true without a calibration cannot be restored: no calibration, and the tag
  // shows the difference to the stored one.
  const nlohmann::json j = {{"undistort", true}, {"tag", "fit640x480,undistort"}};
  const PreprocessOptions r = PreprocessOptions::FromJson(j);
  EXPECT_FALSE(r.calibration.has_value());
  EXPECT_NE(r.Tag(), j.at("tag"));
  // A wrong type in a derived key is not an error either.
  EXPECT_EQ(PreprocessOptions::FromJson({{"undistort", "yes"}, {"tag", 3}}), PreprocessOptions{});
}

// A 320x240 image of random grey blobs whose contrast around mid-grey is `amplitude`.
cv::Mat Blobs(double amplitude) {
  cv::RNG rng(5);
  cv::Mat g(240, 320, CV_32F, cv::Scalar(0));
  for (int i = 0; i < 300; ++i)
    cv::circle(g, {rng.uniform(0, 320), rng.uniform(0, 240)}, rng.uniform(2, 8),
               cv::Scalar(rng.uniform(-1.0, 1.0)), cv::FILLED);
  cv::Mat u8, bgr;
  g.convertTo(u8, CV_8U, amplitude, 128);
  cv::cvtColor(u8, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

TEST(ImageContrast, AutoEqualisesOnlyLowContrastImages) {
  const cv::Mat flat = Blobs(6), strong = Blobs(80);
  EXPECT_LT(LocalContrast(Preprocess(flat, {}).gray), 6.0);
  EXPECT_GT(LocalContrast(Preprocess(strong, {}).gray), 6.0);
  PreprocessOptions a;
  a.contrast = "auto";
  const PreparedImage pf = Preprocess(flat, a), ps = Preprocess(strong, a);
  EXPECT_TRUE(pf.clahe_applied);
  EXPECT_FALSE(ps.clahe_applied);
  EXPECT_GT(ps.local_contrast, a.contrast_auto_below);
  // Where it equalises, the result is that of contrast "clahe"; elsewhere that of "none".
  PreprocessOptions c;
  c.contrast = "clahe";
  EXPECT_EQ(cv::norm(pf.gray, Preprocess(flat, c).gray, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(ps.gray, Preprocess(strong, {}).gray, cv::NORM_INF), 0);
  EXPECT_FALSE(Preprocess(flat, {}).clahe_applied);
}

TEST(ImageContrast, OptionsTagsAndTheClaheAlias) {
  PreprocessOptions legacy;
  legacy.clahe = true;
  PreprocessOptions named;
  named.contrast = "clahe";
  EXPECT_EQ(legacy.ContrastMode(), "clahe");
  EXPECT_EQ(legacy.Tag(), named.Tag());  // one pixel recipe, one tag
  PreprocessOptions a;
  a.contrast = "auto";
  EXPECT_NE(a.Tag(), PreprocessOptions{}.Tag());
  EXPECT_EQ(PreprocessOptions::FromJson(a.ToJson()), a);
  EXPECT_EQ(PreprocessOptions::FromJson(a.ToJson()).Tag(), a.Tag());
  a.contrast = "sometimes";
  EXPECT_THROW(a.Check(), OptionError);
  a.contrast = "auto";
  a.contrast_auto_below = 0;
  EXPECT_THROW(a.Check(), OptionError);
}

}  // namespace
}  // namespace underloc
