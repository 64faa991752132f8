#include "underloc/onnx/superpoint.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "underloc/core/error.h"
#include "underloc/onnx/model_registry.h"
#include "underloc/onnx/xfeat.h"

namespace fs = std::filesystem;
using namespace underloc;
using namespace underloc::onnx;

namespace {
const fs::path kData = UNDERLOC_ONNX_TESTDATA;
#define NEED_TESTDATA()                                            \
  if (!fs::exists(kData / "superpoint" / "superpoint_dense.onnx")) \
  GTEST_SKIP() << "test models missing (" << kData << "): install python3-onnx and rebuild"

PreparedImage Gray(const cv::Mat& g) {
  PreparedImage p;
  p.gray = g;
  cv::Mat planes[3] = {g, g, g};
  cv::merge(planes, 3, p.bgr);
  p.frame.orig_width = p.frame.work_width = g.cols;
  p.frame.orig_height = p.frame.work_height = g.rows;
  return p;
}

// The message of the Error `f` throws; empty (and a test failure) when it throws none.
template <class F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an Error";
  return {};
}

// LightGlue features with a frame, for the matcher tests.
LocalFeatures Feats(std::vector<cv::Point2f> k, int w, int h, int d = 4) {
  LocalFeatures f;
  f.type = "superpoint";
  f.keypoints = std::move(k);
  f.scores.assign(f.keypoints.size(), 1.f);
  f.descriptors = cv::Mat::ones(static_cast<int>(f.keypoints.size()), d, CV_32F);
  f.frame.orig_width = f.frame.work_width = w;
  f.frame.orig_height = f.frame.work_height = h;
  return f;
}
}  // namespace

TEST(SimpleNms, KeepsMaximaAndReadmitsOutsideSuppressedZone) {
  cv::Mat s = cv::Mat::zeros(5, 12, CV_32F);
  s.at<float>(2, 0) = 1.0f;  // A
  s.at<float>(2, 2) = 0.9f;  // B: within radius 2 of A -> suppressed
  s.at<float>(2, 4) = 0.8f;  // C: not a max at first (B is near), re-admitted once B is gone
  s.at<float>(2, 9) = 0.3f;  // D: isolated
  const cv::Mat out = SimpleNms(s, 2);
  EXPECT_FLOAT_EQ(out.at<float>(2, 0), 1.0f);
  EXPECT_FLOAT_EQ(out.at<float>(2, 2), 0.0f);
  EXPECT_FLOAT_EQ(out.at<float>(2, 4), 0.8f);
  EXPECT_FLOAT_EQ(out.at<float>(2, 9), 0.3f);
  EXPECT_THROW(SimpleNms(cv::Mat::zeros(3, 3, CV_8U), 2), Error);
}

TEST(DetectKeypoints, BorderThresholdTopKAndOrder) {
  cv::Mat s = cv::Mat::zeros(20, 20, CV_32F);
  s.at<float>(2, 10) = 0.9f;     // inside the 4-px border: dropped
  s.at<float>(10, 10) = 0.5f;    // kept
  s.at<float>(10, 18) = 0.7f;    // x = 18 >= 20 - 4: dropped
  s.at<float>(15, 5) = 0.5f;     // tie with (10, 10): row-major order after it
  s.at<float>(5, 15) = 0.0005f;  // not strictly above the threshold
  s.at<float>(5, 5) = 0.6f;
  SuperPointPostOptions o;
  const Detections d = DetectKeypoints(s, o);
  ASSERT_EQ(d.keypoints.size(), 3u);
  EXPECT_EQ(d.keypoints[0], cv::Point2f(5, 5));
  EXPECT_EQ(d.keypoints[1], cv::Point2f(10, 10));
  EXPECT_EQ(d.keypoints[2], cv::Point2f(5, 15));
  EXPECT_FLOAT_EQ(d.scores[0], 0.6f);
  o.max_keypoints = 1;
  EXPECT_EQ(DetectKeypoints(s, o).keypoints.size(), 1u);
  o.max_keypoints = 0;
  EXPECT_THROW(DetectKeypoints(s, o), OptionError);
}

