#include "underloc/eval/metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"

namespace underloc::eval {
namespace {
namespace fs = std::filesystem;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// 5 database images, 4 queries. q2 has no positive; q3 returns nothing.
GroundTruth SmallGt() { return GroundTruth::FromPositives({{1}, {0, 2}, {}, {4}}, 5); }
std::vector<std::vector<Candidate>> SmallRanked() {
  return {{{3, 0.9}, {1, 0.8}, {2, 0.1}}, {{2, 0.7}, {0, 0.6}}, {{0, 0.95}}, {}};
}

TEST(RecallAtK, QueriesWithoutPositivesStayInTheDenominator) {
  std::vector<std::size_t> hits;
  const auto r = RecallAtK(SmallGt(), SmallRanked(), {1, 2, 5}, &hits);
  // q1 hits at rank 1, q0 at rank 2, q2 (no positive) and q3 (empty list) never: /4.
  EXPECT_DOUBLE_EQ(r[0], 0.25);
  EXPECT_DOUBLE_EQ(r[1], 0.5);
  EXPECT_DOUBLE_EQ(r[2], 0.5);
  EXPECT_EQ(hits, (std::vector<std::size_t>{1, 2, 2}));
  const MethodResult m = EvaluateMethod(SmallGt(), {"m", SmallRanked(), {}, {}}, {{1, 2, 5}});
  EXPECT_EQ(m.num_queries_with_positive, 3u);
  EXPECT_EQ(m.num_queries_with_prediction, 3u);
  EXPECT_DOUBLE_EQ(m.recall_at_k_with_positive[0], 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(m.recall_at_k_with_positive[1], 2.0 / 3.0);
}

TEST(PrecisionRecall, SmallCaseByHand) {
  // Best matches sorted by confidence: q2 0.95 false, q0 0.9 false, q1 0.7 true; 3 queries have
  // a positive.
  const auto pr = PrecisionRecallCurve(SmallGt(), SmallRanked());
  ASSERT_EQ(pr.size(), 3u);
  EXPECT_DOUBLE_EQ(pr[0].threshold, 0.95);
  EXPECT_DOUBLE_EQ(pr[0].precision, 0.0);
  EXPECT_DOUBLE_EQ(pr[0].recall, 0.0);
  EXPECT_EQ(pr[1].accepted, 2u);
  EXPECT_DOUBLE_EQ(pr[2].precision, 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(pr[2].recall, 1.0 / 3.0);
  EXPECT_EQ(pr[2].true_positives, 1u);
  EXPECT_DOUBLE_EQ(AveragePrecision(pr), 1.0 / 9.0);
}

TEST(PrecisionRecall, TiesEnterTogetherAndOrderDoesNotMatter) {
  // 6 queries; positives for q0..q3 and q5; q4 has none; q5 returns nothing.
  const GroundTruth gt = GroundTruth::FromPositives({{0}, {1}, {2}, {3}, {}, {5}}, 6);
  std::vector<std::vector<Candidate>> ranked = {{{0, 0.9}}, {{1, 0.8}}, {{4, 0.8}},
                                                {{3, 0.5}}, {{0, 0.3}}, {}};
  // τ=0.9: 1/1 TP, R 1/5; τ=0.8: 2/3, R 2/5; τ=0.5: 3/4, R 3/5; τ=0.3: 3/5, R 3/5.
  // AP = 0.2·1 + 0.2·(2/3) + 0.2·0.75 + 0·0.6 = 29/60.
  auto pr = PrecisionRecallCurve(gt, ranked);
  ASSERT_EQ(pr.size(), 4u);
  EXPECT_DOUBLE_EQ(pr[1].precision, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(pr[1].recall, 0.4);
  EXPECT_DOUBLE_EQ(pr[2].precision, 0.75);
  EXPECT_DOUBLE_EQ(pr[3].precision, 0.6);
  EXPECT_DOUBLE_EQ(pr[3].recall, 0.6);
  EXPECT_NEAR(AveragePrecision(pr), 29.0 / 60.0, 1e-15);
  std::swap(ranked[1], ranked[2]);  // swapping the tied queries' lists changes nothing
  std::vector<std::vector<int>> pos = {{0}, {2}, {1}, {3}, {}, {5}};
  const auto pr2 = PrecisionRecallCurve(GroundTruth::FromPositives(pos, 6), ranked);
  EXPECT_NEAR(AveragePrecision(pr2), 29.0 / 60.0, 1e-15);
}

TEST(PrecisionRecall, NoPositiveAnywhereGivesNanAp) {
  const GroundTruth gt = GroundTruth::FromPositives({{}, {}}, 3);
  const auto pr = PrecisionRecallCurve(gt, {{{0, 1.0}}, {{1, 0.5}}});
  EXPECT_TRUE(std::isnan(AveragePrecision(pr)));
}

TEST(FilteredPrecision, ShareTrueAmongGatedBestMatches) {
  const GroundTruth gt = GroundTruth::FromPositives({{0}, {1}, {2}, {3}, {}, {5}}, 6);
  const std::vector<std::vector<Candidate>> ranked = {{{0, 0.9}}, {{1, 0.8}}, {{4, 0.8}},
                                                      {{3, 0.5}}, {{0, 0.3}}, {}};
  // Kept (error ≤ 10): q0 true (2), q1 true (10, inclusive), q2 false (5); dropped q3 (11), q4
  // (NaN), q5 (no match). Precision 2/3.
  const std::vector<double> err = {2.0, 10.0, 5.0, 11.0, kNaN, kNaN};
  const FilteredPrecision f = ComputeFilteredPrecision(gt, ranked, err, 10.0);
  EXPECT_EQ(f.kept, 3u);
  EXPECT_EQ(f.kept_true, 2u);
  EXPECT_DOUBLE_EQ(f.precision, 2.0 / 3.0);
  EXPECT_THROW(ComputeFilteredPrecision(gt, ranked, {1.0}, 10.0), Error);

  const MethodRun run{"h", ranked, err, {{"rerank", 60.0}}};
  const MethodRun gated = GateByReprojectionError(run, 10.0);
  EXPECT_EQ(gated.name, "h +gate");
  EXPECT_TRUE(gated.ranked[3].empty());
  EXPECT_TRUE(gated.ranked[4].empty());
  EXPECT_FALSE(gated.ranked[1].empty());
  const MethodResult m = EvaluateMethod(gt, gated, {});
  EXPECT_DOUBLE_EQ(m.total_ms_per_query, 10.0);
  // Gated R@1: q0 and q1 hit, /6.
  EXPECT_DOUBLE_EQ(m.recall_at_k[0], 2.0 / 6.0);
}

TEST(RandomGuesser, ClosedFormByHand) {
  // D=10, P=2, K=3: 1 − C(8,3)/C(10,3) = 1 − 56/120 = 8/15.
  EXPECT_NEAR(RandomHitProbability(10, 2, 3), 8.0 / 15.0, 1e-15);
  EXPECT_NEAR(RandomHitProbability(10, 1, 1), 0.1, 1e-15);
  EXPECT_EQ(RandomHitProbability(10, 0, 3), 0.0);
  EXPECT_EQ(RandomHitProbability(10, 9, 3), 1.0);   // only 1 negative: any 3 draws hit
  EXPECT_EQ(RandomHitProbability(10, 2, 50), 1.0);  // K clamped to |D|
  // Mean over queries: (8/15 + 0) / 2.
  const GroundTruth gt = GroundTruth::FromPositives({{0, 1}, {}}, 10);
  EXPECT_NEAR(RandomRecallClosedForm(gt, 3), 4.0 / 15.0, 1e-15);
}

TEST(RandomGuesser, ClosedFormStableFor100kDatabase) {
  // D = 100000, P = 1, K = 1 is exactly 1e-5; the lgamma branch (K > 512) agrees with the
  // product form computed in long double.
  EXPECT_NEAR(RandomHitProbability(100000, 1, 1), 1e-5, 1e-18);
  for (int k : {10, 1000, 20000}) {
    long double log_ratio = 0;
    for (int i = 0; i < k; ++i) log_ratio += std::log1p(-50.0L / (100000.0L - i));
    const double expect = static_cast<double>(-std::expm1(log_ratio));
    EXPECT_NEAR(RandomHitProbability(100000, 50, k), expect, 1e-9) << "K " << k;
  }
}

TEST(RandomGuesser, MonteCarloAgreesWithClosedFormWithinThreeSigma) {
  std::mt19937_64 rng(3);
  std::vector<std::vector<int>> pos(60);
  for (std::size_t q = 0; q < pos.size(); ++q) {
    const int p = static_cast<int>(q % 7);  // 0..6 positives
    for (int i = 0; i < p; ++i) pos[q].push_back(static_cast<int>((q * 13 + i * 29) % 200));
  }
  const GroundTruth gt = GroundTruth::FromPositives(pos, 200);
  const MethodResult r = EvaluateRandomGuesser(gt, {{1, 5, 10, 50}}, {2000, 11});
  ASSERT_TRUE(r.is_random_guesser);
  for (std::size_t i = 0; i < r.ks.size(); ++i) {
    EXPECT_GT(r.random.standard_error[i], 0.0);
    EXPECT_LE(std::abs(r.random.monte_carlo[i] - r.random.closed_form[i]),
              3.0 * r.random.standard_error[i])
        << "K " << r.ks[i];
  }
  // Deterministic in the seed.
  const MethodResult again = EvaluateRandomGuesser(gt, {{1, 5, 10, 50}}, {2000, 11});
  EXPECT_EQ(again.random.monte_carlo, r.random.monte_carlo);
  // The random run is a valid method too.
  const MethodRun run = MakeRandomRun(200, 60, 10, 5);
  const MethodResult m = EvaluateMethod(gt, run, {{1, 10}});
  EXPECT_EQ(m.pr.size(), 60u);
  EXPECT_LE(std::abs(m.recall_at_k[1] - r.random.closed_form[2]), 0.25);
}

TEST(Eval, BadInputThrows) {
  const GroundTruth gt = SmallGt();
  EXPECT_THROW(EvaluateMethod(gt, {"m", {{}}, {}, {}}, {}), Error);  // 1 list for 4 queries
  EXPECT_THROW(EvaluateMethod(gt, {"m", {{{7, 1.0}}, {}, {}, {}}, {}, {}}, {}), Error);
  EXPECT_THROW(EvaluateMethod(gt, {"m", {{{0, kNaN}}, {}, {}, {}}, {}, {}}, {}), Error);
  EXPECT_THROW(EvaluateMethod(gt, {"m", SmallRanked(), {}, {}}, {{0}}), OptionError);
  EXPECT_THROW(EvaluateRandomGuesser(gt, {}, {0, 1}), OptionError);
}

TEST(Eval, WritesResultFiles) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "eval_results";
  fs::remove_all(dir);
  const GroundTruth gt = SmallGt();
  std::vector<MethodResult> rs;
  rs.push_back(
      EvaluateMethod(gt, {"MegaLoc + SP-H", SmallRanked(), {}, {{"global", 8.0}}}, {{1, 2}}));
  rs.push_back(EvaluateRandomGuesser(gt, {{1, 2}}, {100, 1}));
  WriteResultFiles(dir, gt, rs, {{"seed", 1}});
  EXPECT_EQ(MethodSlug("MegaLoc + SP-H"), "megaloc_sp-h");
  for (const char* f : {"results.json", "recall.csv", "timing.csv", "pr_megaloc_sp-h.csv",
                        "pr_random_guesser.csv", "best_megaloc_sp-h.csv"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  }
  const auto j = ReadJsonFile(dir / "results.json");
  EXPECT_EQ(j["seed"], 1);
  EXPECT_DOUBLE_EQ(j["methods"][0]["recall_at_k"]["2"].get<double>(), 0.5);
  EXPECT_NEAR(j["methods"][0]["average_precision"].get<double>(), 1.0 / 9.0, 1e-12);
  EXPECT_TRUE(j["methods"][1].contains("random_guesser"));
  const std::string recall = ReadFileToString(dir / "recall.csv");
  EXPECT_NE(recall.find("MegaLoc + SP-H,1,0.25,0.3333333333,1,4"), std::string::npos) << recall;
  const std::string timing = ReadFileToString(dir / "timing.csv");
  EXPECT_NE(timing.find("MegaLoc + SP-H,global,8,2,4"), std::string::npos) << timing;
}

// Timing note for docs/benchmark.md (no assertion): run with --gtest_also_run_disabled_tests.
TEST(Eval, DISABLED_TimingBookkeeping10k) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0.0, 100.0);
  std::vector<Point2> db(10000), q(10000);
  for (auto& p : db) p = {u(rng), u(rng)};
  for (auto& p : q) p = {u(rng), u(rng)};
  const GroundTruth gt = GroundTruth::Build(db, q, 5.0);
  Stopwatch sw;
  const MethodRun run = MakeRandomRun(db.size(), q.size(), 20, 3);
  const MethodResult m = EvaluateMethod(gt, run, {{1, 5, 10, 20}});
  std::cout << "EvaluateMethod 10k queries x 20 candidates: " << sw.ElapsedMs() << " ms\n";
  sw.Reset();
  const MethodResult r = EvaluateRandomGuesser(gt, {{1, 5, 10, 20}}, {1000, 1});
  std::cout << "random guesser 10k queries, |D| 10k, n 1000, K 1/5/10/20: " << sw.ElapsedMs()
            << " ms; MC " << r.random.monte_carlo[3] << " closed form " << r.random.closed_form[3]
            << " se " << r.random.standard_error[3] << "\n";
}

// The authors' evaluate.py by hand: queries without a positive left out, the top-1 the highest
// confidence with ties to the lowest database index, 100 (here 5) thresholds from the matrix
// minimum to its maximum, thresholds accepting nothing dropped, trapezoid area.
TEST(Protocol, AuthorsPrCurveByHand) {
  const GroundTruth gt = GroundTruth::FromPositives({{1}, {}, {3}, {0, 4}}, 5);
  MethodRun run;
  run.name = "m";
  run.ranked = {{{1, 0.9}, {2, 0.5}}, {{2, 0.8}}, {{3, 0.4}, {0, 0.4}}, {{4, 0.2}}};
  run.score_min = -1.0;  // e.g. pairs the method never scored
  run.score_max = 1.0;
  EvalOptions o;
  o.ks = {1};
  o.recall_denominator = "with_positive";
  o.pr_thresholds = "linspace";
  o.pr_num_thresholds = 5;  // -1, -0.5, 0, 0.5, 1
  o.pr_area = "trapezoid";
  o.top1 = "argmax";
  const MethodResult r = EvaluateMethod(gt, run, o);
  // t = 1 accepts nothing (dropped); t = 0.5 accepts q0 (true); t <= 0 accepts q0, q2 (argmax
  // of the tie 0.4 is db 0: false) and q3 (true). q1 has no positive and does not count.
  ASSERT_EQ(r.pr.size(), 4u);
  EXPECT_DOUBLE_EQ(r.pr[0].threshold, 0.5);
  EXPECT_DOUBLE_EQ(r.pr[0].precision, 1.0);
  EXPECT_DOUBLE_EQ(r.pr[0].recall, 1.0 / 3);
  for (std::size_t i = 1; i < 4; ++i) {
    EXPECT_EQ(r.pr[i].accepted, 3u);
    EXPECT_DOUBLE_EQ(r.pr[i].precision, 2.0 / 3);
    EXPECT_DOUBLE_EQ(r.pr[i].recall, 2.0 / 3);
  }
  EXPECT_DOUBLE_EQ(r.pr[3].threshold, -1.0);
  EXPECT_NEAR(r.average_precision, (1.0 / 3) * (1.0 + 2.0 / 3) / 2, 1e-12);  // 5/18
  // Recall@1 follows the method's order (db 3 first for q2): 3 of 4 queries, 3 of 3 valid.
  EXPECT_DOUBLE_EQ(r.recall_at_k[0], 0.75);
  EXPECT_DOUBLE_EQ(r.recall_at_k_with_positive[0], 1.0);
  EXPECT_DOUBLE_EQ(r.headline_recall()[0], 1.0);
  EXPECT_EQ(ToJson(r)["recall_denominator"], "with_positive");
}

// Our default on the same run, by hand: every query with a prediction counts, one point per
// distinct top-1 confidence, step-wise average precision.
TEST(Protocol, DefaultPrCurveByHand) {
  const GroundTruth gt = GroundTruth::FromPositives({{1}, {}, {3}, {0, 4}}, 5);
  MethodRun run;
  run.name = "m";
  run.ranked = {{{1, 0.9}, {2, 0.5}}, {{2, 0.8}}, {{3, 0.4}, {0, 0.4}}, {{4, 0.2}}};
  EvalOptions o;
  o.ks = {1};
  const MethodResult r = EvaluateMethod(gt, run, o);
  ASSERT_EQ(r.pr.size(), 4u);
  const double p[] = {1.0, 0.5, 2.0 / 3, 0.75}, rc[] = {1.0 / 3, 1.0 / 3, 2.0 / 3, 1.0};
  for (int i = 0; i < 4; ++i) {
    EXPECT_DOUBLE_EQ(r.pr[i].precision, p[i]) << i;
    EXPECT_DOUBLE_EQ(r.pr[i].recall, rc[i]) << i;
  }
  EXPECT_NEAR(r.average_precision, 1.0 / 3 + (1.0 / 3) * (2.0 / 3) + (1.0 / 3) * 0.75, 1e-12);
  EXPECT_DOUBLE_EQ(r.headline_recall()[0], 0.75);
  EvalOptions bad;
  bad.pr_area = "simpson";
  EXPECT_THROW(bad.Check(), OptionError);
  bad = {};
  bad.recall_denominator = "some";
  EXPECT_THROW(bad.Check(), OptionError);
}

}  // namespace
}  // namespace underloc::eval
