#pragma once
// `underloc bench`: the SQUIDLE+ VPR benchmark protocol (paper §V) on two position-tagged image
// sets: ground truth by radius, every method run, all metrics, plots and report
// (docs/benchmark.md).
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "underloc/datasets/sequence.h"
#include "underloc/eval/ground_truth.h"
#include "underloc/eval/metrics.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"

namespace underloc::workflows {

struct BenchOptions {
  double radius_m = 5.0;                 // positive when planar distance <= radius_m (> 0)
  std::vector<int> ks = {1, 5, 10, 20};  // Recall@K
  // Methods: global (descriptor alone), rerank (global top-K + inlier rerank), rerank_gate (same,
  // best match dropped when its reprojection error > chi), bruteforce (every query x every DB
  // image, ranked by inliers), random (Monte Carlo + closed form). global, rerank and rerank_gate
  // take an optional global descriptor, "global:NAME" (e.g. global:vlad,global:megaloc): without
  // one they use index.global; with another, an index of it is built in OUT/index-NAME (the local
  // features hard-linked from OUT/index) and its queries written to OUT/query-NAME. The learned
  // model options of index.global.model (file, size, normalisation) serve the learned descriptor
  // asked for; further learned ones find their file in index.global.model.model_dir.
  std::vector<std::string> methods = {"global", "rerank", "rerank_gate", "bruteforce", "random"};
  long long max_pairs = 20000;  // bruteforce is skipped (with a note) above |Q| x |D| pairs
  int trials = 1000;            // random guesser Monte Carlo trials per query
  uint64_t seed = 42;           // random guesser seed
  IndexOptions index;           // database index (built or resumed in OUT/index)
  QueryOptions query;           // top_k = rerank candidates, registration, threads
  bool quiet = false;
  void Check() const;
};

struct BenchOutcome {
  eval::GroundTruth ground_truth;
  std::vector<eval::MethodResult> results;
  QueryRun query_run;                    // the hierarchical method's run (for further stages)
  std::vector<std::size_t> db_image;     // index row -> image in the DB sequence
  std::vector<std::size_t> query_image;  // query row -> image in the query sequence
  std::vector<std::string> notes;        // e.g. skipped methods
};

// Runs the benchmark and writes OUT/{results.json, recall.csv, timing.csv, pr_*.csv, best_*.csv,
// plots, report.md}, OUT/index/ and OUT/query/{matches.csv, homographies.json, summary.json}.
// Images without a position are left out (counted in results.json).
BenchOutcome RunBench(const datasets::Sequence& db, const datasets::Sequence& queries,
                      const std::filesystem::path& out, const BenchOptions& options,
                      const std::string& title = "");

}  // namespace underloc::workflows
