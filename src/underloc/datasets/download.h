#pragma once
// Fetching SQUIDLE+ media over HTTP(S) with libcurl: parallel workers, per-transfer timeouts,
// retries with exponential backoff, resumable partial files (`<name>.part` + an HTTP Range
// request), files already present skipped, a progress line on a terminal.
//
// Built only when libcurl was found at configure time; otherwise HaveDownloadSupport() is false
// and DownloadFiles() throws underloc::Error saying so.
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

namespace underloc::datasets {

struct DownloadItem {
  std::string url;
  std::string file_name;  // name under DownloadOptions::dir
  std::size_t row = 0;    // source row, for messages
};

struct DownloadOptions {
  std::filesystem::path dir;     // destination folder (created)
  int parallel = 4;              // concurrent transfers, 1..64
  int retries = 3;               // extra attempts per file after the first, 0..20
  double backoff_s = 0.5;        // wait before retry i is backoff_s · 2^i
  long connect_timeout_s = 15;   // per attempt
  long timeout_s = 300;          // whole transfer, per attempt
  long low_speed_bytes_s = 100;  // abort an attempt slower than this (B/s) for timeout_s/10 s
  // Size cap per file: a body (or a Content-Length) above it is refused and not retried.
  long long max_bytes = 256LL << 20;
  // Refuse a text/* Content-Type and a body that starts like no image format OpenCV reads.
  bool require_image = false;
  bool quiet = false;  // no progress line
  void Check() const;  // throws OptionError
};

struct DownloadFailure {
  std::size_t row = 0;
  std::string url;
  std::string reason;  // "HTTP 404", "Timeout was reached", "refused: file name ...", ...
};

struct DownloadReport {
  std::size_t downloaded = 0;             // fetched completely in this run
  std::size_t resumed = 0;                // of those, continued from a .part file
  std::size_t already_present = 0;        // final file existed: skipped
  std::vector<DownloadFailure> failures;  // after all retries, in input order
};

bool HaveDownloadSupport();
// Downloads every item (duplicate file names are fetched once) into `<name>.part`, renamed to
// `<name>` only once complete (and, with require_image, an image): nothing partial ever carries
// the final name. A transient failure (timeout, stall, dropped connection, 5xx) is retried and
// its .part kept, so a later run resumes it with a Range request; a permanent one (4xx, HTML,
// over the size cap, a redirect loop) removes the .part. A name that could write outside `dir`
// (core/safe_path.h; also a symbolic link at `<name>.part`) is refused for its row alone. Never
// throws for a failed file: failures are listed in the report with their rows; throws only for
// bad options or missing libcurl.
DownloadReport DownloadFiles(const std::vector<DownloadItem>& items,
                             const DownloadOptions& options);

// The http(s) `path_best` URLs of a SQUIDLE+ export, one per distinct file name (the file name
// rule of MediaFileName), with their rows. Rows whose path_best is not a URL are left out.
std::vector<DownloadItem> SquidleDownloadItems(const std::filesystem::path& export_csv);

}  // namespace underloc::datasets