TEST(HeatmapFromLogits, SoftmaxDropsDustbinAndDepthToSpace) {
  std::vector<float> logits(65, 0.f);  // hc = wc = 1
  logits[9] = std::log(2.f);           // channel 9 = (dy 1, dx 1)
  const cv::Mat h = HeatmapFromLogits(logits.data(), 1, 1);
  ASSERT_EQ(h.rows, 8);
  ASSERT_EQ(h.cols, 8);
  EXPECT_NEAR(h.at<float>(1, 1), 2.0 / 66, 1e-7);
  EXPECT_NEAR(h.at<float>(0, 0), 1.0 / 66, 1e-7);
  EXPECT_NEAR(h.at<float>(7, 7), 1.0 / 66, 1e-7);
  EXPECT_NEAR(cv::sum(h)[0], 65.0 / 66, 1e-6);  // the dustbin's 1/66 is gone
}

TEST(SampleDescriptors, BilinearAlignCornersAndL2) {
  // D = 2 map of hc = 2, wc = 4 cells: channel 0 = 1 + x + 10 y, channel 1 = 1.
  const int hc = 2, wc = 4;
  std::vector<float> map(2 * hc * wc);
  for (int y = 0; y < hc; ++y)
    for (int x = 0; x < wc; ++x) {
      map[y * wc + x] = 1.f + x + 10.f * y;
      map[hc * wc + y * wc + x] = 1.f;
    }
  // x = 3.5 -> cell 0 (= (k - s/2 + 0.5) / (w s - s/2 - 0.5) (w - 1)); x = 31 -> cell 3.
  // y = 3.5 -> row 0; y = 15 -> row 1 (den 11.5).
  const double half_cell_x = 27.5 / 3 / 2;  // moves ix by 0.5
  const std::vector<cv::Point2f> k = {
      {3.5f, 3.5f}, {31.f, 15.f}, {static_cast<float>(3.5 + half_cell_x), 3.5f}, {-100.f, -100.f}};
  const cv::Mat d = SampleDescriptors(map.data(), 2, hc, wc, k, 8);
  ASSERT_EQ(d.rows, 4);
  auto expect = [&](int row, double a, double b) {
    const double n = std::sqrt(a * a + b * b);
    EXPECT_NEAR(d.at<float>(row, 0), a / n, 1e-5) << row;
    EXPECT_NEAR(d.at<float>(row, 1), b / n, 1e-5) << row;
  };
  expect(0, 1, 1);
  expect(1, 14, 1);
  expect(2, 1.5, 1);
  EXPECT_EQ(d.at<float>(3, 0), 0.f);  // outside: zero padding, zero vector
  EXPECT_EQ(d.at<float>(3, 1), 0.f);
}

TEST(SuperPointFake, DenseHeatmapPostProcessing) {
  NEED_TESTDATA();
  cv::Mat g = cv::Mat::zeros(24, 32, CV_8U);
  g.at<uchar>(12, 10) = 255;
  g.at<uchar>(5, 20) = 128;
  SuperPointOptions o;
  o.model_path = (kData / "superpoint" / "superpoint_dense.onnx").string();
  SuperPointExtractor sp(o);
  EXPECT_EQ(sp.layout(), SuperPointExtractor::Layout::kDenseHeatmap);
  const LocalFeatures f = sp.Extract(Gray(g));
  ASSERT_EQ(f.size(), 2);
  EXPECT_EQ(f.keypoints[0], cv::Point2f(10, 12));
  EXPECT_EQ(f.keypoints[1], cv::Point2f(20, 5));
  EXPECT_FLOAT_EQ(f.scores[0], 1.f);
  EXPECT_FLOAT_EQ(f.scores[1], 128 / 255.f);
  // descriptors = [avgpool8, 1 - avgpool8] sampled at the keypoints, L2-normalised.
  std::vector<float> map(2 * 3 * 4);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) {
      const float a = static_cast<float>(cv::mean(g(cv::Rect(8 * x, 8 * y, 8, 8)))[0] / 255.0);
      map[y * 4 + x] = a;
      map[12 + y * 4 + x] = 1 - a;
    }
  const cv::Mat want = SampleDescriptors(map.data(), 2, 3, 4, f.keypoints, 8);
  EXPECT_LT(cv::norm(f.descriptors, want, cv::NORM_INF), 1e-5);
  EXPECT_NEAR(cv::norm(f.descriptors.row(0)), 1.0, 1e-5);
}

