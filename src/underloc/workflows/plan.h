#pragma once
// `underloc plan`: what a benchmark of two surveys can show before any image is downloaded, from
// positions and navigation alone (e.g. `import squidle --positions-only`): how many queries have a
// positive and how many, the random guesser's Recall@K in closed form, and a small set of
// database images that gives every query a positive (greedy set cover), so a user downloads those
// and the queries, not the whole campaign.
#include <filesystem>
#include <string>
#include <vector>

#include "underloc/datasets/sequence.h"
#include "underloc/workflows/bench.h"

namespace underloc::workflows {

struct PlanOptions {
  // Ground-truth settings (radius_m, distance, ground_truth, min_overlap, footprint_*) and ks are
  // used; the method settings are not.
  BenchOptions bench;
  void Check() const;
};

struct PlanOutcome {
  BenchGroundTruth ground_truth;
  std::vector<double> random_recall;  // closed form, per bench.ks
  // Database rows (into ground_truth.db_image) chosen so that every query with a positive has one
  // among them, in the greedy order (most newly covered queries first; ties: lower row).
  std::vector<int> cover;
  std::vector<std::size_t> cover_gain;   // queries newly covered by each chosen image
  std::size_t db_with_any_positive = 0;  // database images that are a positive of some query
};

// Greedy set cover of the queries that have a positive (exact greedy, ln n approximation).
std::vector<int> GreedyCover(const eval::GroundTruth& gt,
                             std::vector<std::size_t>* gains = nullptr);

// Computes the plan and writes OUT/plan.json, OUT/download.csv (the cover: name, source, queries
// covered) and OUT/ground_truth.csv. Throws Error when a sequence has no position.
PlanOutcome RunPlan(const datasets::Sequence& db, const datasets::Sequence& queries,
                    const std::filesystem::path& out, const PlanOptions& options);

}  // namespace underloc::workflows
