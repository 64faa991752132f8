// requires: underloc_datasets
// `underloc import squidle|dataset …`: convert a dataset into the current VSLAM-LAB layout
// (rgb_0/, rgb.csv, groundtruth.csv, calibration.yaml) that every other command reads.
#include <spdlog/spdlog.h>

#include <memory>
#include <sstream>

#include "underloc/cli/command.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/csv.h"
#include "underloc/datasets/download.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/datasets/squidle.h"

namespace {
using namespace underloc;
using namespace underloc::datasets;

// Flags bind to the option structs' fields, so their defaults are the structs' defaults.
struct ImportArgs {
  std::string input;
  std::string out;
  std::string images;
  std::string utm_zone;
  std::string origin;  // "E,N"
  bool strict = false;
  WriteSequenceOptions write;
  std::string place = ImageCopyModeName(WriteSequenceOptions{}.copy_mode);  // text of copy_mode
  bool download = false;
  DownloadOptions download_options;  // dir = --images
  std::string format;
  std::string include_prefix, exclude_prefix;
  bool positions_only = false;
  std::string split_by = "none";
};

WriteSequenceOptions WriteOptions(const ImportArgs& a) {
  WriteSequenceOptions w = a.write;
  try {
    w.copy_mode = ParseImageCopyMode(a.place);
  } catch (const OptionError& e) {
    throw OptionError(std::string("--place: ") + e.what());
  }
  w.Check();
  return w;
}

void CheckOutput(const ImportArgs& a) {
  namespace fs = std::filesystem;
  if (fs::exists(a.out) && !fs::is_empty(a.out) && !a.write.overwrite) {
    throw Error("output folder is not empty: " + a.out + " (use --overwrite)");
  }
}

void AddWriteFlags(CLI::App* sub, ImportArgs& a) {
  sub->add_option("--out", a.out, "Output sequence folder (current VSLAM-LAB layout)")->required();
  sub->add_flag("--overwrite", a.write.overwrite, "Write into a non-empty output folder");
  sub->add_option("--place", a.place, "How images reach rgb_0/: copy, symlink or hardlink")
      ->capture_default_str();
  sub->add_flag("--undistort", a.write.undistort,
                "Remove lens distortion with the calibration (re-encodes the images)");
  sub->add_option("--crop", a.write.crop_px, "Pixels cut from every side (re-encodes the images)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--resize-long-side", a.write.max_long_side_px,
                  "Downscale the imported images so the long side is at most this many pixels "
                  "(re-encodes them; 0 = keep)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
}

int RunSquidle(const ImportArgs& a) {
  SquidleOptions o;
  o.images_dir = a.images;
  o.utm_zone = a.utm_zone;
  o.strict = a.strict;
  o.positions_only = a.positions_only;
  const SplitBy split = ParseSplitBy(a.split_by);
  if (!a.origin.empty()) {
    const auto f = SplitWhitespace(a.origin);
    const auto e = f.size() == 2 ? ParseFiniteDouble(f[0]) : std::nullopt;
    const auto n = f.size() == 2 ? ParseFiniteDouble(f[1]) : std::nullopt;
    if (!e || !n)
      throw OptionError("--origin must be 'EAST,NORTH' in metres, got '" + a.origin + "'");
    o.origin_m = std::array<double, 2>{*e, *n};
  }
  const WriteSequenceOptions w = WriteOptions(a);
  CheckOutput(a);
  std::string download_failures;
  if (a.download) {
    if (a.images.empty()) throw OptionError("--download needs --images DIR (the destination)");
    DownloadOptions d = a.download_options;
    d.dir = a.images;
    d.require_image = true;
    const auto items = SquidleDownloadItems(a.input);
    const DownloadReport r = DownloadFiles(items, d);
    if (a.strict && !r.failures.empty()) {
      const auto& f = r.failures.front();
      throw Error(a.input + ":" + std::to_string(f.row) + ": download failed: " + f.url + " (" +
                  f.reason + ") (--strict)");
    }
    download_failures = "row,url,reason\n";
    for (const auto& f : r.failures) {
      spdlog::warn("{}:{}: download failed: {} ({})", a.input, f.row, f.url, f.reason);
      download_failures +=
          std::to_string(f.row) + "," + CsvEscape(f.url) + "," + CsvEscape(f.reason) + "\n";
    }
    spdlog::info("download: {} fetched ({} resumed), {} already present, {} failed", r.downloaded,
                 r.resumed, r.already_present, r.failures.size());
  }
  const std::filesystem::path out(a.out);
  SquidleImportResult r;
  try {
    r = ImportSquidle(a.input, out, o, split, w);
  } catch (const SquidleImportError& e) {
    // Every row rejected: say why, in one line per kind, before the error.
    for (const auto& line : SummarizeIssues(e.issues)) spdlog::warn("  {}", line);
    throw;
  }
  const SquidleImport& imp = r.import;
  if (!imp.issues.empty()) {
    spdlog::warn("{}: {} of {} rows skipped (every row in {}):", a.input, imp.issues.size(),
                 imp.rows_read, (out / "import_issues.csv").string());
    for (const auto& line : SummarizeIssues(imp.issues)) spdlog::warn("  {}", line);
  }
  for (std::size_t i = 0; i < r.sequences.size(); ++i)
    spdlog::info("{}: {} images{}", r.sequences[i].string(), r.images[i],
                 o.positions_only ? ", positions only" : "");
  if (a.download) WriteFileAtomic(out / "download_failures.csv", download_failures);
  spdlog::info("imported {} of {} rows into {} sequence{} under {} (UTM zone {}; {} rows skipped)",
               imp.sequence.images.size(), imp.rows_read, r.sequences.size(),
               r.sequences.size() == 1 ? "" : "s", a.out, imp.sequence.utm_zone, imp.issues.size());
  return 0;
}

int RunDataset(const ImportArgs& a) {
  DatasetOptions o;
  o.format = a.format;
  o.images_dir = a.images;
  o.utm_zone = a.utm_zone;
  o.include_prefix = a.include_prefix;
  o.exclude_prefix = a.exclude_prefix;
  const WriteSequenceOptions w = WriteOptions(a);
  CheckOutput(a);
  const Sequence s = OpenDataset(a.input, o);
  for (const auto& msg : s.warnings) spdlog::warn("{}: {}", a.input, msg);
  WriteSequence(s, a.out, w);
  spdlog::info("wrote {} images ({} with a position) from {} ({}) into {}", s.images.size(),
               s.NumWithPosition(), a.input, s.format, a.out);
  return 0;
}

underloc::cli::CommandRegistrar reg(
    "import",
    "Convert a dataset (SQUIDLE+ export, VSLAM-LAB, COLMAP, VPR folder, CSV) to a sequence",
    [](CLI::App& app) {
      auto a = std::make_shared<ImportArgs>();
      auto mode = std::make_shared<std::string>();
      app.require_subcommand(1);
      CLI::App* sq = app.add_subcommand("squidle", "SQUIDLE+ media export CSV → sequence");
      sq->add_option("export", a->input, "SQUIDLE+ export CSV")
          ->required()
          ->check(CLI::ExistingFile);
      sq->add_option("--images", a->images,
                     "Folder of the downloaded images, matched by file name (default: path_best "
                     "relative to the CSV)");
      sq->add_option("--utm-zone", a->utm_zone,
                     "Force one UTM zone, e.g. 52R (default: zone of the first valid row)");
      sq->add_option("--origin", a->origin, "EAST,NORTH in metres subtracted from UTM");
      sq->add_flag("--strict", a->strict, "Fail on the first rejected row");
      sq->add_flag("--positions-only", a->positions_only,
                   "Import positions and navigation without images (for ground truth, the random "
                   "guesser and `underloc plan` before a download)");
      sq->add_option("--split-by", a->split_by,
                     "One sequence per deployment (deployment.key or the folder of path_best), "
                     "per year, or none; parts go to OUT/<name>/ in time order")
          ->check(CLI::IsMember({"none", "deployment", "year"}))
          ->capture_default_str();
      sq->add_flag("--download", a->download,
                   "Fetch http(s) path_best URLs into --images first (libcurl; resumable, skips "
                   "files already there)");
      sq->add_option("--downloads", a->download_options.parallel,
                     "Concurrent downloads with --download")
          ->capture_default_str();
      sq->add_option("--retries", a->download_options.retries, "Extra attempts per failed download")
          ->capture_default_str();
      sq->add_option("--timeout", a->download_options.timeout_s, "Seconds per download attempt")
          ->capture_default_str();
      sq->add_option("--max-bytes", a->download_options.max_bytes,
                     "Size cap per downloaded file in bytes (a larger one is refused)")
          ->check(CLI::PositiveNumber)
          ->capture_default_str();
      AddWriteFlags(sq, *a);
      sq->callback([mode] { *mode = "squidle"; });
      CLI::App* ds = app.add_subcommand(
          "dataset", "Any dataset OpenDataset reads (auto-detected) → current VSLAM-LAB layout");
      ds->add_option("path", a->input, "Dataset folder or CSV")->required();
      ds->add_option("--format", a->format,
                     "Force: vslamlab, colmap, vpr-folder, positions-csv, squidle");
      ds->add_option("--images", a->images, "Images folder for CSV / COLMAP sources");
      ds->add_option("--utm-zone", a->utm_zone, "UTM zone for lat/lon sources");
      ds->add_option("--include-prefix", a->include_prefix, "Keep images whose name starts so");
      ds->add_option("--exclude-prefix", a->exclude_prefix, "Drop images whose name starts so");
      AddWriteFlags(ds, *a);
      ds->callback([mode] { *mode = "dataset"; });
      return [a, mode]() -> int { return *mode == "squidle" ? RunSquidle(*a) : RunDataset(*a); };
    });
}  // namespace
