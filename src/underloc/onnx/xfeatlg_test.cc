#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/geometry/homography.h"
#include "underloc/io/image.h"
#include "underloc/onnx/model_registry.h"
#include "underloc/onnx/register.h"
#include "underloc/onnx/xfeat.h"
#include "underloc/pipeline/registration.h"

namespace fs = std::filesystem;
using namespace underloc;
using namespace underloc::onnx;

namespace {

const fs::path kTestData = UNDERLOC_ONNX_TESTDATA;
const fs::path kShared = UNDERLOC_SHARED_DATA;

fs::path XFeatDir() { return kShared / "models" / "xfeat"; }

bool HaveRealXFeat() {
  return fs::exists(XFeatDir() / "xfeat_1024_640x360.onnx") &&
         fs::exists(XFeatDir() / "lighterglue_L3.onnx") &&
         fs::exists(kShared / "graf" / "img1.png");
}

PreparedImage Prepare(const fs::path& p) {
  PreprocessOptions o;  // 640 x 480 box: graf 800x640 -> 600x480
  return Preprocess(LoadImageBgr(p), o);
}

struct GrafResult {
  int matches = 0;
  int inliers = 0;
  double corner_error_px = 1e9;
};

GrafResult RunGraf(int n, const std::string& norm, const std::string& orientation, int k) {
  XFeatOptions xo;
  xo.model_dir = XFeatDir().string();
  xo.max_keypoints = k;
  xo.orientation = orientation;
  XFeatExtractor x(xo);
  LighterGlueOptions lo;
  lo.model_dir = XFeatDir().string();
  lo.keypoint_norm = norm;
  LighterGlueMatcher m(lo);
  const PreparedImage a = Prepare(kShared / "graf" / "img1.png");
  const PreparedImage b = Prepare(kShared / "graf" / ("img" + std::to_string(n) + ".png"));
  const LocalFeatures fa = x.Extract(a), fb = x.Extract(b);
  RegistrationOptions ro;
  ro.reprojection_over = "matches";
  const RegistrationResult r = RegisterFeatures(fa, fb, m, ro);
  GrafResult g;
  g.matches = r.num_matches;
  g.inliers = r.num_inliers;
  if (r.has_homography) {
    const cv::Matx33d Ht =
        ReadHomographyFile(kShared / "graf" / ("H1to" + std::to_string(n) + "p"));
    g.corner_error_px = MeanCornerError(r.H, Ht, a.frame.orig_width, a.frame.orig_height);
  }
  return g;
}

}  // namespace

TEST(InputMapping, TransposesLandscapeForPortraitInputAndMapsBackExactly) {
  const InputMapping m = InputMapping::Make(640, 480, 360, 640, "auto");
  EXPECT_TRUE(m.transposed);
  EXPECT_DOUBLE_EQ(m.sx, 360.0 / 480);
  EXPECT_DOUBLE_EQ(m.sy, 640.0 / 640);
  // Pixel-centre convention: the corner of the image maps to the corner.
  const cv::Point2d c = m.WorkingToInput({-0.5, -0.5});
  EXPECT_NEAR(c.x, -0.5, 1e-12);
  EXPECT_NEAR(c.y, -0.5, 1e-12);
  const cv::Point2d far = m.WorkingToInput({639.5, 479.5});
  EXPECT_NEAR(far.x, 359.5, 1e-12);
  EXPECT_NEAR(far.y, 639.5, 1e-12);
  // Working (x, y) = (100, 20) -> transposed (20, 100) -> input ((20.5)*0.75-0.5, 100).
  const cv::Point2d p = m.WorkingToInput({100, 20});
  EXPECT_NEAR(p.x, 20.5 * 0.75 - 0.5, 1e-12);
  EXPECT_NEAR(p.y, 100, 1e-12);
  const cv::Point2d back = m.InputToWorking(p);
  EXPECT_NEAR(back.x, 100, 1e-12);
  EXPECT_NEAR(back.y, 20, 1e-12);
  EXPECT_FALSE(InputMapping::Make(640, 480, 360, 640, "stretch").transposed);
  EXPECT_FALSE(InputMapping::Make(360, 640, 360, 640, "auto").transposed);
  EXPECT_THROW(InputMapping::Make(640, 480, 360, 640, "rotate"), OptionError);
}

