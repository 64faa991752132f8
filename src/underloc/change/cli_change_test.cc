// Integration test of `underloc change` (skips when the CLI binary has not been built).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "underloc/core/fs.h"
#include "underloc/report/browser_check.h"

namespace {
namespace fs = std::filesystem;

class CliChange : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(UNDERLOC_CLI_PATH)) {
      GTEST_SKIP() << "underloc CLI not built at " << UNDERLOC_CLI_PATH;
    }
    dir_ = fs::path(UNDERLOC_TEST_TMP) / "change_cli_test";
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "masks");
    cv::Mat q(60, 80, CV_8UC3);
    cv::randu(q, 0, 255);
    cv::GaussianBlur(q, q, {5, 5}, 1.5);
    cv::Mat d;
    cv::warpAffine(q, d, cv::Mat(cv::Matx23d(1, 0, 6, 0, 1, -4)), q.size(), cv::INTER_NEAREST);
    cv::imwrite((dir_ / "q.png").string(), q);
    cv::imwrite((dir_ / "d.png").string(), d);
    cv::Mat mq = cv::Mat::zeros(q.size(), CV_8U), md = mq.clone();
    mq(cv::Rect(10, 10, 20, 20)).setTo(255);
    md(cv::Rect(16, 6, 20, 20)).setTo(255);
    md(cv::Rect(50, 30, 10, 10)).setTo(255);
    cv::imwrite((dir_ / "masks" / "q.png").string(), mq);
    cv::imwrite((dir_ / "masks" / "d.png").string(), md);
    underloc::WriteFileAtomic(dir_ / "H.json", R"({"H": [1, 0, 6, 0, 1, -4, 0, 0, 1]})");
  }

  int RunCli(const std::string& args) {
    const std::string cmd = std::string(UNDERLOC_CLI_PATH) + " change " + args + " > " +
                            (dir_ / "stdout.txt").string() + " 2> " +
                            (dir_ / "stderr.txt").string();
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  }

  std::string Base() const {
    return "--query " + (dir_ / "q.png").string() + " --db " + (dir_ / "d.png").string() + " --H " +
           (dir_ / "H.json").string();
  }

  fs::path dir_;
};