TEST(SuperPointFake, DenseLogitsPostProcessing) {
  NEED_TESTDATA();
  cv::Mat g = cv::Mat::zeros(24, 32, CV_8U);
  g.at<uchar>(12, 10) = 255;
  SuperPointOptions o;
  o.model_path = (kData / "superpoint" / "superpoint_logits.onnx").string();
  SuperPointExtractor sp(o);
  EXPECT_EQ(sp.layout(), SuperPointExtractor::Layout::kDenseLogits);
  const LocalFeatures f = sp.Extract(Gray(g));
  ASSERT_GE(f.size(), 1);
  EXPECT_EQ(f.keypoints[0], cv::Point2f(10, 12));
  EXPECT_NEAR(f.scores[0], std::exp(1.0) / (std::exp(1.0) + 64), 1e-6);
  for (int k = 1; k < f.size(); ++k) EXPECT_LT(f.scores[k], f.scores[0]);
}

TEST(SuperPointFake, SparseOutputsResizeAndSort) {
  NEED_TESTDATA();
  SuperPointOptions o;
  o.model_dir = (kData / "superpoint").string();
  o.model_path = (kData / "superpoint" / "superpoint_sparse.onnx").string();
  o.resize_long_side = 32;  // 16 x 8 working -> 32 x 16 input
  SuperPointExtractor sp(o);
  EXPECT_EQ(sp.layout(), SuperPointExtractor::Layout::kSparse);
  const LocalFeatures f = sp.Extract(Gray(cv::Mat::zeros(8, 16, CV_8U)));
  ASSERT_EQ(f.size(), 3);
  // Scores 0.1, 0.7, 0.4 -> order 1, 2, 0; keypoints (15,7), (8,0), (4,4) in input pixels.
  auto w = [](double u) { return (u + 0.5) / 2 - 0.5; };
  EXPECT_FLOAT_EQ(f.keypoints[0].x, w(15));
  EXPECT_FLOAT_EQ(f.keypoints[0].y, w(7));
  EXPECT_FLOAT_EQ(f.keypoints[1].x, w(8));
  EXPECT_FLOAT_EQ(f.keypoints[2].y, w(4));
  EXPECT_FLOAT_EQ(f.scores[0], 0.7f);
  EXPECT_FLOAT_EQ(f.descriptors.at<float>(0, 1), 1.f);  // row 1 of eye(3, 4)
  EXPECT_FLOAT_EQ(f.descriptors.at<float>(2, 0), 1.f);
}

TEST(SuperPointFake, WrongModelFitsNoContract) {
  NEED_TESTDATA();
  SuperPointOptions o;
  o.model_path = (kData / "glue" / "lighterglue_fake.onnx").string();
  const std::string m = ErrorOf([&] { SuperPointExtractor sp(o); });
  EXPECT_NE(m.find("fits no SuperPoint contract"), std::string::npos) << m;
  EXPECT_NE(m.find("lighterglue_fake.onnx"), std::string::npos) << m;
  EXPECT_NE(m.find("no input named 'image'"), std::string::npos) << m;
}

TEST(LightGlueFake, LegacyLayout) {
  NEED_TESTDATA();
  LightGlueOptions o;
  o.model_path = (kData / "glue" / "lightglue_legacy.onnx").string();
  LightGlueMatcher m(o);
  EXPECT_EQ(m.layout(), LightGlueMatcher::Layout::kLightGlueOnnx);
  const auto r = m.Match(Feats({{0, 0}, {64, 48}}, 64, 48), Feats({{1, 1}, {2, 2}}, 64, 48));
  // matches0 rows [[1, 0], [0, 1]], mscores0 row k = x + y of normalised kpts0[k] + 10; the
  // result is sorted by i0, so row 1 comes first.
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].i0, 0);
  EXPECT_EQ(r[0].i1, 1);
  EXPECT_FLOAT_EQ(r[0].score, 11.75f);
  EXPECT_EQ(r[1].i1, 0);
  EXPECT_FLOAT_EQ(r[1].score, 10.f - 1.75f);
}