TEST(InputMapping, ToInputTransposesPixels) {
  cv::Mat img(2, 3, CV_8UC3, cv::Scalar(0, 0, 0));
  img.at<cv::Vec3b>(0, 2) = cv::Vec3b(10, 20, 30);  // (x=2, y=0)
  const InputMapping m = InputMapping::Make(3, 2, 2, 3, "auto");
  const cv::Mat in = m.ToInput(img);
  ASSERT_EQ(in.cols, 2);
  ASSERT_EQ(in.rows, 3);
  EXPECT_EQ(in.at<cv::Vec3b>(2, 0), cv::Vec3b(10, 20, 30));  // transposed: (x=0, y=2)
}

TEST(BgrToNchw, RgbOrderScaleAndNormalisation) {
  cv::Mat img(1, 2, CV_8UC3);
  img.at<cv::Vec3b>(0, 0) = cv::Vec3b(255, 0, 51);  // B G R
  img.at<cv::Vec3b>(0, 1) = cv::Vec3b(0, 102, 0);
  const auto plain = BgrToNchw(img, true, nullptr, nullptr);
  ASSERT_EQ(plain.size(), 6u);
  EXPECT_FLOAT_EQ(plain[0], 51 / 255.f);   // R of pixel 0
  EXPECT_FLOAT_EQ(plain[1], 0.f);          // R of pixel 1
  EXPECT_FLOAT_EQ(plain[3], 102 / 255.f);  // G of pixel 1
  EXPECT_FLOAT_EQ(plain[4], 1.f);          // B of pixel 0
  const float mean[3] = {0.5f, 0.25f, 0.f}, sd[3] = {0.5f, 0.5f, 2.f};
  const auto n = BgrToNchw(img, false, mean, sd);  // BGR order
  EXPECT_FLOAT_EQ(n[0], (1.f - 0.5f) / 0.5f);
  EXPECT_FLOAT_EQ(n[3], (102 / 255.f - 0.25f) / 0.5f);
  EXPECT_FLOAT_EQ(n[4], (51 / 255.f) / 2.f);
}

TEST(NormalizeKeypoints, ThreeConventions) {
  const std::vector<cv::Point2f> k = {{0, 0}, {640, 480}, {320, 240}};
  const auto lg = NormalizeKeypoints(k, 640, 480, "lightglue");
  EXPECT_FLOAT_EQ(lg[0], -1.f);
  EXPECT_FLOAT_EQ(lg[1], -0.75f);
  EXPECT_FLOAT_EQ(lg[2], 1.f);
  EXPECT_FLOAT_EQ(lg[3], 0.75f);
  EXPECT_FLOAT_EQ(lg[4], 0.f);
  const auto c = NormalizeKeypoints(k, 640, 480, "corners");
  EXPECT_FLOAT_EQ(c[1], -1.f);
  EXPECT_FLOAT_EQ(c[3], 1.f);
  const auto none = NormalizeKeypoints(k, 640, 480, "none");
  EXPECT_FLOAT_EQ(none[2], 640.f);
  EXPECT_THROW(NormalizeKeypoints(k, 640, 480, "unit"), OptionError);
  EXPECT_THROW(NormalizeKeypoints(k, 0, 480, "lightglue"), Error);
}

TEST(XFeatOptions, Check) {
  XFeatOptions o;
  EXPECT_THROW(o.Check(), OptionError);  // no model
  o.model_dir = "/nonexistent";
  o.Check();
  o.max_keypoints = 3;
  EXPECT_THROW(o.Check(), OptionError);
  o.max_keypoints = 1024;
  o.session.threads = 0;
  EXPECT_THROW(o.Check(), OptionError);
  EXPECT_THROW(FindXFeatModel("/nonexistent", 1024), Error);
}

TEST(XFeatReal, GrafAccuracyWithLighterGlue) {
  if (!HaveRealXFeat()) GTEST_SKIP() << "needs " << XFeatDir() << " and ../shared/data/graf";
  for (int n : {2, 3}) {
    const GrafResult g = RunGraf(n, "lightglue", "stretch", 2048);
    std::cout << "graf1->graf" << n << ": matches " << g.matches << " inliers " << g.inliers
              << " mean corner error " << g.corner_error_px << " px\n";
    EXPECT_LT(g.corner_error_px, 2.0) << "graf1->graf" << n;
    EXPECT_GT(g.inliers, 50);
  }
}

