#include "underloc/datasets/download.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "underloc/core/error.h"
#include "underloc/core/fault.h"
#include "underloc/core/progress.h"
#include "underloc/datasets/csv.h"
#include "underloc/datasets/squidle.h"

#ifdef UNDERLOC_HAVE_CURL
#include <curl/curl.h>
#endif

namespace underloc::datasets {
namespace fs = std::filesystem;

void DownloadOptions::Check() const {
  if (dir.empty()) throw OptionError("download: dir must be set");
  if (parallel < 1 || parallel > 64) throw OptionError("download: parallel must be in [1, 64]");
  if (retries < 0 || retries > 20) throw OptionError("download: retries must be in [0, 20]");
  if (!(backoff_s >= 0.0)) throw OptionError("download: backoff_s must be >= 0");
  if (connect_timeout_s < 1 || timeout_s < 1) {
    throw OptionError("download: connect_timeout_s and timeout_s must be >= 1");
  }
}

std::vector<DownloadItem> SquidleDownloadItems(const fs::path& export_csv) {
  const CsvTable t = ReadCsv(export_csv);
  const int c = t.RequireColumn("path_best");
  std::vector<DownloadItem> out;
  std::set<std::string> names;
  for (const CsvRow& row : t.rows) {
    const std::string& url = t.Field(row, c);
    if (url.rfind("http://", 0) != 0 && url.rfind("https://", 0) != 0) continue;
    const std::string name = MediaFileName(url);
    if (name.empty() || !names.insert(name).second) continue;
    out.push_back({url, name, row.line});
  }
  return out;
}

#ifdef UNDERLOC_HAVE_CURL

bool HaveDownloadSupport() { return true; }

namespace {

struct Sink {
  std::FILE* f = nullptr;
  bool truncate_on_200 = false;  // resuming: a 200 (range ignored) restarts the file
  bool checked_status = false;
  CURL* curl = nullptr;
  fs::path part;
  bool failed_write = false;
};

size_t WriteCallback(char* data, size_t size, size_t nmemb, void* user) {
  Sink* s = static_cast<Sink*>(user);
  if (!s->checked_status) {
    s->checked_status = true;
    long code = 0;
    curl_easy_getinfo(s->curl, CURLINFO_RESPONSE_CODE, &code);
    if (s->truncate_on_200 && code == 200) {
      std::fclose(s->f);
      s->f = std::fopen(s->part.c_str(), "wb");
      if (!s->f) {
        s->failed_write = true;
        return 0;
      }
    }
  }
  const size_t n = size * nmemb;
  if (const fault::Hit h = fault::At("download", s->part)) {
    if (h.action == fault::Action::kAbort) {  // killed mid-body: half of this chunk lands
      std::fwrite(data, 1, n / 2, s->f);
      std::fflush(s->f);
      fault::Kill();
    }
    s->failed_write = true;
    return 0;
  }
  if (std::fwrite(data, 1, n, s->f) != n) {
    s->failed_write = true;
    return 0;
  }
  return n;
}

// One attempt. Returns "" on success, else the reason; `retryable` says whether to try again.
std::string Attempt(CURL* curl, const DownloadItem& item, const DownloadOptions& o,
                    const fs::path& part, bool& resumed, bool& retryable) {
  std::error_code ec;
  const std::uintmax_t have = fs::exists(part) ? fs::file_size(part, ec) : 0;
  Sink sink;
  sink.curl = curl;
  sink.part = part;
  sink.f = std::fopen(part.c_str(), have > 0 ? "ab" : "wb");
  if (!sink.f) {
    retryable = false;
    return "cannot write " + part.string();
  }
  sink.truncate_on_200 = have > 0;
  curl_easy_reset(curl);
  curl_easy_setopt(curl, CURLOPT_URL, item.url.c_str());
  curl_easy_setopt(curl, CURLOPT_FOLLOWLOCATION, 1L);
  curl_easy_setopt(curl, CURLOPT_MAXREDIRS, 10L);
  curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
  curl_easy_setopt(curl, CURLOPT_FAILONERROR, 1L);
  curl_easy_setopt(curl, CURLOPT_CONNECTTIMEOUT, o.connect_timeout_s);
  curl_easy_setopt(curl, CURLOPT_TIMEOUT, o.timeout_s);
  curl_easy_setopt(curl, CURLOPT_LOW_SPEED_LIMIT, o.low_speed_bytes_s);
  curl_easy_setopt(curl, CURLOPT_LOW_SPEED_TIME, std::max(1L, o.timeout_s / 10));
  curl_easy_setopt(curl, CURLOPT_USERAGENT, "underloc-import");
  curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, WriteCallback);
  curl_easy_setopt(curl, CURLOPT_WRITEDATA, &sink);
  if (have > 0) curl_easy_setopt(curl, CURLOPT_RESUME_FROM_LARGE, static_cast<curl_off_t>(have));
  char err[CURL_ERROR_SIZE] = {0};
  curl_easy_setopt(curl, CURLOPT_ERRORBUFFER, err);
  const CURLcode rc = curl_easy_perform(curl);
  long code = 0;
  curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &code);
  std::fclose(sink.f);
  if (rc == CURLE_OK && !sink.failed_write) {
    resumed = have > 0 && code == 206;
    return "";
  }
  if (sink.failed_write) {
    retryable = false;
    return "write error on " + part.string();
  }
  if (rc == CURLE_RANGE_ERROR) {  // the server cannot resume: start the file again
    fs::remove(part, ec);
    retryable = true;
    return "server does not support byte ranges";
  }
  if (rc == CURLE_HTTP_RETURNED_ERROR) {
    // 416: the .part is already complete or larger than the file: restart from scratch.
    if (code == 416) {
      fs::remove(part, ec);
      retryable = true;
      return "HTTP 416";
    }
    retryable = code >= 500 || code == 408 || code == 429;
    return "HTTP " + std::to_string(code);
  }
  retryable = true;
  return err[0] ? std::string(err) : std::string(curl_easy_strerror(rc));
}

}  // namespace

