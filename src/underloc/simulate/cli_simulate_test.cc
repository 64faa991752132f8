// End-to-end run of `underloc simulate` (the built binary, UNDERLOC_CLI_PATH).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "underloc/core/fs.h"

namespace {
namespace fs = std::filesystem;
using underloc::ReadFileToString;
using underloc::WriteFileAtomic;

int RunCli(const std::string& args, const fs::path& log) {
  const std::string cmd =
      std::string(UNDERLOC_CLI_PATH) + " " + args + " > " + log.string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream ss(text);
  for (std::string line; std::getline(ss, line);) out.push_back(line);
  return out;
}

fs::path Tmp() {
  const fs::path p = fs::path(UNDERLOC_TEST_TMP) / "simulate_cli";
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

TEST(SimulateCli, WritesVslamLabLayoutAndTruth) {
  if (!fs::exists(UNDERLOC_CLI_PATH)) GTEST_SKIP() << "CLI not built: " << UNDERLOC_CLI_PATH;
  const fs::path tmp = Tmp();
  WriteFileAtomic(tmp / "tiny.yaml",
                  "map: {resolution_mm: 8}\ncamera: {width_px: 160, height_px: 120}\n"
                  "output: {preview_max_px: 100}\n");
  const fs::path out = tmp / "site";
  ASSERT_EQ(RunCli("simulate --out " + out.string() +
                       " --seed 3 --preset easy --visits 2 --size-m 2 "
                       "--images-per-visit 3 -q --config " +
                       (tmp / "tiny.yaml").string(),
                   tmp / "log.txt"),
            0)
      << ReadFileToString(tmp / "log.txt");
  for (int v = 1; v <= 2; ++v) {
    const fs::path vd = out / ("visit_" + std::to_string(v));
    const auto rgb = Lines(ReadFileToString(vd / "rgb.csv"));
    ASSERT_EQ(rgb.size(), 4u);
    EXPECT_EQ(rgb[0], "ts_rgb_0 (ns),path_rgb_0");
    EXPECT_NE(rgb[1].find(",rgb_0/000000.jpg"), std::string::npos) << rgb[1];
    const auto gt = Lines(ReadFileToString(vd / "groundtruth.csv"));
    ASSERT_EQ(gt.size(), 4u);
    EXPECT_EQ(gt[0], "ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw");
    EXPECT_EQ(std::count(gt[1].begin(), gt[1].end(), ','), 7);
    const auto nav = Lines(ReadFileToString(vd / "nav.csv"));
    ASSERT_EQ(nav.size(), 4u);
    EXPECT_EQ(nav[0],
              "ts (ns),tx (m),ty (m),tz (m),heading (rad),pitch (rad),roll (rad),altitude (m)");
    EXPECT_EQ(std::count(nav[1].begin(), nav[1].end(), ','), 7);
    // Timestamps agree between the files.
    EXPECT_EQ(rgb[2].substr(0, rgb[2].find(',')), gt[2].substr(0, gt[2].find(',')));
    const std::string cal = ReadFileToString(vd / "calibration.yaml");
    for (const char* key : {"cameras:", "cam_name: rgb_0", "cam_model: pinhole", "focal_length: [",
                            "principal_point: [79.5, 59.5]", "distortion_type:",
                            "distortion_coefficients:", "image_dimension: [160, 120]", "fps:"})
      EXPECT_NE(cal.find(key), std::string::npos) << key;
    for (int i = 0; i < 3; ++i)
      EXPECT_TRUE(fs::exists(vd / "rgb_0" / ("00000" + std::to_string(i) + ".jpg")));
    EXPECT_TRUE(fs::exists(out / "truth" / ("visit_" + std::to_string(v)) / "change_mask.png"));
    EXPECT_TRUE(fs::exists(out / "truth" / ("visit_" + std::to_string(v)) / "labels.png"));
  }
  const auto manifest = underloc::ReadJsonFile(out / "truth/manifest.json");
  EXPECT_EQ(manifest["seed"], 3);
  EXPECT_EQ(manifest["preset"], "easy");
  EXPECT_EQ(manifest["options"]["site"]["size_m"], 2.0);
  EXPECT_EQ(manifest["options"]["map"]["resolution_mm"], 8.0);
  EXPECT_TRUE(manifest["map"].contains("metres_to_map"));
  const auto hom = underloc::ReadJsonFile(out / "truth/homographies.json");
  EXPECT_EQ(hom["images"].size(), 6u);
  EXPECT_TRUE(hom["images"].contains("visit_2/rgb_0/000002.jpg"));
}

TEST(SimulateCli, BadConfigNamesKeyAndRange) {
  if (!fs::exists(UNDERLOC_CLI_PATH)) GTEST_SKIP() << "CLI not built: " << UNDERLOC_CLI_PATH;
  const fs::path tmp = Tmp();
  WriteFileAtomic(tmp / "bad.yaml", "optics: {turbidity: 99}\n");
  EXPECT_EQ(
      RunCli("simulate --out " + (tmp / "x").string() + " --config " + (tmp / "bad.yaml").string(),
             tmp / "log.txt"),
      2);
  const std::string log = ReadFileToString(tmp / "log.txt");
  EXPECT_NE(log.find("optics.turbidity"), std::string::npos) << log;
  EXPECT_NE(log.find("[0, 20]"), std::string::npos) << log;
  WriteFileAtomic(tmp / "unknown.yaml", "site: {sise_m: 3}\n");
  EXPECT_EQ(RunCli("simulate --out " + (tmp / "x").string() + " --config " +
                       (tmp / "unknown.yaml").string(),
                   tmp / "log.txt"),
            2);
  EXPECT_NE(ReadFileToString(tmp / "log.txt").find("site.sise_m"), std::string::npos);
  EXPECT_EQ(RunCli("simulate --out " + (tmp / "x").string() + " --preset nope", tmp / "log.txt"),
            2);
  EXPECT_FALSE(fs::exists(tmp / "x"));
}

}  // namespace
