#include "underloc/report/html.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "underloc/core/fs.h"
#include "underloc/report/browser_check.h"

namespace underloc::report {
namespace {
namespace fs = std::filesystem;

TEST(Html, Base64AndEscapingByTheBook) {
  // RFC 4648 section 10 test vectors.
  EXPECT_EQ(Base64(""), "");
  EXPECT_EQ(Base64("f"), "Zg==");
  EXPECT_EQ(Base64("fo"), "Zm8=");
  EXPECT_EQ(Base64("foo"), "Zm9v");
  EXPECT_EQ(Base64("foob"), "Zm9vYg==");
  EXPECT_EQ(Base64("fooba"), "Zm9vYmE=");
  EXPECT_EQ(Base64("foobar"), "Zm9vYmFy");
  EXPECT_EQ(HtmlEscape("<a href=\"x\">&'</a>"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;&lt;/a&gt;");
}

TEST(Html, MarkdownSubsetBecomesHtml) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "report" / "html_md";
  fs::create_directories(dir);
  cv::Mat plot(20, 30, CV_8UC3, cv::Scalar(10, 200, 30));
  std::vector<uchar> buf;
  cv::imencode(".png", plot, buf);
  WriteFileAtomic(dir / "plot.png", std::string(buf.begin(), buf.end()));
  HtmlReport r("T <1>");
  r.Markdown(
      "# Title\n\nSome `code` and **bold** text\ncontinued.\n\n| a | b \\| c |\n| :--- | ---: |\n"
      "| x | 1.5 |\n\n- one\n- two\n\n![Plot](plot.png)\n![Gone](missing.png)\n",
      dir);
  const std::string h = r.Render();
  EXPECT_NE(h.find("<title>T &lt;1&gt;</title>"), std::string::npos);
  EXPECT_NE(h.find("<h1>Title</h1>"), std::string::npos);
  EXPECT_NE(h.find("<code>code</code>"), std::string::npos);
  EXPECT_NE(h.find("<b>bold</b> text continued."), std::string::npos);
  EXPECT_NE(h.find("<th>b | c</th>"), std::string::npos);
  EXPECT_NE(h.find("<td class=\"num\">1.5</td>"), std::string::npos);
  EXPECT_NE(h.find("<li>two</li>"), std::string::npos);
  EXPECT_NE(h.find("data:image/png;base64," + Base64(ReadFileToString(dir / "plot.png"))),
            std::string::npos);
  EXPECT_NE(h.find("missing.png is missing"), std::string::npos);
  EXPECT_EQ(h.find("http"), std::string::npos);  // nothing from the network
}

// A report with a registered pair renders in a real browser: the page's script ran (status ok,
// every image decoded, sliders wired), no console error, and the screenshot has the window's
// size and shows the page (not blank).
TEST(Html, PairReportRendersInHeadlessChromium) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "report" / "html_browser";
  fs::remove_all(dir);
  fs::create_directories(dir);
  cv::Mat db(240, 320, CV_8UC3);
  cv::randu(db, 0, 255);
  cv::GaussianBlur(db, db, {0, 0}, 3);
  cv::circle(db, {160, 120}, 50, cv::Scalar(30, 60, 200), -1);
  cv::Mat q;
  cv::warpAffine(db, q, cv::Mat(cv::Matx23d(1, 0, 12, 0, 1, -7)), db.size());
  HtmlPair p;
  p.title = "query q.png -> database d.png";
  p.query = q;
  p.db = db;
  p.query_warped = db.clone();
  p.change_map = db.clone();
  p.region_labels = db.clone();
  p.facts = {{"inliers", "312"}, {"reprojection error", "0.41 px"}};
  p.legend = "red: changed";
  HtmlReport r("Browser check");
  r.Paragraph("A pair.");
  r.Table({"k", "v"}, {{"a", "1"}});
  r.Pair(p);
  r.Pair(p);  // two sliders, two overlays
  r.Write(dir / "report.html");

  const BrowserCheck c = RenderInChromium(dir / "report.html", dir / "shot.png", {1200, 1400});
  if (!c.available) GTEST_SKIP() << c.message;
  ASSERT_TRUE(c.message.empty()) << c.message;
  EXPECT_EQ(c.status, "ok") << c.status_text << "\n" << c.console;
  EXPECT_NE(c.status_text.find("2 sliders"), std::string::npos) << c.status_text;
  EXPECT_TRUE(c.console.empty()) << c.console;
  ASSERT_FALSE(c.screenshot.empty());
  EXPECT_EQ(c.screenshot.size(), cv::Size(1200, 1400));
  cv::Scalar mean, sd;
  cv::meanStdDev(c.screenshot, mean, sd);
  EXPECT_GT(sd[0] + sd[1] + sd[2], 30.0) << "the screenshot is (nearly) blank";

  // A page whose script fails is told apart: a slider pointing at no overlay.
  WriteFileAtomic(dir / "broken.html", [&] {
    std::string h = r.Render();
    const std::string from = "data-target=\"overlay-1\"";
    h.replace(h.find(from), from.size(), "data-target=\"nothing\"");
    return h;
  }());
  const BrowserCheck b =
      RenderInChromium(dir / "broken.html", dir / "broken.png", {800, 600}, false);
  EXPECT_EQ(b.status, "error");
  EXPECT_NE(b.status_text.find("slider without overlay"), std::string::npos) << b.status_text;
}

}  // namespace
}  // namespace underloc::report
