// requires: underloc_workflows
// `underloc bench`: the VPR benchmark protocol (paper §V) on a database and a query set.
#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/cli/flags.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/workflows/bench.h"

namespace underloc::cli {
namespace {

struct BenchArgs {
  std::string db, queries, out, title;
  workflows::BenchOptions options;
};

int Run(BenchArgs& a) {
  datasets::DatasetOptions dopt;
  const auto db = datasets::OpenDataset(a.db, dopt);
  const auto q = datasets::OpenDataset(a.queries, dopt);
  const auto o = workflows::RunBench(db, q, a.out, a.options, a.title);
  std::cout << "bench: " << o.ground_truth.num_queries() << " queries ("
            << o.ground_truth.NumQueriesWithPositive() << " with a positive within "
            << a.options.radius_m << " m) against " << o.ground_truth.num_db()
            << " database images\n";
  std::cout << "method              ";
  for (int k : a.options.ks) std::cout << "  R@" << k << "  ";
  std::cout << "  AP     ms/query\n";
  for (const auto& r : o.results) {
    std::printf("%-20s", r.name.c_str());
    for (double v : r.recall_at_k) std::printf("  %5.1f ", 100 * v);
    std::printf("  %5.3f  %8.1f\n", r.average_precision, r.total_ms_per_query);
  }
  for (const auto& n : o.notes) std::cout << "note: " << n << "\n";
  std::cout << "wrote " << a.out
            << "/report.md (and results.json, recall.csv, pr_*.csv, timing.csv, "
            << "plots)\n";
  return 0;
}

CommandRegistrar reg(
    "bench", "VPR benchmark: GPS-radius ground truth, Recall@K, PR/AP, random and brute force",
    [](CLI::App& app) {
      auto a = std::make_shared<BenchArgs>();
      auto& o = a->options;
      app.add_option("--db", a->db, "Database: a sequence or dataset folder (positions needed)")
          ->required();
      app.add_option("--queries", a->queries, "Queries: a sequence or dataset folder")->required();
      app.add_option("--radius-m", o.radius_m, "Localisation radius in metres (real number)")
          ->required();
      app.add_option("--out", a->out, "Report folder")->required();
      app.add_option("--title", a->title, "Report title");
      app.add_option("--methods", o.methods,
                     "Methods: global rerank rerank_gate bruteforce random; the first three also "
                     "as METHOD:GLOBAL to compare global descriptors (global:vlad,global:megaloc)")
          ->delimiter(',')
          ->default_str("global,rerank,rerank_gate,bruteforce,random");
      app.add_option("--k", o.ks, "Recall@K values")->delimiter(',')->default_str("1,5,10,20");
      app.add_option("--top-k", o.query.top_k, "Candidates reranked by the hierarchical method")
          ->default_val(o.query.top_k);
      app.add_option("--max-pairs", o.max_pairs, "Skip brute force above this many pairs")
          ->default_val(o.max_pairs);
      app.add_option("--trials", o.trials, "Random guesser Monte Carlo trials per query")
          ->default_val(o.trials);
      app.add_option("--random-seed", o.seed, "Random guesser seed")->default_val(o.seed);
      app.add_option("--threads", o.query.threads,
                     "Worker threads (default 1, so every method is timed on one core alike)")
          ->default_val(1);
      app.add_flag("--quiet", o.quiet, "No progress output");
      AddPreprocessFlags(app, o.index.preprocess);
      AddFeatureFlags(app, o.index.features);
      AddGlobalFlags(app, o.index.global);
      AddPcaFlags(app, o.index.pca);
      AddMatcherFlags(app, o.query.matcher);
      AddRegistrationFlags(app, o.query.registration);
      app.callback([a]() {
        a->options.index.threads = a->options.query.threads;
        auto& model = a->options.index.global.model;
        if (model.model_dir.empty()) model.model_dir = a->options.index.features.model_dir;
        if (a->options.query.matcher.model_dir.empty())
          a->options.query.matcher.model_dir = a->options.index.features.model_dir;
      });
      return [a]() { return Run(*a); };
    });

}  // namespace
}  // namespace underloc::cli
