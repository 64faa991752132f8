// requires: underloc_workflows
// `underloc plan`: what a benchmark of two position-tagged surveys can show, before downloading.
#include <cstdio>
#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/workflows/plan.h"

namespace underloc::cli {
namespace {

struct PlanArgs {
  std::string db, queries, out;
  workflows::PlanOptions options;
};

int Run(PlanArgs& a) {
  const auto db = datasets::OpenDataset(a.db, {});
  const auto q = datasets::OpenDataset(a.queries, {});
  const auto o = workflows::RunPlan(db, q, a.out, a.options);
  const auto& gt = o.ground_truth.gt;
  std::cout << "plan: " << gt.num_queries() << " queries against " << gt.num_db()
            << " database images, ground truth " << o.ground_truth.kind << " ("
            << o.ground_truth.distance << ")\n";
  std::printf(
      "queries with a positive: %zu (%.1f %%), positives per query: %.1f\n",
      gt.NumQueriesWithPositive(),
      gt.num_queries() ? 100.0 * gt.NumQueriesWithPositive() / gt.num_queries() : 0.0,
      gt.num_queries() ? static_cast<double>(gt.NumPositivePairs()) / gt.num_queries() : 0.0);
  std::cout << "random guesser, closed form:";
  for (std::size_t i = 0; i < a.options.bench.ks.size(); ++i)
    std::printf("  R@%d %.3f", a.options.bench.ks[i], o.random_recall[i]);
  std::cout << "\n";
  std::cout << "database images that are a positive of some query: " << o.db_with_any_positive
            << "; " << o.cover.size() << " of them give every query with a positive one (listed in "
            << a.out << "/download.csv)\n";
  for (const auto& n : o.ground_truth.notes) std::cout << "note: " << n << "\n";
  return 0;
}

CommandRegistrar reg(
    "plan",
    "Before downloading: positives per query, random R@K (closed form), the database images "
    "needed",
    [](CLI::App& app) {
      auto a = std::make_shared<PlanArgs>();
      auto& o = a->options.bench;
      app.add_option("--db", a->db, "Database: a sequence (positions-only is fine)")->required();
      app.add_option("--queries", a->queries, "Queries: a sequence")->required();
      app.add_option("--out", a->out, "Output folder")->required();
      app.add_option("--radius-m", o.radius_m, "Localisation radius in metres")->required();
      app.add_option("--distance", o.distance, "Ground-truth distance: planar | haversine")
          ->check(CLI::IsMember({"planar", "haversine"}))
          ->capture_default_str();
      app.add_option("--gt", o.ground_truth, "Ground truth: radius | footprint")
          ->check(CLI::IsMember({"radius", "footprint"}))
          ->capture_default_str();
      app.add_option("--min-overlap", o.min_overlap,
                     "Footprint ground truth: intersection over the smaller footprint")
          ->capture_default_str();
      app.add_option("--footprint-hfov", o.footprint_hfov_deg,
                     "Horizontal field of view (deg) for sequences without a calibration")
          ->capture_default_str();
      app.add_option("--k", o.ks, "Recall@K values")->delimiter(',')->default_str("1,5,10,20");
      return [a]() { return Run(*a); };
    });

}  // namespace
}  // namespace underloc::cli