TEST(XFeatReal, CompareConventions) {
  if (!HaveRealXFeat()) GTEST_SKIP() << "needs the real XFeat files";
  if (!std::getenv("UNDERLOC_ONNX_EXPLORE")) GTEST_SKIP() << "set UNDERLOC_ONNX_EXPLORE=1";
  for (const char* orient : {"auto", "stretch"})
    for (const char* norm : {"lightglue", "corners", "none"})
      for (int k : {1024, 2048})
        for (int n : {2, 3, 4}) {
          const GrafResult g = RunGraf(n, norm, orient, k);
          std::cout << orient << " " << norm << " k" << k << " graf1->" << n << ": matches "
                    << g.matches << " inliers " << g.inliers << " err " << g.corner_error_px
                    << "\n";
        }
}

// ---- small models with the real contracts (testdata_gen/make_test_models.py) ----------------

namespace {
#define NEED_TESTDATA()                                        \
  if (!fs::exists(kTestData / "xfeat" / "xfeat_4_40x64.onnx")) \
  GTEST_SKIP() << "test models missing (" << kTestData << "): install python3-onnx and rebuild"

// The constants baked into xfeat_4_40x64.onnx.
const float kFakeKpts[4][2] = {{0, 0}, {39, 63}, {10, 20}, {5.5f, 7.25f}};
const float kFakeScores[4] = {0.2f, 0.9f, 0.5f, 0.9f};

PreparedImage Blank(int w, int h) {
  PreparedImage p;
  p.bgr = cv::Mat(h, w, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::cvtColor(p.bgr, p.gray, cv::COLOR_BGR2GRAY);
  p.frame.orig_width = p.frame.work_width = w;
  p.frame.orig_height = p.frame.work_height = h;
  return p;
}
}  // namespace

TEST(XFeatFake, PicksModelFileByKeypointCount) {
  NEED_TESTDATA();
  const fs::path dir = kTestData / "xfeat";
  EXPECT_EQ(FindXFeatModel(dir, 4096).filename(), "xfeat_4_40x64.onnx");
  EXPECT_EQ(FindXFeatModel(dir, 4).filename(), "xfeat_4_40x64.onnx");
  EXPECT_EQ(FindXFeatModel(dir, 3).filename(), "xfeat_2_40x64.onnx");
  EXPECT_EQ(FindXFeatModel(dir, 1).filename(), "xfeat_2_40x64.onnx");
  EXPECT_THROW(FindXFeatModel(kTestData / "glue", 16), Error);
}

TEST(XFeatFake, KeypointsMappedToWorkingPixelsAndSortedByScore) {
  NEED_TESTDATA();
  XFeatOptions o;
  o.model_dir = (kTestData / "xfeat").string();
  o.orientation = "auto";
  XFeatExtractor x(o);
  EXPECT_EQ(x.input_width(), 40);
  EXPECT_EQ(x.input_height(), 64);
  // Landscape 128 x 80 working image: transposed to 80 x 128, then halved to 40 x 64.
  const LocalFeatures f = x.Extract(Blank(128, 80));
  ASSERT_EQ(f.size(), 4);
  EXPECT_EQ(f.type, "xfeat");
  EXPECT_EQ(f.frame.work_width, 128);
  const int order[4] = {1, 3, 2, 0};  // scores 0.9, 0.9 (stable), 0.5, 0.2
  for (int k = 0; k < 4; ++k) {
    const int i = order[k];
    // Graph resize 40 -> 32 columns: x_input = x_model + 0.5 (40/32 - 1) = x_model + 0.125.
    const double u = kFakeKpts[i][0] + 0.125, v = kFakeKpts[i][1];
    const double tx = (u + 0.5) / 0.5 - 0.5, ty = (v + 0.5) / 0.5 - 0.5;
    EXPECT_NEAR(f.keypoints[k].x, ty, 1e-4) << k;  // transposed back
    EXPECT_NEAR(f.keypoints[k].y, tx, 1e-4) << k;
    EXPECT_FLOAT_EQ(f.scores[k], kFakeScores[i]);
    for (int c = 0; c < 4; ++c) EXPECT_FLOAT_EQ(f.descriptors.at<float>(k, c), (4 * i + c) / 10.f);
  }
}

TEST(XFeatFake, StretchAndNoCorrection) {
  NEED_TESTDATA();
  XFeatOptions o;
  o.model_path = (kTestData / "xfeat" / "xfeat_4_40x64.onnx").string();
  o.resize_correction = false;
  XFeatExtractor x(o);
  const LocalFeatures f = x.Extract(Blank(80, 64));  // stretch: x halved, y as is
  ASSERT_EQ(f.size(), 4);
  EXPECT_NEAR(f.keypoints[0].x, (39 + 0.5) / 0.5 - 0.5, 1e-4);
  EXPECT_NEAR(f.keypoints[0].y, 63, 1e-4);
  EXPECT_NEAR(f.keypoints[1].x, (5.5 + 0.5) / 0.5 - 0.5, 1e-4);
  EXPECT_NEAR(f.keypoints[1].y, 7.25, 1e-4);
}

TEST(LighterGlueFake, NormalisesKeypointsAndMapsIndices) {
  NEED_TESTDATA();
  LighterGlueOptions o;
  o.model_dir = (kTestData / "glue").string();
  LighterGlueMatcher m(o);
  LocalFeatures a, b;
  a.type = b.type = "xfeat";
  a.frame.work_width = b.frame.work_width = 64;
  a.frame.work_height = b.frame.work_height = 48;
  a.keypoints = {{0, 0}, {64, 48}};
  b.keypoints = {{1, 1}, {2, 2}, {3, 3}};
  a.descriptors = cv::Mat::ones(2, 4, CV_32F);
  b.descriptors = cv::Mat::ones(3, 4, CV_32F);
  // The graph: matches [[0, 1], [1, 0]], scores = x_norm + y_norm + 10 of kpts0.
  auto r = m.Match(a, b);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].i0, 0);
  EXPECT_EQ(r[0].i1, 1);
  EXPECT_FLOAT_EQ(r[0].score, 10.f - 1.f - 0.75f);  // lightglue: (k - size/2) / (max/2)
  EXPECT_EQ(r[1].i0, 1);
  EXPECT_EQ(r[1].i1, 0);
  EXPECT_FLOAT_EQ(r[1].score, 10.f + 1.f + 0.75f);
  o.keypoint_norm = "corners";
  LighterGlueMatcher mc(o);
  r = mc.Match(a, b);
  EXPECT_FLOAT_EQ(r[0].score, 8.f);
  EXPECT_FLOAT_EQ(r[1].score, 12.f);
  // Empty side: no model run, no matches.
  LocalFeatures empty;
  empty.frame = a.frame;
  EXPECT_TRUE(m.Match(a, empty).empty());
  // Descriptor width must fit the model (4 here).
  b.descriptors = cv::Mat::ones(3, 8, CV_32F);
  EXPECT_THROW(m.Match(a, b), Error);
}

