// The demo end to end on a tiny configuration, through the CLI and checked against the truth.
#include <gtest/gtest.h>

#include <cstdio>

#include "underloc/core/fs.h"
#include "underloc/report/browser_check.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

TEST(Demo, TinyEndToEndThroughTheCli) {
  const fs::path out = fs::path(UNDERLOC_TEST_TMP) / "workflows" / "demo";
  fs::remove_all(out);
  const std::string cmd = std::string(UNDERLOC_CLI_PATH) +
                          " demo --quiet --size-m 4 --images-per-visit 12 --change-pairs 3 --out " +
                          out.string() + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string log;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p)) log += buf;
  ASSERT_EQ(pclose(p), 0) << log;
  const auto s = ReadJsonFile(out / "summary.json");
  EXPECT_EQ(s["queries"], 12);
  EXPECT_EQ(s["views"]["normalize"], "none");  // the default: no navigation-normalised views
  // Every number is a measurement of this run; the checks are structural and against truth.
  EXPECT_GE(s["recall_rerank"]["R@1"].get<double>(),
            s["recall_global"]["R@1"].get<double>() - 1e-9);
  EXPECT_GT(s["accepted"].get<int>(), 0);
  EXPECT_LE(s["accepted_true"].get<int>(), s["accepted"].get<int>());
  EXPECT_LT(s["corner_error_px"]["median"].get<double>(), 10.0);
  for (const char* f :
       {"report/report.md", "report/trajectory_map.png", "report/recall_at_k.svg",
        "report/query/matches.csv", "change.csv", "summary.md", "survey/truth/manifest.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_TRUE(fs::exists(out / "pairs" / "pair_0"));
  // report.html renders in a real browser: its script ran without error, every image decoded,
  // one overlay slider per drawn pair, and the page is not blank.
  const report::BrowserCheck c =
      report::RenderInChromium(out / "report.html", out / "report-shot.png", {1280, 2400});
  if (c.available) {
    ASSERT_TRUE(c.message.empty()) << c.message;
    EXPECT_EQ(c.status, "ok") << c.status_text << "\n" << c.console;
    int drawn = 0;
    for (const auto& e : fs::directory_iterator(out / "pairs")) drawn += e.is_directory();
    EXPECT_NE(c.status_text.find(" " + std::to_string(drawn) + " sliders"), std::string::npos)
        << c.status_text;
    EXPECT_TRUE(c.console.empty()) << c.console;
    ASSERT_EQ(c.screenshot.size(), cv::Size(1280, 2400));
    cv::Scalar mean, sd;
    cv::meanStdDev(c.screenshot, mean, sd);
    EXPECT_GT(sd[0] + sd[1] + sd[2], 30.0) << "blank screenshot";
  } else {
    std::printf("report.html not opened in a browser: %s\n", c.message.c_str());
  }
  for (const char* f : {"regions.csv", "transitions.csv", "region_labels.png"})
    EXPECT_TRUE(fs::exists(out / "pairs" / "pair_0" / f)) << f;
  // Region tracking on the true class maps (with our registration) finds a region on nearly every
  // known object; every count is consistent.
  const auto& t = s.at("region_tracking_vs_truth").at("true_labels");
  EXPECT_GT(t["truth_events"].get<int>(), 0);
  EXPECT_GE(t["truth_covered"].get<double>(), 0.9 * t["truth_events"].get<double>());
  for (const auto& [label, ls] : t["labels"].items()) {
    EXPECT_LE(ls["predicted_correct"].get<int>(), ls["predicted"].get<int>()) << label;
    EXPECT_LE(ls["truth_found"].get<int>(), ls["truth"].get<int>()) << label;
  }
}

}  // namespace
}  // namespace underloc
