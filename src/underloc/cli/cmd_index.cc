// `underloc index`: compute and store local features and global descriptors of a database.
#include <spdlog/spdlog.h>

#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/cli/flags.h"
#include "underloc/cli/inputs.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::cli {
namespace {

struct IndexArgs {
  std::string images, dataset, out;
  std::string shard;               // "I/N"
  std::vector<std::string> merge;  // shard folders of `index merge`
  IndexOptions options;
};

// "I/N" -> shard I of N (0-based I).
void ParseShard(const std::string& text, IndexOptions* o) {
  const auto slash = text.find('/');
  try {
    if (slash == std::string::npos) throw std::invalid_argument("no slash");
    std::size_t used = 0;
    o->shard = std::stoi(text.substr(0, slash), &used);
    if (used != slash) throw std::invalid_argument("junk");
    const std::string n = text.substr(slash + 1);
    o->shards = std::stoi(n, &used);
    if (used != n.size()) throw std::invalid_argument("junk");
  } catch (const std::exception&) {
    throw OptionError("--shard must be I/N (0 <= I < N), e.g. 0/4; got '" + text + "'");
  }
  o->features_only = true;
  o->Check();
}

int Run(IndexArgs& a) {
  namespace fs = std::filesystem;
  if (!a.options.features.model_dir.empty())
    a.options.features.model_dir = fs::absolute(a.options.features.model_dir).string();
  auto& model = a.options.global.model;
  if (model.model_dir.empty()) model.model_dir = a.options.features.model_dir;
  if (!model.model_path.empty()) model.model_path = fs::absolute(model.model_path).string();
  std::vector<std::filesystem::path> skipped;
  const auto items = CollectImages(a.images, a.dataset, &skipped, &a.options.preprocess);
  for (const auto& s : skipped) spdlog::warn("not an image, skipped: {}", s.string());
  if (!a.shard.empty()) ParseShard(a.shard, &a.options);
  std::vector<fs::path> shard_dirs(a.merge.begin(), a.merge.end());
  const auto summary = shard_dirs.empty() ? BuildIndex(items, a.out, a.options)
                                          : MergeShards(shard_dirs, items, a.out, a.options);
  nlohmann::json j = summary.ToJson();
  j["skipped_non_images"] = nlohmann::json::array();
  for (const auto& s : skipped) j["skipped_non_images"].push_back(s.string());
  // A shard writes no file another shard writes (its report is in shards/).
  if (!a.options.features_only)
    WriteJsonAtomic(std::filesystem::path(a.out) / "index_summary.json", j);
  std::cout << "indexed " << (summary.extracted + summary.reused) << "/" << summary.total
            << " images into " << a.out << " (" << summary.extracted << " new, " << summary.reused
            << " reused, " << summary.failed << " failed) in " << summary.total_ms / 1000 << " s\n";
  for (const auto& e : summary.errors)
    std::cout << "  failed: " << e.key << ": " << e.error << "\n";
  for (const auto& w : summary.warnings) spdlog::warn("{}", w);
  return 0;
}

CommandRegistrar reg(
    "index", "Index database images: local features + global descriptors (resumable)",
    [](CLI::App& app) {
      auto a = std::make_shared<IndexArgs>();
      auto* g = app.add_option_group("input", "Database images");
      g->add_option("--images", a->images, "Folder of images")->check(CLI::ExistingDirectory);
      g->add_option("--dataset", a->dataset, "VSLAM-LAB sequence folder (rgb.csv / rgb.txt)")
          ->check(CLI::ExistingDirectory);
      g->require_option(1);
      app.add_option("--out", a->out, "Index folder (created; rerun to resume)")->required();
      app.add_option("--threads", a->options.threads, "Worker threads")
          ->default_val(a->options.threads);
      app.add_flag("--strict", a->options.strict, "Abort on the first bad image");
      app.add_flag("--quiet", a->options.quiet, "No progress output");
      app.add_option("--shard", a->shard,
                     "I/N: extract the local features of the I-th of N slices of the images only "
                     "(no vocabulary or global descriptors; shards may share one --out folder); a "
                     "plain `index` afterwards finishes the index");
      app.add_flag("--features-only", a->options.features_only,
                   "Stop after the local features (no vocabulary, global descriptors, index.json)");
      app.add_option("--merge", a->merge,
                     "Shard folders (each from --shard I/N --out DIR) to join into --out, then "
                     "finish the index from the same images")
          ->delimiter(',');
      AddPreprocessFlags(app, a->options.preprocess);
      AddViewNormalizeFlags(app, a->options.preprocess);
      AddFeatureFlags(app, a->options.features);
      AddGlobalFlags(app, a->options.global);
      AddPcaFlags(app, a->options.pca);
      AddSearchFlags(app, a->options.search);
      AddKeepFullResFlag(app, a->options);
      app.add_option("--full-res-keypoints", a->options.full_resolution_keypoints,
                     "Strongest keypoints per image at full resolution")
          ->default_val(a->options.full_resolution_keypoints);
      return [a]() { return Run(*a); };
    });

}  // namespace
}  // namespace underloc::cli
