#include "underloc/report/plot.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/report/markdown.h"

namespace underloc::report {
namespace {
namespace fs = std::filesystem;

fs::path Dir() {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "report_plot";
  fs::create_directories(d);
  return d;
}

cv::Mat DecodePng(const std::string& png) {
  std::vector<uchar> buf(png.begin(), png.end());
  return cv::imdecode(buf, cv::IMREAD_COLOR);
}

// Pixels close to an RGB colour.
int CountColor(const cv::Mat& bgr, double r, double g, double b) {
  int n = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(y, x);
      if (std::abs(p[2] - r * 255) < 40 && std::abs(p[1] - g * 255) < 40 &&
          std::abs(p[0] - b * 255) < 40) {
        ++n;
      }
    }
  }
  return n;
}

TEST(Plot, NiceTicks) {
  EXPECT_EQ(NiceTicks(0, 1, 6), (std::vector<double>{0, 0.2, 0.4, 0.6000000000000001, 0.8, 1}));
  EXPECT_EQ(NiceTicks(0, 100, 6), (std::vector<double>{0, 20, 40, 60, 80, 100}));
  EXPECT_EQ(NiceTicks(-3, 7, 6), (std::vector<double>{-2, 0, 2, 4, 6}));
  EXPECT_TRUE(NiceTicks(1, 1).empty());
}

TEST(Plot, PngAndSvgAreValidAndShowTheData) {
  Series a{"method A", {1, 5, 10, 20}, {0.2, 0.5, 0.6, 0.7}, SeriesStyle::kLineMarkers};
  a.color = Color{1, 0, 0, 1};
  Series b{"method B", {1, 5, 10, 20}, {0.1, 0.2, 0.3, 0.4}, SeriesStyle::kLine};
  b.dashed = true;
  PlotOptions o;
  o.title = "Recall@K";
  o.x_label = "K";
  o.y_label = "Recall@K (%)";
  o.y_scale = 100;
  o.log_x = true;
  const std::string png = RenderPlotPng({a, b}, o);
  ASSERT_GT(png.size(), 1000u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  const cv::Mat img = DecodePng(png);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 800);
  EXPECT_EQ(img.rows, 560);
  EXPECT_GT(CountColor(img, 1, 0, 0), 200);  // the red series is drawn
  const std::string svg = RenderPlotSvg({a, b}, o);
  EXPECT_NE(svg.find("<svg"), std::string::npos);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  EXPECT_NE(svg.find("800"), std::string::npos);
  const auto files = WritePlot(Dir() / "recall", {a, b}, o);
  ASSERT_EQ(files.size(), 2u);
  EXPECT_GT(fs::file_size(Dir() / "recall.png"), 1000u);
  EXPECT_GT(fs::file_size(Dir() / "recall.svg"), 1000u);
  // Empty data still makes a valid (empty) plot.
  EXPECT_FALSE(DecodePng(RenderPlotPng({}, PlotOptions{})).empty());
}

TEST(Plot, BadInputThrows) {
  EXPECT_THROW(RenderPlotPng({Series{"x", {1, 2}, {1}}}, {}), Error);
  PlotOptions o;
  o.width_px = 10;
  EXPECT_THROW(RenderPlotPng({}, o), OptionError);
  o = {};
  o.x_min = 2;
  o.x_max = 1;
  EXPECT_THROW(RenderPlotSvg({}, o), OptionError);
  EXPECT_THROW(WriteTrajectoryMap(Dir() / "bad", {{0, 0}}, {{1, 1}}, {{3, 0, true}}, ""), Error);
  EXPECT_THROW(WriteTrajectoryMap(Dir() / "bad", {{0, 0}}, {{1, 1}}, {{0, 5, true}}, ""), Error);
}

TEST(Plot, ConveniencePlotsAndTrajectoryMap) {
  WriteRecallAtKPlot(Dir() / "rk", {{"A", {1, 5, 10}, {0.3, 0.5, 0.6}}}, "title");
  WritePrPlot(Dir() / "pr", {{"A", {0.1, 0.5}, {1.0, 0.4}}}, "title");
  // UTM-sized coordinates: shown relative to a round origin.
  std::vector<MapPoint> db, q;
  for (int i = 0; i < 50; ++i) db.push_back({692230.0 + i, 4796468.0 + 0.5 * i});
  for (int i = 0; i < 10; ++i) q.push_back({692230.0 + 5 * i, 4796470.0});
  std::vector<MapMatch> m;
  for (std::size_t i = 0; i < q.size(); ++i) m.push_back({i, static_cast<int>(i * 5), i % 2 == 0});
  m.back().db = -1;
  WriteTrajectoryMap(Dir() / "map", db, q, m, "map");
  const cv::Mat img = cv::imread((Dir() / "map.png").string());
  ASSERT_FALSE(img.empty());
  EXPECT_GT(CountColor(img, kTrueGreen.r, kTrueGreen.g, kTrueGreen.b), 30);
  EXPECT_GT(CountColor(img, kFalseRed.r, kFalseRed.g, kFalseRed.b), 30);
  EXPECT_GT(fs::file_size(Dir() / "map.svg"), 1000u);
}

TEST(Markdown, TableAndFormatting) {
  MarkdownTable t;
  t.header = {"Method", "R@1 (%)"};
  t.rows = {{"MegaLoc", FormatPercent(0.337)}, {"a|b", FormatPercent(std::nan(""))}};
  EXPECT_EQ(
      t.ToString(),
      "| Method | R@1 (%) |\n| :--- | ---: |\n| MegaLoc | 33.7 |\n| a\\|b | \xE2\x80\x93 |\n");
  t.rows.push_back({"short"});
  EXPECT_THROW(t.ToString(), Error);
  EXPECT_EQ(FormatFixed(49.04, 1), "49.0");
}

}  // namespace
}  // namespace underloc::report
