// The default change detector through `underloc demo`, scored against the simulator's exact change
// masks (skips when the CLI binary has not been built). The seed is one that docs/accuracy.md does
// not report, so the documented held-out numbers stay held out.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "underloc/core/fs.h"

namespace {
namespace fs = std::filesystem;

TEST(DemoChange, DefaultDetectorBeatsTheOldMeasures) {
  if (!fs::exists(UNDERLOC_CLI_PATH))
    GTEST_SKIP() << "underloc CLI not built at " << UNDERLOC_CLI_PATH;
  const fs::path out = fs::path(UNDERLOC_TEST_TMP) / "change" / "demo_change";
  fs::remove_all(out);
  const std::string cmd = std::string(UNDERLOC_CLI_PATH) +
                          " demo --quiet --seed 11 --size-m 6 --images-per-visit 20"
                          " --change-pairs 8 --out " +
                          out.string() + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string log;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p)) log += buf;
  ASSERT_EQ(pclose(p), 0) << log;
  const auto s = underloc::ReadJsonFile(out / "summary.json");
  const auto& c = s.at("change_detection_vs_truth");
  ASSERT_TRUE(c.contains("default")) << c.dump();
  const double f1 = c["default"]["f1"].get<double>();
  for (const char* old : {"mask_xor", "ssim", "photometric"}) {
    EXPECT_GT(f1, c[old]["f1"].get<double>() + 0.05) << old << ": " << c.dump();
  }
  // A floor, not a tuned value: this run measures 0.76 (SSIM 0.52, mask XOR 0.21), so falling
  // back to any of the old measures fails both checks.
  EXPECT_GT(f1, 0.65) << c.dump();
  for (const char* k : {"precision", "recall", "iou"}) EXPECT_TRUE(c["default"].contains(k));
  EXPECT_TRUE(fs::exists(out / "pairs" / "pair_0" / "detected.png"));
}

}  // namespace