TEST(LighterGlueFake, OutOfRangeIndexIsAnError) {
  NEED_TESTDATA();
  LighterGlueOptions o;
  o.model_path = (kTestData / "bad" / "lighterglue_out_of_range.onnx").string();
  LighterGlueMatcher m(o);
  LocalFeatures a, b;
  a.frame.work_width = b.frame.work_width = 10;
  a.frame.work_height = b.frame.work_height = 10;
  a.keypoints = {{0, 0}, {1, 1}};
  b.keypoints = {{0, 0}, {1, 1}};
  a.descriptors = cv::Mat::ones(2, 4, CV_32F);
  b.descriptors = cv::Mat::ones(2, 4, CV_32F);
  EXPECT_THROW(m.Match(a, b), Error);
}

TEST(OnnxRegistry, RegistersXFeatAndLighterGlue) {
  NEED_TESTDATA();
  RegisterOnnxModels();
  RegisterOnnxModels();  // idempotent
  FeatureOptions fo;
  fo.type = "xfeat";
  fo.model_dir = (kTestData / "xfeat").string();
  auto x = CreateFeatureExtractor(fo);
  EXPECT_EQ(x->Name(), "xfeat");
  EXPECT_EQ(x->Extract(Blank(40, 64)).size(), 4);
  MatcherOptions mo;
  mo.type = "lighterglue";
  mo.model_dir = (kTestData / "glue").string();
  EXPECT_EQ(CreateMatcher(mo)->Name(), "lighterglue");
  mo.model_dir = (kTestData / "xfeat").string();  // no lighterglue*.onnx there
  EXPECT_THROW(CreateMatcher(mo), Error);
}

