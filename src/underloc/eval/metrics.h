#pragma once
// Benchmark metrics of the VPR protocol (paper §V, reference.md §2): Recall@K, the precision–recall
// curve of the best single match per query with its average precision, the paper's filtered
// precision, and the random guesser (Monte Carlo and closed form).
//
// The input of every metric is a MethodRun: per query a ranked candidate list (database index and
// a confidence, best first, as the method produced it; the order is used as given), optionally
// the reprojection error of the best match, and the time spent per stage. `underloc bench` builds
// one MethodRun per method and calls EvaluateMethod(); everything else is bookkeeping.
//
// Definitions (docs/benchmark.md):
//  - Recall@K = #{queries with ≥1 positive among their first K candidates} / |Q|. Queries without
//    any positive in the database stay in the denominator (as gmberton/VPR-methods-evaluation);
//    recall_at_k_with_positive divides by the number of queries that have a positive instead.
//  - PR curve: each query with a non-empty list predicts its first candidate with its confidence.
//    For each distinct confidence τ (descending) the predictions with confidence ≥ τ are accepted:
//    precision = TP / accepted, recall = TP / #queries with ≥1 positive. Tied confidences enter
//    together (one point per distinct value), so the curve does not depend on the input order.
//  - Average precision = Σ_i (R_i − R_{i−1}) · P_i over those points with R_0 = 0 (step-wise sum,
//    as scikit-learn's average_precision_score; no interpolation). NaN when no query has a
//    positive.
//  - Filtered precision (paper Fig. 3): among the best matches with a finite reprojection error
//    ≤ χ, the share that are true.
//  - Random guesser: for each query draw K distinct database images uniformly, n trials;
//    recall = hits / (|Q|·n). Closed form E[R@K] = mean_q 1 − C(|D|−P_q, K) / C(|D|, K).
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "underloc/eval/ground_truth.h"

