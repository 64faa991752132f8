// Learned global descriptors end to end through the `underloc` binary: index, query and bench with
// small ONNX models of the real contracts (written at build time, see onnx/testdata_gen).
#include <gtest/gtest.h>

#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "underloc/core/fs.h"
#include "underloc/core/shell_for_tests.h"
#include "underloc/pipeline/synthetic_views.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

const fs::path kModels = UNDERLOC_ONNX_TESTDATA;

using Result = testing::ShellResult;

// Runs the CLI with `args` (shell-quoted by the caller), capturing stdout and stderr.
Result Cli(const std::string& args) {
  return testing::RunShell(std::string(UNDERLOC_CLI_PATH) + " " + args);
}

fs::path Tmp(const std::string& n) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "cli_global" / n;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

#define NEED_MODELS()                                      \
  if (!fs::exists(kModels / "global" / "tiny_image.onnx")) \
  GTEST_SKIP() << "test models missing (" << kModels << "): install python3-onnx and rebuild"

// The best row of every query in matches.csv: query -> db.
std::map<std::string, std::string> BestMatches(const fs::path& csv) {
  std::map<std::string, std::string> best;
  std::istringstream in(ReadFileToString(csv));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string x;
    while (std::getline(ss, x, ',')) f.push_back(x);
    if (f.size() >= 8 && f[7] == "1") best[f[0]] = f[2];
  }
  return best;
}

TEST(GlobalCli, CustomModelIndexAndQuery) {
  NEED_MODELS();
  const fs::path root = Tmp("custom");
  const auto s = testing::WriteSyntheticSurvey(root / "survey", 6, {2, 5});
  const std::string model = (kModels / "global" / "tiny_image.onnx").string();
  auto r = Cli("index --quiet --global custom --global-model " + model +
               " --global-width 64 --global-height 64 --images " + s.db.string() + " --out " +
               (root / "idx").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto m = ReadJsonFile(root / "idx" / "index.json");
  EXPECT_EQ(m["producer"]["options"]["global"]["type"], "custom");
  EXPECT_NE(m["producer"]["tags"]["global"].get<std::string>().find("tiny_image.onnx@"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(root / "idx" / "vocabulary.bin"));  // nothing to train
  r = Cli("query --quiet --top-k 6 --index " + (root / "idx").string() + " --images " +
          s.queries.string() + " --out " + (root / "q").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto best = BestMatches(root / "q" / "matches.csv");
  EXPECT_EQ(best.at("q_02.jpg"), "db_02.jpg");
  EXPECT_EQ(best.at("q_05.jpg"), "db_05.jpg");
  const auto sum = ReadJsonFile(root / "q" / "summary.json");
  EXPECT_EQ(sum["accepted"], 2);
  EXPECT_EQ(sum["configuration"]["index_producer"]["options"]["global"]["type"], "custom");
  // A learned model that moved: --global-model tells the query where it is now.
  const fs::path moved = root / "moved" / "tiny_image.onnx";
  fs::create_directories(moved.parent_path());
  fs::copy_file(model, moved);
  r = Cli("query --quiet --index " + (root / "idx").string() + " --global-model " +
          (root / "nowhere.onnx").string() + " --images " + s.queries.string() + " --out " +
          (root / "q2").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("nowhere.onnx"), std::string::npos) << r.out;
  r = Cli("query --quiet --index " + (root / "idx").string() + " --global-model " + moved.string() +
          " --images " + s.queries.string() + " --out " + (root / "q3").string());
  EXPECT_EQ(r.code, 0) << r.out;
  // Another model's bytes under the recorded name: refused with both tags.
  r = Cli("query --quiet --index " + (root / "idx").string() + " --global-model " +
          (kModels / "global" / "tiny_image_x2.onnx").string() + " --images " + s.queries.string() +
          " --out " + (root / "q4").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("was built with global descriptor"), std::string::npos) << r.out;
  // The file name is part of the producer: the same bytes under another name are refused too.
  fs::copy_file(model, root / "renamed.onnx");
  r = Cli("query --quiet --index " + (root / "idx").string() + " --global-model " +
          (root / "renamed.onnx").string() + " --images " + s.queries.string() + " --out " +
          (root / "q5").string());
  EXPECT_EQ(r.code, 2) << r.out;
}

TEST(GlobalCli, PresetModelFoundInModelsFolder) {
  NEED_MODELS();
  const fs::path root = Tmp("preset");
  const auto s = testing::WriteSyntheticSurvey(root / "survey", 5, {3});
  auto r = Cli("index --quiet --global mixvpr --models " + (kModels / "global_models").string() +
               " --images " + s.db.string() + " --out " + (root / "idx").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto m = ReadJsonFile(root / "idx" / "index.json");
  EXPECT_NE(m["producer"]["tags"]["global"].get<std::string>().find("mixvpr,320x320"),
            std::string::npos)
      << m["producer"]["tags"];
  r = Cli("query --quiet --top-k 5 --index " + (root / "idx").string() + " --images " +
          s.queries.string() + " --out " + (root / "q").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(BestMatches(root / "q" / "matches.csv").at("q_03.jpg"), "db_03.jpg");
  // Without a file: a clear error naming what was looked for.
  r = Cli("index --quiet --global cosplace --models " + (kModels / "global_models").string() +
          " --images " + s.db.string() + " --out " + (root / "idx2").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("cosplace*.onnx"), std::string::npos) << r.out;
}

TEST(GlobalCli, BenchComparesTwoGlobalDescriptorsInOneRun) {
  NEED_MODELS();
  const fs::path root = Tmp("bench");
  auto r = Cli("simulate --quiet --out " + (root / "sim").string() +
               " --seed 3 --preset easy --visits 2 --size-m 3 --images-per-visit 10");
  ASSERT_EQ(r.code, 0) << r.out;
  r = Cli("bench --quiet --db " + (root / "sim" / "visit_1").string() + " --queries " +
          (root / "sim" / "visit_2").string() +
          " --radius-m 1 --k 1,5 --vlad-clusters 16 --methods "
          "global:vlad,global:custom,rerank,rerank:custom,random --global custom --global-model " +
          (kModels / "global" / "tiny_image.onnx").string() +
          " --global-width 64 --global-height 64 --out " + (root / "out").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = ReadJsonFile(root / "out" / "results.json");
  std::set<std::string> names;
  for (const auto& m : j["methods"]) {
    names.insert(m["name"].get<std::string>());
    EXPECT_EQ(m["num_queries"], 10) << m["name"];
  }
  for (const char* n : {"global:vlad", "global:custom", "rerank", "rerank:custom"})
    EXPECT_TRUE(names.count(n)) << n << " missing from " << j["methods"].size() << " methods";
  // The custom descriptor is the primary index; VLAD got its own, sharing the feature files.
  EXPECT_TRUE(fs::exists(root / "out" / "index-vlad" / "vocabulary.bin"));
  EXPECT_FALSE(fs::exists(root / "out" / "index" / "vocabulary.bin"));
  EXPECT_TRUE(fs::exists(root / "out" / "query-vlad" / "matches.csv"));
  // Unknown descriptor names are refused before anything runs.
  r = Cli("bench --quiet --db " + (root / "sim" / "visit_1").string() + " --queries " +
          (root / "sim" / "visit_2").string() + " --radius-m 1 --methods global:dinov9 --out " +
          (root / "out2").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("dinov9"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace underloc
