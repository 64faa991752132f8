#pragma once
// SQUIDLE+ media export CSV (pandas json_normalize, dot-flattened columns) → Sequence.
//
// Columns used: `path_best` (URL or path of the image; required), `pose.lat`, `pose.lon` (WGS84
// degrees; required), `timestamp_start` (ISO-8601; else `pose.timestamp`), `pose.dep` (depth, m,
// positive down), `pose.alt` (altitude above seabed, m), `pose.data.heading`, `pose.data.pitch`,
// `pose.data.roll` (radians; kept when finite) and `deployment.key` (else the deployment is the
// folder of path_best, as the authors' code splits an export). Everything else is ignored, e.g.
// the leading unnamed index column pandas writes.
// Positions: UTM east/north in ONE zone for the whole dataset (forced, or the standard zone of the
// first valid row) minus an optional origin; z = −depth when the depth is known.
//
// Rows are reported with their line number (header = line 1) and skipped, or the import fails
// under `strict`: missing/NaN/out-of-range coordinates, negative or NaN depth, an unparsable
// timestamp, a duplicate of an earlier row's media (same path_best or same file name), a file name
// that could write outside the output folder (core/safe_path.h: `..`, a separator after
// percent-decoding, control characters), a missing image file. Nothing else is dropped.
#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "underloc/core/error.h"
#include "underloc/datasets/sequence.h"

namespace underloc::datasets {

struct SquidleOptions {
  // Folder holding the already-downloaded images, matched by file name (the last path component of
  // path_best without a URL query). Empty: path_best is a local path (relative to the CSV folder).
  std::filesystem::path images_dir;
  std::string utm_zone;  // e.g. "52R"; empty = standard zone of the first valid row
  std::optional<std::array<double, 2>> origin_m;  // subtracted from (east, north)
  bool strict = false;                            // any rejected row is fatal
  bool check_images = true;                       // reject rows whose image file does not exist
  // Positions and navigation only: no image is needed (path_best may be a URL without an images
  // folder); the sequence is marked positions_only and lists where each image would be.
  bool positions_only = false;
  std::string name;  // dataset name (default: the CSV file's stem)
  void Check() const;
};

struct ImportIssue {
  std::size_t row = 0;  // line number in the CSV (header = 1)
  std::string kind;     // short class of the problem: "missing coordinates", "missing image", ...
  std::string reason;   // the full message: "negative depth -3.2", ...
};

struct SquidleImport {
  Sequence sequence;  // accepted rows in timestamp order, positions in UTM − origin
  std::vector<std::string> deployment;  // per image of `sequence`: its deployment key
  std::vector<ImportIssue> issues;      // rejected rows, in file order
  std::size_t rows_read = 0;
};

// How one export becomes sequences: all in one, one per deployment (deployment.key or the folder
// of path_best), or one per calendar year (UTC) of the image timestamps.
enum class SplitBy { kNone, kDeployment, kYear };
SplitBy ParseSplitBy(const std::string& name);  // none | deployment | year; OptionError otherwise
std::string SplitByName(SplitBy s);

struct SplitSequence {
  std::string key;  // folder-safe name: the deployment's distinguishing path, or the year
  Sequence sequence;
};
// Splits an import; the parts are ordered by their first timestamp (the earliest visit first, as
// the database of a benchmark is the earlier one). Each part keeps the zone and origin.
std::vector<SplitSequence> SplitImport(const SquidleImport& import, SplitBy by);

// One line per kind of problem: "<count> × <kind> (rows 2, 3, 4, …)", most frequent first.
std::vector<std::string> SummarizeIssues(const std::vector<ImportIssue>& issues,
                                         std::size_t max_rows_listed = 5);

// Reads and validates an export. Throws underloc::Error naming the file (and row) on a malformed
// file (missing required column, bad CSV quoting), and on the first issue when strict.
SquidleImport ReadSquidleExport(const std::filesystem::path& csv, const SquidleOptions& options);

// Parses ISO-8601 UTC date-times ("2016-07-18 03:12:45", "2016-07-18T03:12:45.123456Z",
// "+09:00" offsets) into ns since the Unix epoch; nullopt when invalid.
std::optional<std::int64_t> ParseIso8601Ns(const std::string& s);

// The file-name part of a URL or path ("https://x/y/img%201.jpg?sig=…" → "img 1.jpg").
std::string MediaFileName(const std::string& path_or_url);

struct SquidleImportResult {
  SquidleImport import;                          // what was read (rows, issues)
  std::vector<std::filesystem::path> sequences;  // the sequence folders written, in time order
  std::vector<std::size_t> images;               // images per sequence
};

// No row of an export could be imported; carries every row's issue for the caller's report.
struct SquidleImportError : Error {
  SquidleImportError(const std::string& what, std::vector<ImportIssue> rows)
      : Error(what), issues(std::move(rows)) {}
  std::vector<ImportIssue> issues;
};

// `underloc import squidle` as a function: reads the export, splits it, writes each part with
// WriteSequence (into `out`, or `out/<name>/` when split) with its import_map.csv
// (path_rgb_0,source_row,source_path), and out/import_issues.csv (row,kind,reason). Throws Error
// SquidleImportError naming the export when no row is valid (import_issues.csv is written first).
SquidleImportResult ImportSquidle(const std::filesystem::path& csv,
                                  const std::filesystem::path& out, const SquidleOptions& options,
                                  SplitBy split, const WriteSequenceOptions& write);

}  // namespace underloc::datasets
