#include "underloc/io/image.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "underloc/core/error.h"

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

}  // namespace
}  // namespace underloc
