// requires: underloc_workflows
// `underloc query`: relocalise query images against an index.
#include <spdlog/spdlog.h>

#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/cli/flags.h"
#include "underloc/cli/inputs.h"
#include "underloc/core/error.h"
#include "underloc/workflows/query_change.h"

namespace underloc::cli {
namespace {

struct QueryArgs {
  std::string index, images, dataset, out, features;
  IndexOpenOptions open;
  QueryOptions options;
  bool change = false;
  std::string masks_dir;
  std::string shard;               // "I/N"
  std::vector<std::string> merge;  // shard output folders to join
};

int Run(QueryArgs& a) {
  namespace fs = std::filesystem;
  if (!a.merge.empty()) {
    if (!a.index.empty() || !a.images.empty() || !a.dataset.empty())
      throw OptionError("query --merge joins finished shard outputs: give only --merge and --out");
    std::vector<fs::path> parts(a.merge.begin(), a.merge.end());
    MergeQueryOutputs(parts, a.out);
    std::cout << "merged " << parts.size() << " query shards into " << a.out
              << "/{matches.csv,homographies.json,summary.json}\n";
    return 0;
  }
  if (a.index.empty()) throw OptionError("query needs --index (or --merge to join shards)");
  if (a.images.empty() == a.dataset.empty())
    throw OptionError("query needs exactly one of --images and --dataset");
  int shard = 0, shards = 1;
  if (!a.shard.empty()) {
    const auto slash = a.shard.find('/');
    try {
      if (slash == std::string::npos) throw std::invalid_argument("no slash");
      shard = std::stoi(a.shard.substr(0, slash));
      shards = std::stoi(a.shard.substr(slash + 1));
    } catch (const std::exception&) {
      throw OptionError("--shard must be I/N (0 <= I < N), e.g. 0/4; got '" + a.shard + "'");
    }
    if (a.change) throw OptionError("--shard and --change together are not supported yet");
  }
  if (!a.open.models_dir.empty()) a.open.models_dir = fs::absolute(a.open.models_dir).string();
  if (!a.open.global_model.empty())
    a.open.global_model = fs::absolute(a.open.global_model).string();
  const Index index = Index::Open(a.index, a.open);
  const auto& have = index.options().features.type;
  if (!a.features.empty() && a.features != have)
    throw Error("index " + a.index + " was built with features '" + have +
                "', this query asks for '" + a.features + "': rebuild the index with --features " +
                a.features + " or drop --features");
  if (a.options.matcher.model_dir.empty())
    a.options.matcher.model_dir = index.options().features.model_dir;
  std::vector<std::filesystem::path> skipped;
  PreprocessOptions pre;  // receives the query dataset's own calibration
  const auto all_items = CollectImages(a.images, a.dataset, &skipped, &pre);
  const auto items = QueryShardSlice(all_items, shard, shards);
  a.options.calibration = pre.calibration;
  for (const auto& s : skipped) spdlog::warn("not an image, skipped: {}", s.string());
  const auto run = RunQueries(index, items, a.options);
  WriteQueryOutputs(index, run, a.options, a.out);
  if (!a.shard.empty()) WriteQueryShardMarker(a.out, shard, shards, all_items.size(), run);
  if (a.change) {
    workflows::QueryChangeOptions co;
    co.quiet = a.options.quiet;
    if (!a.masks_dir.empty()) {
      co.masks.name = "files";
      co.masks.mask_dir = a.masks_dir;
    }
    std::vector<std::string> errors;
    const int n = workflows::WriteChangeForQueryRun(index, run, a.out, co, &errors);
    for (const auto& e : errors) std::cout << "  change failed: " << e << "\n";
    std::cout << "change: " << n << " registered pairs compared, wrote " << a.out
              << "/change.csv\n";
  }
  int ok = 0, acc = 0;
  for (const auto& r : run.results) {
    ok += r.ok;
    acc += r.accepted();
    if (!r.ok) std::cout << "  failed: " << r.query.key << ": " << r.error << "\n";
  }
  for (const auto& w : run.warnings) std::cout << "  warning: " << w << "\n";
  std::cout << "queried " << ok << "/" << run.results.size() << " images against " << index.size()
            << " (top-" << run.top_k_used << "), " << acc << " accepted, "
            << run.wall_ms / std::max<std::size_t>(1, run.results.size())
            << " ms/query wall; wrote " << a.out
            << "/{matches.csv,homographies.json,summary.json}\n";
  return 0;
}

CommandRegistrar reg(
    "query", "Relocalise query images: global top-K, rerank by inliers, reprojection gate",
    [](CLI::App& app) {
      auto a = std::make_shared<QueryArgs>();
      app.add_option("--index", a->index, "Index folder from `underloc index`")
          ->check(CLI::ExistingDirectory);
      auto* g = app.add_option_group("input", "Query images");
      g->add_option("--images", a->images, "Folder of query images")->check(CLI::ExistingDirectory);
      g->add_option("--dataset", a->dataset, "VSLAM-LAB sequence folder")
          ->check(CLI::ExistingDirectory);
      g->require_option(0, 1);
      app.add_option("--out", a->out, "Output folder")->required();
      app.add_option("--shard", a->shard,
                     "I/N: query the I-th of N slices of the images only (outputs plus "
                     "query_shard.json; join the shards with --merge)");
      app.add_option("--merge", a->merge,
                     "Shard output folders to join into --out (instead of --index and images)")
          ->delimiter(',');
      app.add_option("--top-k", a->options.top_k, "Candidates from global retrieval")
          ->default_val(a->options.top_k);
      app.add_flag("--rerank,!--no-rerank", a->options.rerank, "Rerank candidates by inlier count")
          ->default_val(true);
      AddRerankFlags(app, a->options);
      app.add_option(
             "--heading-search", a->options.heading_search,
             "Queries without a heading against an index of upright north-up views: tried "
             "at N evenly spaced headings, the most similar kept (0: described as they are)")
          ->default_val(a->options.heading_search);
      app.add_option("--features", a->features,
                     "Expected local features (must match the index; default: the index's)");
      app.add_option("--models", a->open.models_dir,
                     "Folder with the index's ONNX model files, when they moved since indexing");
      app.add_option("--global-model", a->open.global_model,
                     "The index's global model file, when it moved since indexing");
      AddSearchQueryFlags(app, a->open);
      AddFeatureCacheFlag(app, a->open);
      app.add_option("--threads", a->options.threads, "Worker threads")
          ->default_val(a->options.threads);
      app.add_option("--parallel", a->options.parallel,
                     "queries: one query per thread (throughput) | within: all threads on one "
                     "query at a time (latency) | auto: within when fewer queries than threads")
          ->default_val(a->options.parallel)
          ->check(CLI::IsMember({"auto", "queries", "within"}));
      app.add_flag("--strict", a->options.strict, "Abort on the first bad query image");
      app.add_flag("--change", a->change,
                   "Compare every accepted best match for change (OUT/change.csv, OUT/change/)");
      app.add_option("--masks", a->masks_dir,
                     "With --change: folder of binary masks <image stem>.png for both sides "
                     "(default: the classical segmenter)");
      app.add_flag("--quiet", a->options.quiet, "No progress output");
      AddMatcherFlags(app, a->options.matcher);
      AddRegistrationFlags(app, a->options.registration);
      return [a]() { return Run(*a); };
    });

}  // namespace
}  // namespace underloc::cli