DownloadReport DownloadFiles(const std::vector<DownloadItem>& items_in,
                             const DownloadOptions& options) {
  options.Check();
  static std::once_flag init;
  std::call_once(init, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
  fs::create_directories(options.dir);
  std::vector<DownloadItem> items;
  std::set<std::string> names;
  for (const auto& it : items_in) {
    if (it.file_name.empty() || it.file_name.find('/') != std::string::npos ||
        it.file_name == "." || it.file_name == "..") {
      throw Error("download: row " + std::to_string(it.row) + ": unsafe file name '" +
                  it.file_name + "'");
    }
    if (names.insert(it.file_name).second) items.push_back(it);
  }
  DownloadReport report;
  std::mutex mu;
  std::vector<std::pair<std::size_t, DownloadFailure>> failures;
  std::atomic<std::size_t> next{0};
  Progress progress("download", items.size(), options.quiet);
  auto worker = [&]() {
    CURL* curl = curl_easy_init();
    for (std::size_t i; (i = next++) < items.size();) {
      const DownloadItem& item = items[i];
      const fs::path final_path = options.dir / item.file_name;
      if (fs::exists(final_path)) {
        std::lock_guard<std::mutex> lock(mu);
        ++report.already_present;
        progress.Tick();
        continue;
      }
      const fs::path part = final_path.string() + ".part";
      std::string reason;
      bool resumed = false;
      for (int attempt = 0; attempt <= options.retries; ++attempt) {
        if (attempt > 0 && options.backoff_s > 0) {
          std::this_thread::sleep_for(
              std::chrono::duration<double>(options.backoff_s * std::pow(2.0, attempt - 1)));
        }
        bool retryable = false;
        bool r = false;
        reason = curl ? Attempt(curl, item, options, part, r, retryable) : "curl_easy_init failed";
        resumed |= r;
        if (reason.empty() || !retryable) break;
      }
      std::lock_guard<std::mutex> lock(mu);
      if (reason.empty()) {
        std::error_code ec;
        if (const fault::Hit h = fault::At("download-rename", final_path)) {
          if (h.action == fault::Action::kAbort) fault::Kill();
          ec = std::error_code(h.error, std::generic_category());
        } else {
          fs::rename(part, final_path, ec);
        }
        if (ec) {
          failures.push_back({i, {item.row, item.url, "cannot rename: " + ec.message()}});
        } else {
          ++report.downloaded;
          report.resumed += resumed ? 1 : 0;
        }
      } else {
        failures.push_back({i, {item.row, item.url, reason}});
      }
      progress.Tick();
    }
    if (curl) curl_easy_cleanup(curl);
  };
  const int n = std::min<int>(options.parallel, std::max<std::size_t>(1, items.size()));
  std::vector<std::thread> threads;
  for (int t = 0; t < n; ++t) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  progress.Finish();
  std::sort(failures.begin(), failures.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& f : failures) report.failures.push_back(std::move(f.second));
  return report;
}

#else  // !UNDERLOC_HAVE_CURL

bool HaveDownloadSupport() { return false; }

DownloadReport DownloadFiles(const std::vector<DownloadItem>&, const DownloadOptions& options) {
  options.Check();
  throw Error(
      "download: this build has no libcurl (install libcurl4-openssl-dev and re-run cmake)");
}

#endif

}  // namespace underloc::datasets