// ---- model identity in producer tags -----------------------------------------------------------

TEST(ModelFileId, FileNameAndSha256PrefixCachedByPathSizeAndTime) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "onnx" / "model_file_id";
  fs::remove_all(dir);
  fs::create_directories(dir / "sub");
  const fs::path p = dir / "sub" / "m.onnx";
  std::ofstream(p, std::ios::binary) << "abc";
  const std::string id = ModelFileId(p);
  EXPECT_EQ(id, "m.onnx@" + Sha256Hex("abc").substr(0, 16));  // no folder in it
  EXPECT_EQ(ModelFileId(p), id);
  // Another size: hashed again.
  std::ofstream(p, std::ios::binary | std::ios::app) << "d";
  EXPECT_EQ(ModelFileId(p), "m.onnx@" + Sha256Hex("abcd").substr(0, 16));
  // Same size, another modification time: hashed again.
  const auto t = fs::last_write_time(p);
  std::ofstream(p, std::ios::binary) << "abce";
  fs::last_write_time(p, t + std::chrono::seconds(2));
  EXPECT_EQ(ModelFileId(p), "m.onnx@" + Sha256Hex("abce").substr(0, 16));
  // The same content under another folder has the same identity (an index can move).
  fs::copy_file(p, dir / "m.onnx");
  EXPECT_EQ(ModelFileId(dir / "m.onnx"), ModelFileId(p));
  try {
    ModelFileId(dir / "missing.onnx");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.onnx"), std::string::npos) << e.what();
  }
}

TEST(XFeatFake, TagNamesTheModelFileAndItsSha256) {
  NEED_TESTDATA();
  const fs::path dir = kTestData / "xfeat";
  XFeatOptions o;
  o.model_path = (dir / "xfeat_4_40x64.onnx").string();
  const XFeatExtractor a(o), a2(o);
  o.model_path = (dir / "xfeat_2_40x64.onnx").string();
  const XFeatExtractor b(o);
  EXPECT_EQ(a.ModelId(),
            "xfeat_4_40x64.onnx@" + Sha256File(dir / "xfeat_4_40x64.onnx").substr(0, 16));
  EXPECT_EQ(a2.ModelId(), a.ModelId());  // same file, same tag
  EXPECT_NE(b.ModelId(), a.ModelId());   // another export, another tag
  FeatureOptions fo;
  fo.type = "xfeat";
  EXPECT_EQ(ExtractorTag(a, fo), "xfeat,n2048;model=" + a.ModelId());
  EXPECT_NE(ExtractorTag(a, fo), ExtractorTag(b, fo));
  EXPECT_NE(ExtractorTag(b, fo).find("xfeat_2_40x64.onnx@"), std::string::npos);
  // Through the registry: the file model_dir and max_keypoints pick (xfeat_4 for 2048).
  RegisterOnnxModels();
  fo.model_dir = dir.string();
  EXPECT_EQ(ExtractorTag(*CreateFeatureExtractor(fo), fo), ExtractorTag(a, fo));
}

TEST(LighterGlueFake, TagNamesTheModelFile) {
  NEED_TESTDATA();
  LighterGlueOptions o;
  o.model_path = (kTestData / "glue" / "lighterglue_fake.onnx").string();
  const LighterGlueMatcher a(o), a2(o);
  o.model_path = (kTestData / "bad" / "lighterglue_out_of_range.onnx").string();
  const LighterGlueMatcher b(o);
  EXPECT_EQ(a.ModelId().rfind("lighterglue_fake.onnx@", 0), 0u) << a.ModelId();
  EXPECT_EQ(a2.ModelId(), a.ModelId());
  EXPECT_NE(b.ModelId(), a.ModelId());
  MatcherOptions mo;
  mo.type = "lighterglue";
  EXPECT_EQ(MatcherTag(a, mo), mo.Tag() + ";model=" + a.ModelId());
}