TEST(LightGlueFake, ColmapLayoutPerKeypointMatchesAndImageSize) {
  NEED_TESTDATA();
  LightGlueOptions o;
  o.model_dir = (kData / "glue").string();
  o.model_path = (kData / "glue" / "lightglue_colmap.onnx").string();
  LightGlueMatcher m(o);
  EXPECT_EQ(m.layout(), LightGlueMatcher::Layout::kColmap);
  // matches0 = floor(raw x of kpts0): 1, -1 (unmatched), 0; mscores0 = image width / 1000.
  const auto r =
      m.Match(Feats({{1, 5}, {-1, 7}, {0, 9}}, 640, 480), Feats({{1, 1}, {2, 2}}, 320, 240));
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].i0, 0);
  EXPECT_EQ(r[0].i1, 1);
  EXPECT_FLOAT_EQ(r[0].score, 0.64f);
  EXPECT_EQ(r[1].i0, 2);
  EXPECT_EQ(r[1].i1, 0);
  // An index beyond the second image is an error.
  EXPECT_THROW(m.Match(Feats({{5, 5}}, 640, 480), Feats({{1, 1}}, 640, 480)), Error);
}

TEST(LightGlueFake, EndToEndPairLayout) {
  NEED_TESTDATA();
  LightGlueEndToEnd e2e(kData / "glue" / "superpoint_lightglue_e2e.onnx", 0, 0);
  const cv::Mat img = cv::Mat::zeros(32, 48, CV_8U);  // -> 24 x 16 input, factor 0.5
  const auto r = e2e.MatchPairs({img, img}, {img, img});
  ASSERT_EQ(r.size(), 2u);
  for (const auto& p : r) {
    ASSERT_EQ(p.keypoints0.size(), 2u);
    EXPECT_FLOAT_EQ(p.keypoints0[0].x, 0.5f);
    EXPECT_FLOAT_EQ(p.keypoints1[1].x, 46.5f);
    EXPECT_FLOAT_EQ(p.keypoints1[1].y, 30.5f);  // (15 + 0.5) / 0.5 - 0.5
    ASSERT_EQ(p.matches.size(), 1u);
  }
  EXPECT_EQ(r[0].matches[0].i0, 0);
  EXPECT_EQ(r[0].matches[0].i1, 1);
  EXPECT_FLOAT_EQ(r[0].matches[0].score, 0.5f);
  EXPECT_EQ(r[1].matches[0].i0, 1);
  EXPECT_EQ(r[1].matches[0].i1, 0);
  EXPECT_FLOAT_EQ(r[1].matches[0].score, 0.7f);
  EXPECT_THROW(e2e.MatchPairs({img}, {}), Error);
}

TEST(SuperPointFake, TagNamesTheModelFileAndItsSha256) {
  NEED_TESTDATA();
  const fs::path dense = kData / "superpoint" / "superpoint_dense.onnx";
  SuperPointOptions o;
  o.model_path = dense.string();
  const SuperPointExtractor a(o), a2(o);
  o.model_path = (kData / "superpoint" / "superpoint_logits.onnx").string();
  const SuperPointExtractor b(o);
  EXPECT_EQ(a.ModelId(), "superpoint_dense.onnx@" + Sha256File(dense).substr(0, 16));
  EXPECT_EQ(a2.ModelId(), a.ModelId());
  EXPECT_NE(b.ModelId(), a.ModelId());
  FeatureOptions fo;
  fo.type = "superpoint";
  EXPECT_EQ(ExtractorTag(a, fo), "superpoint,n2048;model=" + a.ModelId());
  EXPECT_NE(ExtractorTag(b, fo), ExtractorTag(a, fo));
  EXPECT_NE(ExtractorTag(b, fo).find("superpoint_logits.onnx@"), std::string::npos);
}