namespace underloc::eval {

// One retrieved database image; higher confidence = more confident (similarity, inlier count).
struct Candidate {
  int db_index = -1;
  double confidence = 0.0;
};

// Time a method spent in one stage, summed over all queries.
struct StageTime {
  std::string stage;      // e.g. "global", "rerank", "homography"
  double total_ms = 0.0;  // summed over all queries
};

// What a method produced on a benchmark; the input of EvaluateMethod().
struct MethodRun {
  std::string name;                            // shown in tables, plots and file names
  std::vector<std::vector<Candidate>> ranked;  // per query, best first (may be empty)
  // Optional: per query the reprojection error (px) of the best match; NaN where none was
  // computed. Empty = not available (no filtered precision then).
  std::vector<double> best_reprojection_error_px;
  std::vector<StageTime> timing;  // per stage, summed over queries
  // Optional: the lowest and highest score of the method's whole |D|×|Q| similarity matrix
  // (also the pairs it did not list); "linspace" PR thresholds span this range.
  std::optional<double> score_min = std::nullopt, score_max = std::nullopt;
};

struct EvalOptions {
  std::vector<int> ks = {1, 5, 10, 20};  // Recall@K values, each ≥ 1
  double chi_px = 10.0;                  // reprojection-error gate of the filtered precision
  // Which Recall@K is the headline (MethodResult::headline_recall: tables, plots): "all" =
  // divided by every query, "with_positive" = by the queries that have a positive. With
  // "with_positive" the PR curve counts only those queries as well.
  std::string recall_denominator = "all";
  // PR thresholds: "distinct" = each distinct top-1 confidence; "linspace" = pr_num_thresholds
  // values evenly spaced from the lowest to the highest score of the whole similarity matrix
  // (MethodRun::score_min/max, else of the listed candidates), thresholds accepting nothing left
  // out (the authors' evaluate.py).
  std::string pr_thresholds = "distinct";
  int pr_num_thresholds = 100;  // >= 2, for "linspace"
  // Area under the PR curve (MethodResult::average_precision): "step" = Σ (R_i − R_{i−1}) P_i
  // from R_0 = 0; "trapezoid" = the trapezoid rule over the points (scikit-learn's auc).
  std::string pr_area = "step";
  // The top-1 prediction of a query for the PR curve: "first" = the method's first candidate;
  // "argmax" = the highest confidence, ties to the lowest database index (numpy's argmax over a
  // similarity column).
  std::string top1 = "first";
  void Check() const;  // throws OptionError
};

struct PrPoint {
  double threshold = 0.0;    // confidence τ: predictions with confidence ≥ τ are accepted
  double precision = 0.0;    // TP / accepted
  double recall = 0.0;       // TP / #queries with a positive
  std::size_t accepted = 0;  // predictions with confidence ≥ τ
  std::size_t true_positives = 0;
};

struct FilteredPrecision {
  double chi_px = 10.0;
  std::size_t kept = 0;       // best matches with finite error ≤ χ
  std::size_t kept_true = 0;  // of those, true
  double precision = std::numeric_limits<double>::quiet_NaN();  // kept_true / kept (NaN if 0)
};

// Best match of one query, for trajectory maps and per-query CSVs.
struct BestMatch {
  int db_index = -1;  // −1: the method returned nothing
  double confidence = 0.0;
  bool is_true = false;
  double reprojection_error_px = std::numeric_limits<double>::quiet_NaN();
};

struct RandomGuesser {
  std::uint64_t seed = 0;
  int trials = 0;                      // n per query
  std::vector<double> monte_carlo;     // per K: hits / (|Q|·n)
  std::vector<double> standard_error;  // per K: standard error of the Monte Carlo mean
  std::vector<double> closed_form;     // per K: mean_q 1 − C(|D|−P,K)/C(|D|,K)
};

struct MethodResult {
  std::string name;
  std::size_t num_queries = 0;
  std::size_t num_db = 0;
  std::size_t num_queries_with_positive = 0;
  std::size_t num_queries_with_prediction = 0;  // non-empty candidate list
  std::vector<int> ks;
  std::vector<double> recall_at_k;                // denominator |Q|
  std::vector<double> recall_at_k_with_positive;  // denominator #queries with a positive
  std::vector<PrPoint> pr;                        // descending threshold, ascending recall
  double average_precision = std::numeric_limits<double>::quiet_NaN();
  bool has_filtered_precision = false;
  FilteredPrecision filtered;
  std::vector<StageTime> timing;
  std::string recall_denominator = "all";  // EvalOptions::recall_denominator used
  // recall_at_k or recall_at_k_with_positive, as recall_denominator says.
  const std::vector<double>& headline_recall() const {
    return recall_denominator == "with_positive" ? recall_at_k_with_positive : recall_at_k;
  }
  double total_ms_per_query = 0.0;  // Σ stage total_ms / |Q|
  std::vector<BestMatch> best;      // per query (not written to results.json)
  bool is_random_guesser = false;
  RandomGuesser random;  // valid when is_random_guesser
};

// Recall@K per K (denominator |Q|); also the number of hits per K through `hits` if non-null.
std::vector<double> RecallAtK(const GroundTruth& gt,
                              const std::vector<std::vector<Candidate>>& ranked,
                              const std::vector<int>& ks, std::vector<std::size_t>* hits = nullptr);

// PR points of the best single match per query (see the header comment), and their AP.
std::vector<PrPoint> PrecisionRecallCurve(const GroundTruth& gt,
                                          const std::vector<std::vector<Candidate>>& ranked);
double AveragePrecision(const std::vector<PrPoint>& pr);
// The PR curve as `options` defines it (thresholds, top-1 rule, which queries count), points in
// descending threshold order; with the defaults the same as the function above.
std::vector<PrPoint> PrecisionRecallCurve(const GroundTruth& gt, const MethodRun& run,
                                          const EvalOptions& options);
// Trapezoid-rule area under PR points (any order of thresholds; NaN when a recall is NaN).
double TrapezoidArea(const std::vector<PrPoint>& pr);

FilteredPrecision ComputeFilteredPrecision(const GroundTruth& gt,
                                           const std::vector<std::vector<Candidate>>& ranked,
                                           const std::vector<double>& best_error_px, double chi_px);

// Every metric of one method. Throws underloc::Error when the run does not fit the ground truth
// (query count, database index out of range, error list size).
MethodResult EvaluateMethod(const GroundTruth& gt, const MethodRun& run,
                            const EvalOptions& options);

// Closed-form expected Recall@K of the random guesser, mean over queries of
// 1 − C(|D|−P, K)/C(|D|, K) (product form with log1p for K ≤ 512, lgamma beyond; exact 1 when
// |D|−P < K). K larger than |D| is clamped to |D|.
double RandomRecallClosedForm(const GroundTruth& gt, int k);
// 1 − C(n−p, k)/C(n, k) for one query.
double RandomHitProbability(std::size_t num_db, std::size_t num_positive, int k);

struct RandomGuesserOptions {
  int trials = 1000;        // n draws of K images per query
  std::uint64_t seed = 42;  // the stream of query q, K is seeded from (seed, K, q)
  void Check() const;
};
// The random guesser as a method: Monte Carlo recall (hits / (|Q|·n)) with its standard error
// and the closed form, for each K of `options`. recall_at_k holds the Monte Carlo values.
MethodResult EvaluateRandomGuesser(const GroundTruth& gt, const EvalOptions& options,
                                   const RandomGuesserOptions& random_options);
// A MethodRun of random rankings (k distinct database images per query, confidences uniform in
// [0,1) sorted descending), deterministic in seed; gives the random guesser a PR curve.
MethodRun MakeRandomRun(std::size_t num_db, std::size_t num_queries, int k, std::uint64_t seed);

// A copy of `run` in which queries whose best match has a reprojection error > chi_px (or NaN)
// return nothing (empty list): the hierarchical method "with the χ gate". Name gets `suffix`.
MethodRun GateByReprojectionError(const MethodRun& run, double chi_px,
                                  const std::string& suffix = " +gate");

// Serialisation. ToJson omits the per-query `best` list (see WriteBestMatchesCsv).
nlohmann::json ToJson(const MethodResult& r);
nlohmann::json ToJson(const GroundTruth& gt);

// File name safe form of a method name ("MegaLoc + SP-H" -> "megaloc_sp-h").
std::string MethodSlug(const std::string& name);

// CSV writers (atomic). recall.csv: method,k,recall,recall_with_positive,hits,num_queries.
void WriteRecallCsv(const std::filesystem::path& path, const std::vector<MethodResult>& results);
// pr_<slug>.csv: threshold,precision,recall,accepted,true_positives.
void WritePrCsv(const std::filesystem::path& path, const MethodResult& result);
// timing.csv: method,stage,total_ms,ms_per_query,num_queries (one "total" row per method).
void WriteTimingCsv(const std::filesystem::path& path, const std::vector<MethodResult>& results);
// best_<slug>.csv: query,db_index,confidence,is_true,reprojection_error_px,num_positives.
void WriteBestMatchesCsv(const std::filesystem::path& path, const GroundTruth& gt,
                         const MethodResult& result);

// Writes results.json (`extra` merged at top level: configuration, datasets, machine, …),
// recall.csv, timing.csv, pr_<slug>.csv and best_<slug>.csv for every method into `dir`.
void WriteResultFiles(const std::filesystem::path& dir, const GroundTruth& gt,
                      const std::vector<MethodResult>& results, const nlohmann::json& extra);

}  // namespace underloc::eval
