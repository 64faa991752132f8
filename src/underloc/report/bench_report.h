#pragma once
// Everything `underloc bench` writes once the methods have run:
//   results.json, recall.csv, timing.csv, pr_<slug>.csv, best_<slug>.csv   (eval/metrics.h)
//   recall_at_k.{png,svg}   Recall@K of every method (paper Fig. 5)
//   pr_curves.{png,svg}     PR curves of the best single match (paper Fig. 3 top)
//   trajectory_map.{png,svg} DB/query positions, best matches true/false (paper Fig. 3 bottom)
//   report.md               Table II (R@K, AP, filtered precision) and Table III (ms/query per
//                           stage) layouts with the plots embedded.
//   report.html             the same as one self-contained page (report/html.h)
// `bench` is then a thin loop:
//   GroundTruth gt = GroundTruth::Build(db_xy, query_xy, radius_m);
//   for each method: MethodRun run = ...; results.push_back(EvaluateMethod(gt, run, eval_opts));
//   results.push_back(EvaluateRandomGuesser(gt, eval_opts, {trials, seed}));
//   WriteBenchReport(out_dir, {title, &gt, results, db_xy, query_xy, "", config_json, hardware});
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "underloc/eval/ground_truth.h"
#include "underloc/eval/metrics.h"

namespace underloc::report {

struct BenchReportInput {
  std::string title;                                // e.g. "Okinawa 2016 → 2018, radius 5 m"
  const eval::GroundTruth* ground_truth = nullptr;  // required
  std::vector<eval::MethodResult> results;          // in table order
  std::vector<eval::Point2> db_positions;           // for the trajectory map (metres)
  std::vector<eval::Point2> query_positions;
  // Method whose best matches the map shows; empty = the last method that has predictions and is
  // not the random guesser.
  std::string map_method;
  nlohmann::json extra = nlohmann::json::object();  // configuration, datasets, machine, seed, …
  std::string hardware;  // stated under Table III, e.g. "2-core x86-64, no GPU"
  // What makes a pair positive, e.g. "footprint overlap >= 0.5" (empty: the radius).
  std::string ground_truth_label;
  // The same methods under a second ground truth, shown side by side (e.g. the radius when the
  // footprint is the headline), with its label.
  std::vector<eval::MethodResult> results_alt;
  std::string alt_label;
};

// Writes every file listed above into dir (atomically, file by file). Throws underloc::Error on
// inconsistent input (no ground truth, position counts that do not match it, unknown map_method).
void WriteBenchReport(const std::filesystem::path& dir, const BenchReportInput& input);

// "<CPU model> (<n> hardware threads), <OS>" from /proc/cpuinfo and uname, for results.json's
// `machine` (filled in by WriteBenchReport when the caller's extra has none).
std::string DescribeMachine();

// The two tables alone (Markdown), for other reports.
std::string RecallTableMarkdown(const std::vector<eval::MethodResult>& results);
std::string TimingTableMarkdown(const std::vector<eval::MethodResult>& results);

}  // namespace underloc::report