TEST_F(CliChange, MaskFolderByStem) {
  const fs::path out = dir_ / "out";
  ASSERT_EQ(RunCli(Base() + " --masks " + (dir_ / "masks").string() +
                   " --scale-m-per-px 0.01 --detect-refit-passes 0 --detect-local-max-correction "
                   "0 --detect-norm-fit query_on_database --out " +
                   out.string()),
            0)
      << underloc::ReadFileToString(dir_ / "stderr.txt");
  const auto j = underloc::ReadJsonFile(out / "change.json");
  EXPECT_EQ(j["detection"]["options"]["refit_passes"], 0) << j["detection"].dump();
  EXPECT_EQ(j["detection"]["options"]["local_max_correction"], 0.0);
  EXPECT_EQ(j["detection"]["options"]["norm_fit"], "query_on_database");
  EXPECT_TRUE(j["detection"]["norm_fit"].is_string());
  EXPECT_TRUE(j["detection"]["contrast_ratio"].is_number());
  EXPECT_DOUBLE_EQ(j["iou"]["iou"].get<double>(), 0.8);
  EXPECT_EQ(j["changed_px"], 100);
  EXPECT_NEAR(j["changed_area_m2"].get<double>(), 0.01, 1e-12);
  EXPECT_EQ(j["mask_source"]["query"], "files:binary");
  for (const char* f : {"change_map.png", "warp_overlay.png", "query_mask_warped.png",
                        "overlap.png", "ssim_map.png", "change.csv"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  const std::string csv = underloc::ReadFileToString(out / "change.csv");
  EXPECT_NE(csv.find(",0.8,0.8,"), std::string::npos) << csv;
}

TEST_F(CliChange, ExplicitFilesAndClassicalDefault) {
  ASSERT_EQ(
      RunCli(Base() + " --masks-query " + (dir_ / "masks" / "q.png").string() + " --masks-db " +
             (dir_ / "masks" / "d.png").string() + " --out " + (dir_ / "o1").string()),
      0);
  EXPECT_DOUBLE_EQ(underloc::ReadJsonFile(dir_ / "o1" / "change.json")["iou"]["iou"].get<double>(),
                   0.8);
  ASSERT_EQ(RunCli(Base() + " --out " + (dir_ / "o2").string()), 0)
      << underloc::ReadFileToString(dir_ / "stderr.txt");
  EXPECT_EQ(underloc::ReadJsonFile(dir_ / "o2" / "change.json")["mask_source"]["db"],
            "classical:slic");
}

TEST_F(CliChange, CoverInTheOverlapFromLabelMaps) {
  // The binary masks as label maps (0 sand, 1 coral): coral 400 px of the query and 500 px of the
  // database image, all inside the 74 x 56 overlap of the translation.
  underloc::WriteFileAtomic(dir_ / "classes.csv",
                            "id,name,r,g,b,background\n0,sand,0,0,0,1\n"
                            "1,coral,255,0,0,0\n");
  for (const char* n : {"q", "d"}) {
    cv::Mat m =
        cv::imread((dir_ / "masks" / (std::string(n) + ".png")).string(), cv::IMREAD_UNCHANGED);
    cv::Mat l;
    cv::Mat(m / 255).convertTo(l, CV_16U);
    cv::imwrite((dir_ / (std::string(n) + "_labels.png")).string(), l);
  }
  const fs::path out = dir_ / "o_cover";
  ASSERT_EQ(RunCli(Base() + " --masks-query " + (dir_ / "q_labels.png").string() + " --masks-db " +
                   (dir_ / "d_labels.png").string() + " --mask-kind labels --classes " +
                   (dir_ / "classes.csv").string() + " --out " + out.string()),
            0)
      << underloc::ReadFileToString(dir_ / "stderr.txt");
  const auto j = underloc::ReadJsonFile(out / "change.json");
  ASSERT_EQ(j["cover_in_overlap"].size(), 2u) << j.dump();
  const auto& coral = j["cover_in_overlap"][1];
  EXPECT_EQ(coral["name"], "coral");
  EXPECT_DOUBLE_EQ(coral["db_fraction"].get<double>(), 500.0 / 4144.0);
  EXPECT_DOUBLE_EQ(coral["query_fraction"].get<double>(), 400.0 / 4144.0);
  EXPECT_DOUBLE_EQ(coral["change"].get<double>(), -100.0 / 4144.0);
}

TEST_F(CliChange, TransferPointsCoralNet) {
  // Database points carried into the query: H maps query (x, y) to database (x + 6, y - 4).
  underloc::WriteFileAtomic(dir_ / "points.csv",
                            ",Name,Row,Column,Label,Annotator\n"
                            "0,d.png,20,30,Sand,me\n"     // -> query row 24, column 24: inside
                            "1,d.png,2,2,CCA,me\n"        // -> query column -4: outside
                            "2,d.png,x,3,CCA,me\n"        // line 4: not a number
                            "3,other.png,5,5,CCA,me\n"    // line 5: another image
                            "4,d.png,59,79,Porit,me\n");  // -> query row 63: outside
  const fs::path out = dir_ / "o_points";
  ASSERT_EQ(RunCli(Base() + " --transfer-points " + (dir_ / "points.csv").string() +
                   " --transfer-integer --out " + out.string()),
            0)
      << underloc::ReadFileToString(dir_ / "stderr.txt");
  const std::string csv = underloc::ReadFileToString(out / "annotations_transferred.csv");
  EXPECT_NE(csv.find(",Name,Row,Column,Label,Annotator,status,source_line\n"), std::string::npos)
      << csv;
  EXPECT_NE(csv.find("0,q.png,24,24,Sand,me,inside,2\n"), std::string::npos) << csv;
  EXPECT_NE(csv.find("1,q.png,6,-4,CCA,me,outside,3\n"), std::string::npos) << csv;
  EXPECT_NE(csv.find("4,q.png,63,73,Porit,me,outside,6\n"), std::string::npos) << csv;
  const auto j = underloc::ReadJsonFile(out / "change.json");
  EXPECT_EQ(j["transfer"]["points"], 3);
  EXPECT_EQ(j["transfer"]["skipped"], 2);
  const std::string err = underloc::ReadFileToString(dir_ / "stderr.txt");
  EXPECT_NE(err.find("points.csv:4"), std::string::npos) << err;
  EXPECT_NE(err.find("points.csv:5"), std::string::npos) << err;
  // And back: the transferred file (3 decimals) carried from the query into the database image
  // returns the inside point to where it came from (status and source_line overwritten, the
  // source line now that of the transferred file).
  ASSERT_EQ(RunCli(Base() + " --transfer-points " + (dir_ / "points.csv").string() + " --out " +
                   (dir_ / "o_fwd").string()),
            0);
  ASSERT_EQ(RunCli(Base() + " --transfer-points " +
                   (dir_ / "o_fwd" / "annotations_transferred.csv").string() +
                   " --transfer-from query --out " + (dir_ / "o_back").string()),
            0)
      << underloc::ReadFileToString(dir_ / "stderr.txt");
  const std::string back =
      underloc::ReadFileToString(dir_ / "o_back" / "annotations_transferred.csv");
  EXPECT_NE(back.find("0,d.png,20.000,30.000,Sand,me,inside,2\n"), std::string::npos) << back;
  // A file without the CoralNet columns is refused, naming it.
  underloc::WriteFileAtomic(dir_ / "bad.csv", "Name,Row,Label\nd.png,1,Sand\n");
  EXPECT_EQ(RunCli(Base() + " --transfer-points " + (dir_ / "bad.csv").string() + " --out " +
                   (dir_ / "o_bad").string()),
            2);
  EXPECT_NE(underloc::ReadFileToString(dir_ / "stderr.txt").find("bad.csv"), std::string::npos);
}

TEST_F(CliChange, ErrorsNameTheProblem) {
  cv::imwrite((dir_ / "masks" / "bad.png").string(), cv::Mat::zeros(10, 10, CV_8U));
  EXPECT_EQ(
      RunCli(Base() + " --masks-query " + (dir_ / "masks" / "bad.png").string() + " --masks-db " +
             (dir_ / "masks" / "d.png").string() + " --out " + (dir_ / "o3").string()),
      2);
  EXPECT_NE(underloc::ReadFileToString(dir_ / "stderr.txt").find("bad.png: mask is 10x10"),
            std::string::npos);
  EXPECT_EQ(RunCli(Base() + " --masks-query " + (dir_ / "masks" / "q.png").string() + " --out " +
                   (dir_ / "o4").string()),
            2);  // --masks-db missing
  EXPECT_NE(RunCli(Base() + " --segmenter sam9 --out " + (dir_ / "o5").string()), 0);
}

}  // namespace

// Region tracking over three visits of one place, from exact label masks (identity homographies):
// colony A grows then stays, B dies, C is born then grows; A keeps its track id throughout.
TEST_F(CliChange, TrackRegionsOverThreeVisits) {
  const fs::path d = dir_ / "track";
  fs::create_directories(d / "masks");
  cv::Mat img(120, 160, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::GaussianBlur(img, img, {5, 5}, 1.5);
  for (const char* n : {"v1.png", "v2.png", "v3.png"}) cv::imwrite((d / n).string(), img);
  auto labels = [&](const char* name, int ra, int rb, int rc) {
    cv::Mat m = cv::Mat::zeros(img.size(), CV_8U);
    if (ra) cv::circle(m, {40, 40}, ra, cv::Scalar(1), -1);
    if (rb) cv::circle(m, {110, 40}, rb, cv::Scalar(1), -1);
    if (rc) cv::circle(m, {110, 90}, rc, cv::Scalar(1), -1);
    cv::imwrite((d / "masks" / name).string(), m);
  };
  labels("v1.png", 12, 10, 0);
  labels("v2.png", 15, 0, 10);
  labels("v3.png", 15, 0, 13);
  underloc::WriteFileAtomic(d / "classes.csv",
                            "id,name,r,g,b,background\n0,sand,0,0,0,1\n1,coral,255,0,0,0\n");
  underloc::WriteFileAtomic(d / "I.json", R"({"H": [1, 0, 0, 0, 1, 0, 0, 0, 1]})");
  const std::string common = " --masks " + (d / "masks").string() +
                             " --mask-kind labels --classes " + (d / "classes.csv").string() +
                             " --H " + (d / "I.json").string();
  const fs::path out = d / "out";
  ASSERT_EQ(RunCli("--db " + (d / "v1.png").string() + " --query " + (d / "v2.png").string() +
                   common + " --track --later-query " + (d / "v3.png").string() + " --later-H " +
                   (d / "I.json").string() +
                   " --scale-m-per-px 0.002 --map-pose 500000,4000000,90 --crs EPSG:32652"
                   " --cover-points 64 --cover-sampling grid --out " +
                   out.string()),
            0)
      << underloc::ReadFileToString(dir_ / "stderr.txt");
  const std::string t = underloc::ReadFileToString(out / "transitions.csv");
  EXPECT_NE(t.find("v1,v2,grow,coral,1,1,1,"), std::string::npos) << t;
  EXPECT_NE(t.find("v1,v2,dead,coral,2,2,,"), std::string::npos) << t;
  EXPECT_NE(t.find("v1,v2,born,coral,3,,2,"), std::string::npos) << t;
  EXPECT_NE(t.find("v2,v3,same,coral,1,1,1,"), std::string::npos) << t;
  EXPECT_NE(t.find("v2,v3,grow,coral,3,2,2,"), std::string::npos) << t;
  const std::string r = underloc::ReadFileToString(out / "regions.csv");
  EXPECT_EQ(std::count(r.begin(), r.end(), '\n'), 1 + 2 + 2 + 2) << r;
  EXPECT_NE(r.find("v3,1,1,0,coral,same,,"), std::string::npos) << r;
  const auto j = underloc::ReadJsonFile(out / "change.json");
  EXPECT_EQ(j["tracking"]["tracks"], 3);
  EXPECT_EQ(j["tracking"]["labels"]["grow"], 2);
  EXPECT_EQ(j["cover_points"]["db"]["total"], j["cover_points"]["query"]["total"]);
  EXPECT_GT(j["cover_points"]["db"]["total"].get<int>(), 50);
  const auto g = underloc::ReadJsonFile(out / "regions.geojson");
  EXPECT_EQ(g["features"].size(), 6u);
  EXPECT_EQ(g["crs"]["properties"]["name"], "EPSG:32652");
  // Areas in cm^2 from the ground sampling: 2 mm per pixel = 0.04 cm^2 per pixel.
  EXPECT_NEAR(g["features"][0]["properties"]["area_cm2"].get<double>(),
              0.04 * g["features"][0]["properties"]["area_px"].get<double>(), 1e-9);

  // The pair's page renders in a real browser (skipped without Chromium).
  const underloc::report::BrowserCheck c = underloc::report::RenderInChromium(
      out / "report.html", out / "shot.png", {1000, 1600}, false);
  if (c.available) {
    EXPECT_EQ(c.status, "ok") << c.status_text << c.console << c.message;
    EXPECT_TRUE(c.console.empty()) << c.console;
  }
  EXPECT_NE(underloc::ReadFileToString(out / "report.html").find("<td>grow</td>"),
            std::string::npos);

  // Tracking without class labels is a clear error, and --later-query needs --track.
  EXPECT_NE(RunCli(Base() + " --masks " + (dir_ / "masks").string() + " --track --out " +
                   (d / "o2").string()),
            0);
  EXPECT_NE(underloc::ReadFileToString(dir_ / "stderr.txt").find("class label maps"),
            std::string::npos);
  EXPECT_NE(RunCli(Base() + " --later-query " + (d / "v3.png").string() + " --later-H " +
                   (d / "I.json").string() + " --out " + (d / "o3").string()),
            0);
}