TEST(LightGlueFake, TagNamesTheModelFile) {
  NEED_TESTDATA();
  LightGlueOptions o;
  o.model_path = (kData / "glue" / "lightglue_legacy.onnx").string();
  const LightGlueMatcher a(o);
  o.model_path = (kData / "glue" / "lightglue_colmap.onnx").string();
  const LightGlueMatcher b(o);
  EXPECT_EQ(a.ModelId().rfind("lightglue_legacy.onnx@", 0), 0u) << a.ModelId();
  EXPECT_NE(b.ModelId(), a.ModelId());
  MatcherOptions mo;
  mo.type = "lightglue";
  EXPECT_EQ(MatcherTag(b, mo), mo.Tag() + ";model=" + b.ModelId());
}

TEST(GlueMatcher, LayoutComesFromTheFileNotTheMatcherName) {
  NEED_TESTDATA();
  LightGlueOptions o;
  o.model_path = (kData / "glue" / "lighterglue_fake.onnx").string();
  const LightGlueMatcher lg(o);
  const LighterGlueMatcher lighter(o);
  EXPECT_EQ(lg.layout(), GlueMatcher::Layout::kLighterGlue);
  EXPECT_EQ(lighter.layout(), GlueMatcher::Layout::kLighterGlue);
  EXPECT_EQ(lg.Name(), "lightglue");
  EXPECT_EQ(lighter.Name(), "lighterglue");
  const LocalFeatures a = Feats({{0, 0}, {64, 48}}, 64, 48), b = Feats({{1, 1}, {2, 2}}, 64, 48);
  const auto r = lg.Match(a, b), r2 = lighter.Match(a, b);
  ASSERT_EQ(r.size(), 2u);
  ASSERT_EQ(r2.size(), 2u);
  for (size_t k = 0; k < r.size(); ++k) {
    EXPECT_EQ(r[k].i0, r2[k].i0);
    EXPECT_EQ(r[k].i1, r2[k].i1);
    EXPECT_EQ(r[k].score, r2[k].score);
  }
  o.model_path = (kData / "glue" / "lightglue_legacy.onnx").string();
  EXPECT_EQ(LighterGlueMatcher(o).layout(), GlueMatcher::Layout::kLightGlueOnnx);
  o.model_path = (kData / "glue" / "lightglue_colmap.onnx").string();
  EXPECT_EQ(LighterGlueMatcher(o).layout(), GlueMatcher::Layout::kColmap);
  // Descriptor widths must agree with each other and with the model (4 here).
  EXPECT_THROW(lg.Match(Feats({{0, 0}}, 64, 48, 8), Feats({{1, 1}}, 64, 48, 8)), Error);
  EXPECT_THROW(lg.Match(Feats({{0, 0}}, 64, 48, 4), Feats({{1, 1}}, 64, 48, 8)), Error);
  // A graph with neither matches nor matches0 names the file and both layouts.
  o.model_path = (kData / "superpoint" / "superpoint_dense.onnx").string();
  const std::string m = ErrorOf([&] { LightGlueMatcher lgm(o); });
  EXPECT_NE(m.find("superpoint_dense.onnx"), std::string::npos) << m;
  EXPECT_NE(m.find("matches0"), std::string::npos) << m;
  EXPECT_NE(m.find("LighterGlue"), std::string::npos) << m;
}

TEST(SuperPointOptions, Check) {
  SuperPointOptions o;
  EXPECT_THROW(o.Check(), OptionError);
  o.model_dir = "x";
  o.Check();
  o.resize_long_side = 5;
  EXPECT_THROW(o.Check(), OptionError);
  o.resize_long_side = 0;
  o.post.nms_radius = -1;
  EXPECT_THROW(o.Check(), OptionError);
  LightGlueOptions l;
  l.model_dir = "x";
  l.keypoint_norm = "weird";
  EXPECT_THROW(l.Check(), OptionError);
}
