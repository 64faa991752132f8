// Integration tests through the `underloc` binary.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "underloc/core/fs.h"
#include "underloc/core/shell_for_tests.h"
#include "underloc/geometry/homography.h"
#include "underloc/pipeline/synthetic_views.h"
#include "underloc/report/browser_check.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

using Result = testing::ShellResult;

// Runs the CLI with `args` (shell-quoted by the caller), capturing stdout and stderr.
Result Cli(const std::string& args) {
  return testing::RunShell(std::string(UNDERLOC_CLI_PATH) + " " + args);
}

fs::path Tmp(const std::string& n) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "cli" / n;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

fs::path Shared() { return fs::path(UNDERLOC_SHARED_DATA); }

TEST(Cli, HelpAndVersion) {
  auto r = Cli("--help");
  EXPECT_EQ(r.code, 0);
  for (const char* c : {"register", "index", "query"}) EXPECT_NE(r.out.find(c), std::string::npos);
  r = Cli("query --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("--top-k"), std::string::npos);
  r = Cli("--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("0."), std::string::npos);
}

double GrafCornerError(int n, const std::string& flags = "") {
  const fs::path g = Shared() / "graf";
  const fs::path out = Tmp("graf") / ("r" + std::to_string(n) + ".json");
  const auto r = Cli("register " + (g / "img1.png").string() + " " +
                     (g / ("img" + std::to_string(n) + ".png")).string() + " --json --out " +
                     out.string() + " " + flags);
  EXPECT_EQ(r.code, 0) << r.out;
  const auto j = ReadJsonFile(out);
  EXPECT_TRUE(j["accepted"].get<bool>()) << j.dump();
  EXPECT_EQ(j["features"], "rootsift");
  EXPECT_EQ(j["matcher"], "mnn");
  const cv::Matx33d H = ReadHomographyFile(out);
  const cv::Matx33d T = ReadHomographyFile(g / ("H1to" + std::to_string(n) + "p"));
  return MeanCornerError(H, T, 800, 640);
}

TEST(CliGraf, RegisterMatchesGroundTruth) {
  if (!fs::exists(Shared() / "graf" / "img1.png"))
    GTEST_SKIP() << "../shared/data/graf not present: skipping the real-image accuracy test";
  // The precision configuration: the images' native 800x640 (the resolution of the reference
  // measurements: graf1->graf3 MAGSAC++ ~1.35 px, RANSAC ~5 px) and 4096 keypoints. With the
  // 2048-keypoint default graf3 lands in a 3-4 px mode of the estimator (docs/benchmarks.md).
  const std::string native = "--max-long-side 800 --max-short-side 640 --max-keypoints 4096";
  EXPECT_LT(GrafCornerError(2, native), 2.0);
  EXPECT_LT(GrafCornerError(3, native), 2.0);
  // With the defaults (600x480 working resolution, 2048 keypoints) graf2 stays sub-2-px; graf3
  // (40 degrees of perspective) lands at 1-4 px depending on the keypoint set
  // (docs/benchmarks.md), so it is not asserted here.
  EXPECT_LT(GrafCornerError(2), 2.0);
}

TEST(CliGraf, RetrievalOfGraf1AmongUnrelatedImages) {
  if (!fs::exists(Shared() / "graf" / "img1.png") || !fs::exists(Shared() / "euvp"))
    GTEST_SKIP() << "../shared/data/graf or euvp not present: skipping";
  const fs::path root = Tmp("graf_retrieval");
  fs::create_directories(root / "db");
  fs::create_directories(root / "q");
  for (int i = 2; i <= 6; ++i)
    fs::copy_file(Shared() / "graf" / ("img" + std::to_string(i) + ".png"),
                  root / "db" / ("graf" + std::to_string(i) + ".png"));
  for (const auto& e : fs::directory_iterator(Shared() / "euvp"))
    if (e.path().extension() == ".jpg")
      fs::copy_file(e.path(), root / "db" / ("euvp_" + e.path().filename().string()));
  fs::copy_file(Shared() / "graf" / "img1.png", root / "q" / "graf1.png");
  auto r = Cli("index --quiet --images " + (root / "db").string() + " --out " +
               (root / "idx").string() + " --vlad-clusters 32");
  ASSERT_EQ(r.code, 0) << r.out;
  r = Cli("query --quiet --index " + (root / "idx").string() + " --images " +
          (root / "q").string() + " --out " + (root / "out").string());
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream in(root / "out" / "matches.csv");
  std::string line, best;
  // Parse rows: query,rank,db,global_score,num_inliers,reprojection_error_px,accepted,is_best,...
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    if (f.size() > 7 && f[7] == "1") best = f[2];
  }
  EXPECT_TRUE(best == "graf2.png" || best == "graf3.png") << best;
}

// --keep-full-res-features and --full-res-keypoints reach IndexOptions (their effect on the final
// registration is tested in pipeline/refine_test).
TEST(Cli, IndexKeepsFullResolutionFeatures) {
  const auto s = testing::WriteSyntheticSurvey(Tmp("survey_full"), 6, {1});
  const fs::path idx = Tmp("idx_full");
  auto r =
      Cli("index --quiet --vlad-clusters 8 --keep-full-res-features --full-res-keypoints 1024 "
          "--images " +
          s.db.string() + " --out " + idx.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto opts = ReadJsonFile(idx / "index.json")["producer"]["options"];
  EXPECT_EQ(opts["keep_full_resolution_features"], true);
  EXPECT_EQ(opts["full_resolution_keypoints"], 1024);
  int full = 0;
  for (const auto& e : fs::directory_iterator(idx / "features"))
    full += e.path().string().ends_with(".full.ulf");
  EXPECT_EQ(full, 6);
  r = Cli("query --quiet --full-res-keypoints 1024 --index " + idx.string() + " --images " +
          s.queries.string() + " --out " + Tmp("query_full").string());
  EXPECT_EQ(r.code, 0) << r.out;
  r = Cli("index --quiet --keep-full-res-features --full-res-keypoints 8 --images " +
          s.db.string() + " --out " + Tmp("idx_full_bad").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("full_resolution_keypoints"), std::string::npos) << r.out;
}

// Kills and resumes are tested with the fault-injection hook in crash_test.cc.
TEST(Cli, IndexAndQuery) {
  const auto s = testing::WriteSyntheticSurvey(Tmp("survey"), 10, {2, 7});
  const fs::path clean = Tmp("idx_clean");
  auto r = Cli("index --quiet --vlad-clusters 16 --images " + s.db.string() + " --out " +
               clean.string());
  ASSERT_EQ(r.code, 0) << r.out;
  r = Cli("index --quiet --vlad-clusters 16 --images " + s.db.string() + " --out " +
          clean.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("(0 new, 10 reused, 0 failed)"), std::string::npos) << r.out;

  const fs::path out = Tmp("query_out");
  r = Cli("query --quiet --top-k 3 --index " + clean.string() + " --images " + s.queries.string() +
          " --out " + out.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto sum = ReadJsonFile(out / "summary.json");
  EXPECT_EQ(sum["queries_ok"], 2);
  EXPECT_EQ(sum["accepted"], 2);
  const auto hj = ReadJsonFile(out / "homographies.json");
  ASSERT_EQ(hj["pairs"].size(), 2u);
  // --change compares every accepted best match.
  const fs::path cout_dir = Tmp("query_change");
  r = Cli("query --quiet --change --top-k 3 --index " + clean.string() + " --images " +
          s.queries.string() + " --out " + cout_dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string ccsv = ReadFileToString(cout_dir / "change.csv");
  EXPECT_EQ(std::count(ccsv.begin(), ccsv.end(), '\n'), 3) << ccsv;  // header + 2 pairs
  EXPECT_TRUE(fs::exists(cout_dir / "change" / "0"));
  // Its page (the table and the drawn pairs) renders in a real browser (skipped without one).
  const report::BrowserCheck page = report::RenderInChromium(
      cout_dir / "report.html", cout_dir / "shot.png", {1000, 1400}, false);
  if (page.available) {
    EXPECT_EQ(page.status, "ok") << page.status_text << page.console << page.message;
    EXPECT_NE(page.status_text.find(" 2 sliders"), std::string::npos) << page.status_text;
  }
  // `change --register` estimates H itself; an unrelated pair is refused with the reason.
  r = Cli("change --register --query " + (s.queries / "q_02.jpg").string() + " --db " +
          (s.db / "db_02.jpg").string() + " --out " + Tmp("change_reg").string());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(fs::path(UNDERLOC_TEST_TMP) / "cli" / "change_reg" / "change.json"));
  r = Cli("change --register --query " + (s.queries / "q_02.jpg").string() + " --db " +
          (s.db / "db_09.jpg").string() + " --out " + Tmp("change_reg2").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("not registered"), std::string::npos) << r.out;
  EXPECT_EQ(hj["pairs"][0]["db"], "db_02.jpg");
  EXPECT_EQ(hj["pairs"][1]["db"], "db_07.jpg");
}

TEST(Cli, IndexAndQueryAVslamLabSequence) {
  const auto s = testing::WriteSyntheticSurvey(Tmp("survey_seq"), 6, {3});
  const fs::path seq = Tmp("seq");
  fs::create_directories(seq / "rgb_0");
  std::ofstream csv(seq / "rgb.csv");
  csv << "ts_rgb_0 (ns),path_rgb_0\r\n";  // CRLF, as some exporters write
  int i = 0;
  for (const auto& e : fs::directory_iterator(s.db)) {
    const std::string name = "rgb_0/" + e.path().filename().string();
    fs::copy_file(e.path(), seq / name);
    csv << 1000000000LL * ++i << "," << name << "\r\n";
  }
  csv.close();
  const fs::path idx = Tmp("seq_idx");
  auto r =
      Cli("index --quiet --vlad-clusters 16 --dataset " + seq.string() + " --out " + idx.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto m = ReadJsonFile(idx / "index.json");
  ASSERT_EQ(m["images"].size(), 6u);
  EXPECT_EQ(m["images"][0]["key"].get<std::string>().rfind("rgb_0/", 0), 0u);
  const fs::path qout = Tmp("seq_out");
  r = Cli("query --quiet --top-k 3 --index " + idx.string() + " --images " + s.queries.string() +
          " --out " + qout.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(ReadFileToString(qout / "matches.csv").find("rgb_0/db_03.jpg,"), std::string::npos);
}

TEST(Cli, NavigationNormalisedViewsFromNavCsv) {
  const auto s = testing::WriteSyntheticSurvey(Tmp("survey_nav"), 5, {2});
  const fs::path seq = Tmp("nav_seq");
  fs::create_directories(seq / "rgb_0");
  std::string rgb = "ts_rgb_0 (ns),path_rgb_0\n", nav = "ts (ns),heading (rad),altitude (m)\n";
  int i = 0;
  for (const auto& e : fs::directory_iterator(s.db)) {
    const std::string name = "rgb_0/" + e.path().filename().string();
    fs::copy_file(e.path(), seq / name);
    const std::string ts = std::to_string(1000000000LL * ++i);
    rgb += ts + "," + name + "\n";
    nav += ts + ",0.0," + (i % 2 ? "2.0" : "2.5") + "\n";
  }
  WriteFileAtomic(seq / "rgb.csv", rgb);
  WriteFileAtomic(seq / "nav.csv", nav);
  const fs::path idx = Tmp("nav_idx");
  auto r = Cli("index --quiet --vlad-clusters 8 --normalize auto --dataset " + seq.string() +
               " --out " + idx.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto m = ReadJsonFile(idx / "index.json");
  const auto& pre = m.at("producer").at("options").at("preprocess");
  EXPECT_EQ(pre.at("normalize"), "nav") << pre.dump();
  EXPECT_DOUBLE_EQ(pre.at("normalize_altitude_m").get<double>(), 2.0);  // the median
  EXPECT_EQ(ReadJsonFile(idx / "index_summary.json").at("normalize"), "nav");
  // A query without navigation is tried at 24 headings against the upright views (and found);
  // without that search it is described as it is, with a warning that says what that costs.
  const fs::path qout = Tmp("nav_out");
  r = Cli("query --quiet --top-k 2 --index " + idx.string() + " --images " + s.queries.string() +
          " --out " + qout.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("1 of 1 images have no heading (each tried north-up at 24 headings"),
            std::string::npos)
      << r.out;
  EXPECT_NE(ReadFileToString(qout / "matches.csv").find("rgb_0/db_02.jpg,"), std::string::npos);
  r = Cli("query --quiet --top-k 2 --heading-search 0 --index " + idx.string() + " --images " +
          s.queries.string() + " --out " + Tmp("nav_out_plain").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("--no-upright"), std::string::npos) << r.out;
  // A folder has no navigation: --normalize auto is none, --normalize nav says what it lacks.
  r = Cli("index --quiet --vlad-clusters 8 --normalize nav --images " + s.db.string() + " --out " +
          Tmp("nav_folder_idx").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("5 of 5 images have no heading (not rotated)"), std::string::npos) << r.out;
  r = Cli("index --quiet --vlad-clusters 8 --normalize sometimes --images " + s.db.string() +
          " --out " + Tmp("nav_bad_idx").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("--normalize"), std::string::npos) << r.out;
}

TEST(Cli, BadInputsGiveClearErrors) {
  const auto s = testing::WriteSyntheticSurvey(Tmp("survey_bad"), 6, {1});
  const fs::path empty = Tmp("empty_dir");
  auto r = Cli("index --images " + empty.string() + " --out " + Tmp("idx_e").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("no images"), std::string::npos) << r.out;
  // Mixed-in junk is skipped and reported; --strict makes it fatal.
  std::ofstream(s.db / "broken.jpg") << "not a jpeg";
  std::ofstream(s.db / "README.txt") << "notes";
  const fs::path idx = Tmp("idx_bad");
  r = Cli("index --quiet --vlad-clusters 16 --images " + s.db.string() + " --out " + idx.string());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("broken.jpg"), std::string::npos) << r.out;
  r = Cli("index --quiet --strict --vlad-clusters 16 --images " + s.db.string() + " --out " +
          Tmp("idx_strict").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("broken.jpg"), std::string::npos) << r.out;
  // Other features than the index holds.
  r = Cli("query --features orb --index " + idx.string() + " --images " + s.queries.string() +
          " --out " + Tmp("q1").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("rootsift"), std::string::npos) << r.out;
  // --top-k larger than the database is clamped with a warning.
  r = Cli("query --quiet --top-k 50 --index " + idx.string() + " --images " + s.queries.string() +
          " --out " + Tmp("q2").string());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("larger than the database"), std::string::npos) << r.out;
  // Textureless pair: rejected with a reason, exit 0.
  const fs::path flat = Tmp("flat") / "flat.png";
  cv::imwrite(flat.string(), cv::Mat(480, 640, CV_8UC3, cv::Scalar(100, 120, 90)));
  r = Cli("register --json " + flat.string() + " " + flat.string());
  EXPECT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_FALSE(j["accepted"].get<bool>());
  EXPECT_NE(j["reason"].get<std::string>().find("no keypoints"), std::string::npos);
  // A simulator config nested beyond the YAML limit is refused before yaml-cpp parses it.
  const fs::path deep = Tmp("deep_yaml") / "deep.yaml";
  std::ofstream(deep) << "site: " << std::string(100, '[') << "\n";
  r = Cli("simulate --print-config --config " + deep.string() + " --out " +
          Tmp("sim_deep").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("deep.yaml: nested deeper than 64 levels"), std::string::npos) << r.out;
  // The feature cache's bound is a number of MiB, not below 0.
  r = Cli("query --index " + idx.string() + " --images " + s.queries.string() + " --out " +
          Tmp("q_cache").string() + " --feature-cache-mb -1");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("--feature-cache-mb"), std::string::npos) << r.out;
  // An index folder from an older schema.
  auto m = ReadJsonFile(idx / "index.json");
  m["schema_version"] = 0;
  WriteJsonAtomic(idx / "index.json", m);
  r = Cli("query --index " + idx.string() + " --images " + s.queries.string() + " --out " +
          Tmp("q3").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("schema version 0"), std::string::npos) << r.out;
}

// Sharded indexing through the binary: two shards into one folder, then a plain run, give the
// same global.bin and index.json as one run; --merge joins per-shard folders the same way.
TEST(Cli, ShardedIndexMatchesOneRun) {
  const fs::path root = Tmp("shards");
  const auto survey = testing::WriteSyntheticSurvey(root / "survey", 6, {1, 2, 4});
  const std::string base =
      "index --quiet --vlad-clusters 8 --threads 1 --images " + survey.db.string() + " --out ";
  auto r = Cli(base + (root / "one").string());
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* s : {"0/2", "1/2"}) {
    r = Cli(base + (root / "shared").string() + " --shard " + s);
    ASSERT_EQ(r.code, 0) << r.out;
    r = Cli(base + (root / ("part" + std::string(1, s[0]))).string() + " --shard " + s);
    ASSERT_EQ(r.code, 0) << r.out;
  }
  EXPECT_FALSE(fs::exists(root / "shared" / "index.json"));
  EXPECT_FALSE(fs::exists(root / "shared" / "index_summary.json"));
  r = Cli(base + (root / "shared").string());
  ASSERT_EQ(r.code, 0) << r.out;
  r = Cli(base + (root / "merged").string() + " --merge " + (root / "part0").string() + "," +
          (root / "part1").string());
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"index.json", "global.bin", "vocabulary.bin"}) {
    EXPECT_EQ(ReadFileToString(root / "shared" / f), ReadFileToString(root / "one" / f)) << f;
    EXPECT_EQ(ReadFileToString(root / "merged" / f), ReadFileToString(root / "one" / f)) << f;
  }
  r = Cli(base + (root / "merged2").string() + " --merge " + (root / "part0").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("shard 1 of 2 is missing"), std::string::npos) << r.out;
  r = Cli(base + (root / "bad").string() + " --shard 2/2");
  EXPECT_EQ(r.code, 2) << r.out;
  // Queries the same way: two shards joined give the unsharded matches and homographies.
  const std::string q = "query --quiet --threads 1 --index " + (root / "one").string() +
                        " --images " + survey.queries.string() + " --out ";
  r = Cli(q + (root / "q_one").string());
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* s : {"0/2", "1/2"}) {
    r = Cli(q + (root / ("q" + std::string(1, s[0]))).string() + " --shard " + s);
    ASSERT_EQ(r.code, 0) << r.out;
  }
  r = Cli("query --merge " + (root / "q0").string() + "," + (root / "q1").string() + " --out " +
          (root / "q_merged").string());
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"matches.csv", "homographies.json"})
    EXPECT_EQ(ReadFileToString(root / "q_merged" / f), ReadFileToString(root / "q_one" / f)) << f;
}

