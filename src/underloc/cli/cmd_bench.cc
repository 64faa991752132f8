// requires: underloc_workflows
// `underloc bench`: the VPR benchmark protocol (paper §V) on a database and a query set.
#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/cli/flags.h"
#include "underloc/core/error.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/workflows/bench.h"

namespace underloc::cli {
namespace {

struct BenchArgs {
  std::string db, queries, out, title;
  std::vector<std::string> visits;
  std::string protocol = "underloc";
  workflows::BenchOptions options;
};

// The protocol's settings for every option whose flag was not given on the command line (flags
// given explicitly win over the preset).
void ApplyProtocol(const CLI::App& app, BenchArgs& a) {
  const workflows::BenchOptions p = workflows::BenchProtocol(a.protocol);
  workflows::BenchOptions& o = a.options;
  o.protocol = p.protocol;
  auto unset = [&](const char* flag) { return app.count(flag) == 0; };
  if (unset("--radius-m")) {
    const double r = workflows::BenchProtocolRadius(a.protocol);
    if (r <= 0)
      throw OptionError("--radius-m is required: protocol " + a.protocol +
                        " has no default radius (Okinawa 5, Tasman Fracture 10, St Helens 3, "
                        "Eiffel Tower 0.5)");
    o.radius_m = r;
  }
  if (unset("--k")) o.ks = p.ks;
  if (unset("--trials")) o.trials = p.trials;
  if (unset("--distance")) o.distance = p.distance;
  if (unset("--similarity")) o.similarity = p.similarity;
  if (unset("--recall-denominator")) o.recall_denominator = p.recall_denominator;
  if (unset("--pr-thresholds")) o.pr_thresholds = p.pr_thresholds;
  o.pr_num_thresholds = p.pr_num_thresholds;
  if (unset("--pr-area")) o.pr_area = p.pr_area;
  o.top1 = p.top1;
  auto& ip = o.index.preprocess;
  if (unset("--resize")) ip.resize = p.index.preprocess.resize;
  if (unset("--max-long-side")) ip.max_long_side = p.index.preprocess.max_long_side;
  if (unset("--max-short-side")) ip.max_short_side = p.index.preprocess.max_short_side;
  ip.allow_upscale = p.index.preprocess.allow_upscale;
  if (unset("--max-keypoints")) o.index.features.max_keypoints = p.index.features.max_keypoints;
  auto& q = o.query;
  if (unset("--top-k")) q.top_k = p.query.top_k;
  if (unset("--rerank-score")) q.rerank_score = p.query.rerank_score;
  if (unset("--rerank-keypoints")) q.rerank_keypoints = p.query.rerank_keypoints;
  q.global_score_range = p.query.global_score_range;
  auto& r = q.registration;
  const auto& pr = p.query.registration;
  if (unset("--homography")) r.homography.method = pr.homography.method;
  if (unset("--ransac-threshold")) r.homography.threshold_px = pr.homography.threshold_px;
  if (unset("--min-inliers")) r.homography.min_inliers = pr.homography.min_inliers;
  if (unset("--magsac-restarts")) r.homography.restarts = pr.homography.restarts;
  if (unset("--min-matches")) r.min_matches = pr.min_matches;
  if (unset("--reprojection-over")) r.reprojection_over = pr.reprojection_over;
  if (unset("--reprojection-average")) r.reprojection_average = pr.reprojection_average;
  if (unset("--min-inlier-ratio")) r.min_inlier_ratio = pr.min_inlier_ratio;
  if (unset("--chi")) r.max_reprojection_error_px = pr.max_reprojection_error_px;
}

int RunVisits(BenchArgs& a) {
  std::vector<datasets::Sequence> seqs;
  for (const auto& v : a.visits) seqs.push_back(datasets::OpenDataset(v, {}));
  const auto pairs = workflows::RunMultiVisitBench(seqs, a.out, a.options);
  std::cout << "bench over " << seqs.size() << " visits: " << pairs.size() << " pairs\n";
  for (const auto& p : pairs) {
    std::printf("v%d (db) vs v%d:", p.db + 1, p.query + 1);
    for (const auto& r : p.outcome.results)
      std::printf("  %s R@%d %.1f", r.name.c_str(), r.ks[0], 100 * r.headline_recall()[0]);
    std::printf("\n");
  }
  std::cout << "wrote " << a.out << "/visits.md (matrices) and one report per pair\n";
  return 0;
}

int Run(BenchArgs& a) {
  if (!a.visits.empty()) {
    if (!a.db.empty() || !a.queries.empty())
      throw OptionError("--visits replaces --db/--queries; give one or the other");
    return RunVisits(a);
  }
  if (a.db.empty() || a.queries.empty())
    throw OptionError("bench needs --db and --queries (or --visits A,B,C)");
  datasets::DatasetOptions dopt;
  const auto db = datasets::OpenDataset(a.db, dopt);
  const auto q = datasets::OpenDataset(a.queries, dopt);
  const auto o = workflows::RunBench(db, q, a.out, a.options, a.title);
  std::cout << "bench (protocol " << a.options.protocol << "): " << o.ground_truth.num_queries()
            << " queries (" << o.ground_truth.NumQueriesWithPositive() << " with a positive within "
            << a.options.radius_m << " m, "
            << static_cast<double>(o.ground_truth.NumPositivePairs()) /
                   std::max<std::size_t>(1, o.ground_truth.num_queries())
            << " positives per query) against " << o.ground_truth.num_db()
            << " database images; recall over "
            << (a.options.recall_denominator == "all" ? "all queries"
                                                      : "the queries with a positive")
            << "\n";
  std::cout << "method              ";
  for (int k : a.options.ks) std::cout << "  R@" << k << "  ";
  std::cout << "  AP     ms/query\n";
  for (const auto& r : o.results) {
    std::printf("%-20s", r.name.c_str());
    for (double v : r.headline_recall()) std::printf("  %5.1f ", 100 * v);
    std::printf("  %5.3f  %8.1f\n", r.average_precision, r.total_ms_per_query);
  }
  if (!o.results_under_radius.empty()) {
    std::cout << "ground truth: footprint overlap >= " << a.options.min_overlap
              << "; the same methods under the radius ground truth:\n";
    for (const auto& r : o.results_under_radius) {
      std::printf("%-20s", r.name.c_str());
      for (double v : r.headline_recall()) std::printf("  %5.1f ", 100 * v);
      std::printf("\n");
    }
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
      app.add_option("--db", a->db, "Database: a sequence or dataset folder (positions needed)");
      app.add_option("--queries", a->queries, "Queries: a sequence or dataset folder");
      app.add_option("--visits", a->visits,
                     "Three or more visits of one site, earliest first: every later visit against "
                     "every earlier one, with matrix tables (replaces --db/--queries)")
          ->delimiter(',');
      app.add_option("--radius-m", o.radius_m,
                     "Localisation radius in metres (real number; required unless the protocol "
                     "has one)");
      app.add_option("--protocol", a->protocol,
                     "Preset of the evaluation settings: underloc | underloc-code (the authors' "
                     "code) | underloc-paper | vpr-eval (docs/benchmark.md); explicit flags win")
          ->check(CLI::IsMember(workflows::BenchProtocolNames()))
          ->capture_default_str();
      app.add_option("--distance", o.distance,
                     "Ground-truth distance: planar | haversine (lat/lon from UTM)")
          ->check(CLI::IsMember({"planar", "haversine"}))
          ->capture_default_str();
      app.add_option("--gt", o.ground_truth,
                     "Ground truth: radius (distance <= --radius-m) | footprint (seafloor "
                     "footprints overlap >= --min-overlap; needs altitude and heading)")
          ->check(CLI::IsMember({"radius", "footprint"}))
          ->capture_default_str();
      app.add_option("--min-overlap", o.min_overlap,
                     "Footprint ground truth: intersection over the smaller footprint")
          ->capture_default_str();
      app.add_option("--footprint-hfov", o.footprint_hfov_deg,
                     "Horizontal field of view (deg) for footprints of sequences without a "
                     "calibration (aspect 4:3)")
          ->capture_default_str();
      app.add_option("--similarity", o.similarity,
                     "Global methods' confidence: cosine | inverse_squared_l2")
          ->check(CLI::IsMember({"cosine", "inverse_squared_l2"}))
          ->capture_default_str();
      app.add_option("--recall-denominator", o.recall_denominator,
                     "Recall@K over: all (queries) | with_positive")
          ->check(CLI::IsMember({"all", "with_positive"}))
          ->capture_default_str();
      app.add_option("--pr-thresholds", o.pr_thresholds,
                     "PR thresholds: distinct (top-1 scores) | linspace (100 over the score range)")
          ->check(CLI::IsMember({"distinct", "linspace"}))
          ->capture_default_str();
      app.add_option("--pr-area", o.pr_area, "Area under PR: step (AP) | trapezoid")
          ->check(CLI::IsMember({"step", "trapezoid"}))
          ->capture_default_str();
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
      AddViewNormalizeFlags(app, o.index.preprocess);
      AddFeatureFlags(app, o.index.features);
      AddGlobalFlags(app, o.index.global);
      AddPcaFlags(app, o.index.pca);
      AddSearchFlags(app, o.index.search);
      AddMatcherFlags(app, o.query.matcher);
      AddRerankFlags(app, o.query);
      AddRegistrationFlags(app, o.query.registration);
      AddKeepFullResFlag(app, o.index);
      app.callback([a]() {
        a->options.index.threads = a->options.query.threads;
        a->options.index.full_resolution_keypoints =
            a->options.query.registration.refine.full_resolution_keypoints;
        auto& model = a->options.index.global.model;
        if (model.model_dir.empty()) model.model_dir = a->options.index.features.model_dir;
        if (a->options.query.matcher.model_dir.empty())
          a->options.query.matcher.model_dir = a->options.index.features.model_dir;
      });
      // The preset is applied when the command runs, so its errors are reported like any other.
      return [a, &app]() {
        ApplyProtocol(app, *a);
        return Run(*a);
      };
    });

}  // namespace
}  // namespace underloc::cli