TEST(XFeatReal, DeterministicAcrossRuns) {
  if (!HaveRealXFeat()) GTEST_SKIP() << "needs the real XFeat files";
  XFeatOptions xo;
  xo.model_dir = XFeatDir().string();
  xo.max_keypoints = 1024;
  const PreparedImage a = Prepare(kShared / "graf" / "img1.png");
  const PreparedImage b = Prepare(kShared / "graf" / "img3.png");
  XFeatExtractor x1(xo), x2(xo);
  const LocalFeatures f1 = x1.Extract(a), f2 = x2.Extract(a), f3 = x1.Extract(a);
  ASSERT_EQ(f1.size(), f2.size());
  ASSERT_EQ(f1.size(), f3.size());
  EXPECT_EQ(f1.size(), 1024);
  for (int k = 0; k < f1.size(); ++k) {
    EXPECT_EQ(f1.keypoints[k], f2.keypoints[k]);
    EXPECT_EQ(f1.keypoints[k], f3.keypoints[k]);
  }
  EXPECT_EQ(cv::norm(f1.descriptors, f2.descriptors, cv::NORM_INF), 0.0);
  LighterGlueOptions lo;
  lo.model_dir = XFeatDir().string();
  LighterGlueMatcher m(lo);
  const LocalFeatures fb = x1.Extract(b);
  const auto m1 = m.Match(f1, fb), m2 = m.Match(f1, fb);
  ASSERT_EQ(m1.size(), m2.size());
  for (size_t k = 0; k < m1.size(); ++k) {
    EXPECT_EQ(m1[k].i0, m2[k].i0);
    EXPECT_EQ(m1[k].i1, m2[k].i1);
    EXPECT_EQ(m1[k].score, m2[k].score);
  }
  // Descriptors are unit length; keypoints inside the working image.
  for (int k = 0; k < f1.size(); ++k) {
    EXPECT_NEAR(cv::norm(f1.descriptors.row(k)), 1.0, 1e-4);
    EXPECT_GE(f1.keypoints[k].x, -0.5f);
    EXPECT_LE(f1.keypoints[k].x, a.frame.work_width - 0.5f);
    EXPECT_GE(f1.keypoints[k].y, -0.5f);
    EXPECT_LE(f1.keypoints[k].y, a.frame.work_height - 0.5f);
  }
}

// Timing, printed only (no assertion): UNDERLOC_ONNX_BENCH=1 onnx_xfeatlg_test
// --gtest_filter=*Speed*
TEST(XFeatReal, Speed) {
  if (!HaveRealXFeat()) GTEST_SKIP() << "needs the real XFeat files";
  if (!std::getenv("UNDERLOC_ONNX_BENCH")) GTEST_SKIP() << "set UNDERLOC_ONNX_BENCH=1";
  const PreparedImage a = Prepare(kShared / "graf" / "img1.png");
  const PreparedImage b = Prepare(kShared / "graf" / "img3.png");
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const bool spin = !std::getenv("UNDERLOC_ONNX_NOSPIN");
  for (int threads : {1, 2}) {
    for (int k : {1024, 2048}) {
      XFeatOptions xo;
      xo.model_dir = XFeatDir().string();
      xo.max_keypoints = k;
      xo.session.threads = threads;
      xo.session.spin = spin;
      XFeatExtractor x(xo);
      LighterGlueOptions lo;
      lo.model_dir = XFeatDir().string();
      lo.session.threads = threads;
      lo.session.spin = spin;
      LighterGlueMatcher m(lo);
      LocalFeatures fa = x.Extract(a), fb = x.Extract(b);  // warm-up
      m.Match(fa, fb);
      std::vector<double> te, tm;
      size_t nm = 0;
      for (int r = 0; r < 10; ++r) {
        auto t0 = std::chrono::steady_clock::now();
        fa = x.Extract(a);
        auto t1 = std::chrono::steady_clock::now();
        nm = m.Match(fa, fb).size();
        auto t2 = std::chrono::steady_clock::now();
        te.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
        tm.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
      }
      std::cout << "threads " << threads << (spin ? " spin" : " nospin") << " xfeat top-" << k
                << " (" << fa.size() << " kp, input 360x640 from 600x480): extract median "
                << median(te) << " ms; lighterglue " << fa.size() << "x" << fb.size() << " kp -> "
                << nm << " matches: median " << median(tm) << " ms\n";
    }
  }
}