// The named protocols through the binary on a small simulated survey: the preset's settings reach
// results.json, explicit flags win over it, and a protocol without a radius asks for one.
TEST(Cli, BenchProtocolsSetTheirSettings) {
  const fs::path root = Tmp("bench_protocols");
  auto r = Cli("simulate --quiet --out " + (root / "sim").string() +
               " --seed 5 --preset easy --visits 2 --size-m 3 --images-per-visit 8");
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string base = "bench --quiet --db " + (root / "sim" / "visit_1").string() +
                           " --queries " + (root / "sim" / "visit_2").string() +
                           " --vlad-clusters 16 --methods global,rerank,random";
  r = Cli(base + " --radius-m 1 --protocol underloc-code --out " + (root / "code").string());
  ASSERT_EQ(r.code, 0) << r.out;
  auto j = ReadJsonFile(root / "code" / "results.json");
  EXPECT_EQ(j["protocol"]["name"], "underloc-code");
  EXPECT_EQ(j["protocol"]["ks"].size(), 7u);
  EXPECT_EQ(j["protocol"]["rerank_score"], "matches");
  EXPECT_EQ(j["protocol"]["similarity"], "inverse_squared_l2");
  EXPECT_EQ(j["protocol"]["distance"], "euclidean-3d");  // a local frame has no lat/lon
  const auto& reg = j["configuration"]["query"]["registration"];
  EXPECT_EQ(reg["homography"]["method"], "ransac");
  EXPECT_EQ(reg["homography"]["threshold_px"], 5.0);
  EXPECT_EQ(reg["min_matches"], 10);
  EXPECT_EQ(reg["reprojection_average"], "mean");
  EXPECT_EQ(j["configuration"]["index_producer"]["options"]["preprocess"]["resize"], "area");
  for (const auto& m : j["methods"]) {
    EXPECT_EQ(m["recall_denominator"], "with_positive") << m["name"];
    if (m["name"] == "global") {
      // 100 evenly spaced thresholds over the whole 1/L2² matrix, those accepting nothing
      // dropped: at most 100 points (few when one near-identical pair stretches the range).
      ASSERT_TRUE(m.contains("pr_curve"));
      EXPECT_LE(m.at("pr_curve").size(), 100u);
      EXPECT_GE(m.at("pr_curve").size(), 1u);
    }
  }
  // An explicit flag wins over the preset.
  r = Cli(base + " --radius-m 1 --protocol underloc-code --k 1,5 --rerank-score inliers --out " +
          (root / "code_k").string());
  ASSERT_EQ(r.code, 0) << r.out;
  j = ReadJsonFile(root / "code_k" / "results.json");
  EXPECT_EQ(j["protocol"]["ks"].size(), 2u);
  EXPECT_EQ(j["protocol"]["rerank_score"], "inliers");
  // Footprint ground truth from the simulator's poses (altitude = z, camera-to-world
  // quaternion), with the radius results side by side and every positive pair listed.
  r = Cli(base + " --radius-m 1 --gt footprint --min-overlap 0.4 --out " +
          (root / "footprint").string());
  ASSERT_EQ(r.code, 0) << r.out;
  j = ReadJsonFile(root / "footprint" / "results.json");
  EXPECT_EQ(j["ground_truth_kind"], "footprint");
  EXPECT_EQ(j["footprint"]["queries_with_footprint"], 8);
  EXPECT_TRUE(j["recall_under_radius"].contains("global")) << j["recall_under_radius"];
  const std::string gt_csv = ReadFileToString(root / "footprint" / "ground_truth.csv");
  EXPECT_EQ(gt_csv.rfind("query,db,query_name,db_name,distance_m,overlap,iou\n", 0), 0u);
  EXPECT_GT(std::count(gt_csv.begin(), gt_csv.end(), '\n'), 1);
  EXPECT_NE(ReadFileToString(root / "footprint" / "report.md").find("under the radius"),
            std::string::npos);
  // Three visits: every later one against every earlier one, database indexes shared.
  r = Cli("simulate --quiet --out " + (root / "sim3").string() +
          " --seed 6 --preset easy --visits 3 --size-m 3 --images-per-visit 6");
  ASSERT_EQ(r.code, 0) << r.out;
  r = Cli("bench --quiet --vlad-clusters 16 --methods global,random --radius-m 1 --visits " +
          (root / "sim3" / "visit_1").string() + "," + (root / "sim3" / "visit_2").string() + "," +
          (root / "sim3" / "visit_3").string() + " --out " + (root / "visits").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto vj = ReadJsonFile(root / "visits" / "visits.json");
  ASSERT_EQ(vj["pairs"].size(), 3u);  // 1 vs 2, 1 vs 3, 2 vs 3
  EXPECT_EQ(vj["pairs"][1]["db"], 0);
  EXPECT_EQ(vj["pairs"][1]["query"], 2);
  EXPECT_TRUE(fs::exists(root / "visits" / "v1_vs_v3" / "report.md"));
  EXPECT_TRUE(fs::exists(root / "visits" / "index-v1" / "index.json"));
  const std::string vmd = ReadFileToString(root / "visits" / "visits.md");
  EXPECT_NE(vmd.find("| v3 |"), std::string::npos) << vmd;
  // vpr-eval has its own radius; underloc-code needs the dataset's.
  r = Cli(base + " --protocol vpr-eval --out " + (root / "vpr").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(ReadJsonFile(root / "vpr" / "results.json")["protocol"]["radius_m"], 25.0);
  r = Cli(base + " --protocol underloc-code --out " + (root / "noradius").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--radius-m is required"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace underloc
