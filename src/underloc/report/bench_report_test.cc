// The bench bookkeeping end to end on a synthetic dataset: ground truth from positions, three
// methods, the random guesser, every output file, and consistency of the numbers.
#include "underloc/report/bench_report.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::report {
namespace {

int CountOf(const std::string& s, const std::string& what) {
  int n = 0;
  for (std::size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}
namespace fs = std::filesystem;
using namespace underloc::eval;

TEST(BenchReport, SyntheticEndToEnd) {
  // DB: a lawnmower of 3 lines × 40 images, 1 m apart; queries: 30 points, some far away.
  std::vector<Point2> db, q;
  for (int line = 0; line < 3; ++line) {
    for (int i = 0; i < 40; ++i) db.push_back({static_cast<double>(i), 5.0 * line});
  }
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> ux(-5, 45), uy(-3, 13);
  for (int i = 0; i < 30; ++i) q.push_back({ux(rng), uy(rng)});
  const GroundTruth gt = GroundTruth::Build(db, q, 1.5);
  ASSERT_GT(gt.NumQueriesWithPositive(), 5u);
  ASSERT_LT(gt.NumQueriesWithPositive(), 30u);

  // Oracle: the whole database ranked by distance (confidence = −distance).
  MethodRun oracle{"Oracle", {}, {}, {{"global", 30.0}}};
  MethodRun noisy{"Noisy + rerank", {}, {}, {{"global", 15.0}, {"rerank", 90.0}}};
  std::normal_distribution<double> noise(0.0, 3.0);
  for (std::size_t i = 0; i < q.size(); ++i) {
    std::vector<Candidate> all, rough;
    for (std::size_t d = 0; d < db.size(); ++d) {
      const double dist = std::hypot(db[d].x_m - q[i].x_m, db[d].y_m - q[i].y_m);
      all.push_back({static_cast<int>(d), -dist});
      rough.push_back({static_cast<int>(d), -dist + noise(rng)});
    }
    auto by_conf = [](const Candidate& a, const Candidate& b) {
      return a.confidence > b.confidence;
    };
    std::sort(all.begin(), all.end(), by_conf);
    std::sort(rough.begin(), rough.end(), by_conf);
    rough.resize(10);
    oracle.ranked.push_back(all);
    noisy.ranked.push_back(rough);
    noisy.best_reprojection_error_px.push_back(i % 3 == 0 ? 25.0 : 2.0);
  }
  EvalOptions eo;
  eo.ks = {1, 5, 10, 20, static_cast<int>(db.size())};
  std::vector<MethodResult> results;
  results.push_back(EvaluateMethod(gt, oracle, eo));
  results.push_back(EvaluateMethod(gt, noisy, eo));
  results.push_back(EvaluateMethod(gt, GateByReprojectionError(noisy, eo.chi_px), eo));
  results.push_back(EvaluateRandomGuesser(gt, eo, {500, 9}));

  BenchReportInput in;
  in.title = "synthetic lawnmower, radius 1.5 m";
  in.ground_truth = &gt;
  in.results = results;
  in.db_positions = db;
  in.query_positions = q;
  in.hardware = "test machine";
  in.extra = {{"seed", 9}, {"datasets", {{"db", "synthetic"}, {"queries", "synthetic"}}}};
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "bench_report";
  fs::remove_all(dir);
  WriteBenchReport(dir, in);
  for (const char* f : {"results.json", "recall.csv", "timing.csv", "report.md", "recall_at_k.png",
                        "recall_at_k.svg", "pr_curves.png", "pr_curves.svg", "trajectory_map.png",
                        "trajectory_map.svg", "pr_oracle.csv", "pr_noisy_rerank.csv",
                        "pr_noisy_rerank_gate.csv", "pr_random_guesser.csv", "best_oracle.csv"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
    EXPECT_GT(fs::file_size(dir / f), 10u) << f;
  }
  // report.html: the same content with the three plots embedded, nothing left to fetch.
  const std::string html = ReadFileToString(dir / "report.html");
  EXPECT_EQ(CountOf(html, "src=\"data:image/png;base64,"), 3);
  EXPECT_EQ(html.find("is missing"), std::string::npos);
  EXPECT_NE(html.find("<th>Method</th>"), std::string::npos);
  const auto j = ReadJsonFile(dir / "results.json");
  EXPECT_EQ(j["seed"], 9);
  EXPECT_FALSE(j["machine"].get<std::string>().empty());
  EXPECT_EQ(j["hardware"], "test machine");
  EXPECT_EQ(j["ground_truth"]["num_queries_with_positive"], gt.NumQueriesWithPositive());
  const double share = static_cast<double>(gt.NumQueriesWithPositive()) / gt.num_queries();
  for (const auto& m : j["methods"]) {
    double prev = 0.0;
    for (int k : eo.ks) {
      const double r = m["recall_at_k"][std::to_string(k)].get<double>();
      EXPECT_GE(r, prev - 1e-12) << m["name"] << " K " << k;  // non-decreasing in K
      EXPECT_LE(r, share + 1e-12);
      prev = r;
    }
  }
  // R@|D| equals the share of queries with a positive (oracle and random guesser, which see all).
  EXPECT_DOUBLE_EQ(j["methods"][0]["recall_at_k"][std::to_string(db.size())].get<double>(), share);
  EXPECT_DOUBLE_EQ(j["methods"][0]["recall_at_k"]["1"].get<double>(), share);  // oracle
  EXPECT_NEAR(
      j["methods"][3]["random_guesser"]["closed_form"][std::to_string(db.size())].get<double>(),
      share, 1e-12);
  // Oracle: queries with a positive answer truly and with higher confidence (−distance) than the
  // queries without one, so precision is 1 until recall reaches 1: AP = 1.
  EXPECT_DOUBLE_EQ(j["methods"][0]["average_precision"].get<double>(), 1.0);
  EXPECT_EQ(j["methods"][1]["filtered_precision"]["kept"], 20);  // 2 of every 3 queries
  EXPECT_DOUBLE_EQ(j["methods"][1]["total_ms_per_query"].get<double>(), 3.5);
  const std::string md = ReadFileToString(dir / "report.md");
  EXPECT_NE(md.find("| Oracle |"), std::string::npos);
  EXPECT_NE(md.find("R@10 (%)"), std::string::npos);
  EXPECT_NE(md.find("![Recall@K](recall_at_k.png)"), std::string::npos);
  EXPECT_NE(md.find("| Noisy + rerank | 0.5 | 3.0 | 3.5 |"), std::string::npos) << md;
  EXPECT_NE(md.find("Hardware: test machine."), std::string::npos);
  const std::string timing = ReadFileToString(dir / "timing.csv");
  EXPECT_NE(timing.find("Noisy + rerank,rerank,90,3,30"), std::string::npos) << timing;

  in.map_method = "nope";
  EXPECT_THROW(WriteBenchReport(dir, in), Error);
  in.map_method.clear();
  in.query_positions.pop_back();
  EXPECT_THROW(WriteBenchReport(dir, in), Error);
}

}  // namespace
}  // namespace underloc::report
