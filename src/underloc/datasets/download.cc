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
#include "underloc/core/safe_path.h"
#include "underloc/datasets/csv.h"
#include "underloc/datasets/squidle.h"

#ifdef UNDERLOC_HAVE_CURL
#include <curl/curl.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#endif

namespace underloc::datasets {
namespace fs = std::filesystem;

void DownloadOptions::Check() const {
  if (dir.empty()) throw OptionError("download: dir must be set");
  if (parallel < 1 || parallel > 64) throw OptionError("download: parallel must be in [1, 64]");
  if (retries < 0 || retries > 20) throw OptionError("download: retries must be in [0, 20]");
  if (!(backoff_s >= 0.0)) throw OptionError("download: backoff_s must be >= 0");
  if (max_bytes < 1) throw OptionError("download: max_bytes must be >= 1");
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

// The first bytes of the image formats OpenCV reads (JPEG, PNG, TIFF, BMP, WebP, PNM, JPEG 2000).
bool LooksLikeImage(const std::string& head) {
  auto starts = [&](std::string_view m) { return head.compare(0, m.size(), m) == 0; };
  return starts("\xFF\xD8\xFF") || starts("\x89PNG\r\n\x1A\n") || starts("II*\0") ||
         starts(std::string_view("MM\0*", 4)) || starts("BM") ||
         (starts("RIFF") && head.size() >= 12 && head.compare(8, 4, "WEBP") == 0) ||
         (head.size() >= 2 && head[0] == 'P' && head[1] >= '1' && head[1] <= '7') ||
         starts(std::string_view("\0\0\0\x0CjP  ", 8)) || starts("\xFF\x4F\xFF\x51");
}

struct Sink {
  int fd = -1;
  bool truncate_on_200 = false;  // resuming: a 200 (range ignored) restarts the file
  bool checked_status = false;
  CURL* curl = nullptr;
  fs::path part;
  std::uintmax_t have = 0;       // bytes in the .part file
  std::uintmax_t max_bytes = 0;  // the size cap
  bool require_image = false;
  std::string refused;  // why the body was refused (size cap, HTML, write error): not retried
};

size_t WriteCallback(char* data, size_t size, size_t nmemb, void* user) {
  Sink* s = static_cast<Sink*>(user);
  if (!s->checked_status) {
    s->checked_status = true;
    long code = 0;
    curl_easy_getinfo(s->curl, CURLINFO_RESPONSE_CODE, &code);
    if (s->truncate_on_200 && code == 200) {
      if (::ftruncate(s->fd, 0) != 0) {
        s->refused = "cannot truncate " + s->part.string() + ": " + std::strerror(errno);
        return 0;
      }
      s->have = 0;
    }
    const char* type = nullptr;
    curl_easy_getinfo(s->curl, CURLINFO_CONTENT_TYPE, &type);
    if (s->require_image && type && std::string_view(type).rfind("text/", 0) == 0) {
      s->refused = std::string("the server sent ") + type + ", not an image";
      return 0;
    }
  }
  const size_t n = size * nmemb;
  if (s->have + n > s->max_bytes) {
    s->refused =
        "larger than the size cap of " + std::to_string(s->max_bytes) + " bytes (--max-bytes)";
    return 0;
  }
  if (const fault::Hit h = fault::At("download", s->part)) {
    if (h.action == fault::Action::kAbort) {  // killed mid-body: half of this chunk lands
      if (::write(s->fd, data, n / 2) < 0) {
      }
      fault::Kill();
    }
    s->refused = "write error on " + s->part.string() + ": " + std::strerror(h.error);
    return 0;
  }
  for (size_t done = 0; done < n;) {
    const ssize_t w = ::write(s->fd, data + done, n - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      s->refused = "write error on " + s->part.string() + ": " + std::strerror(errno);
      return 0;
    }
    done += static_cast<size_t>(w);
  }
  s->have += n;
  return n;
}

// The outcome of one attempt: empty `reason` on success.
struct AttemptResult {
  std::string reason;
  bool retryable = false;  // a transient failure: try again (the .part file is kept to resume)
  bool keep_part = true;   // false: the .part file is garbage (HTML, over the cap, 404) and goes
  bool resumed = false;
};

AttemptResult Attempt(CURL* curl, const DownloadItem& item, const DownloadOptions& o,
                      const fs::path& part) {
  AttemptResult r;
  // O_NOFOLLOW: a symbolic link planted at the .part name is not written through.
  Sink sink;
  sink.fd = ::open(part.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_NOFOLLOW | O_CLOEXEC, 0644);
  if (sink.fd < 0) {
    r.reason = "cannot write " + part.string() + ": " + std::strerror(errno);
    return r;
  }
  struct stat st {};
  ::fstat(sink.fd, &st);
  const std::uintmax_t have = static_cast<std::uintmax_t>(st.st_size);
  sink.curl = curl;
  sink.part = part;
  sink.have = have;
  sink.max_bytes = static_cast<std::uintmax_t>(o.max_bytes);
  sink.require_image = o.require_image;
  sink.truncate_on_200 = have > 0;
  curl_easy_reset(curl);
  curl_easy_setopt(curl, CURLOPT_URL, item.url.c_str());
  curl_easy_setopt(curl, CURLOPT_FOLLOWLOCATION, 1L);
  curl_easy_setopt(curl, CURLOPT_MAXREDIRS, 10L);
  curl_easy_setopt(curl, CURLOPT_PROTOCOLS_STR, "http,https");
  curl_easy_setopt(curl, CURLOPT_REDIR_PROTOCOLS_STR, "http,https");
  curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
  curl_easy_setopt(curl, CURLOPT_FAILONERROR, 1L);
  curl_easy_setopt(curl, CURLOPT_CONNECTTIMEOUT, o.connect_timeout_s);
  curl_easy_setopt(curl, CURLOPT_TIMEOUT, o.timeout_s);
  curl_easy_setopt(curl, CURLOPT_LOW_SPEED_LIMIT, o.low_speed_bytes_s);
  curl_easy_setopt(curl, CURLOPT_LOW_SPEED_TIME, std::max(1L, o.timeout_s / 10));
  curl_easy_setopt(curl, CURLOPT_MAXFILESIZE_LARGE, static_cast<curl_off_t>(o.max_bytes));
  curl_easy_setopt(curl, CURLOPT_USERAGENT, "underloc-import");
  curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, WriteCallback);
  curl_easy_setopt(curl, CURLOPT_WRITEDATA, &sink);
  if (have > 0) curl_easy_setopt(curl, CURLOPT_RESUME_FROM_LARGE, static_cast<curl_off_t>(have));
  char err[CURL_ERROR_SIZE] = {0};
  curl_easy_setopt(curl, CURLOPT_ERRORBUFFER, err);
  const CURLcode rc = curl_easy_perform(curl);
  long code = 0;
  curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &code);
  const bool synced = ::fsync(sink.fd) == 0;
  ::close(sink.fd);
  if (!sink.refused.empty()) {
    r.reason = sink.refused;
    r.keep_part = false;
    return r;
  }
  if (rc == CURLE_OK) {
    std::string head(16, '\0');
    if (std::FILE* f = std::fopen(part.c_str(), "rb")) {
      head.resize(std::fread(head.data(), 1, head.size(), f));
      std::fclose(f);
    }
    if (o.require_image && !LooksLikeImage(head)) {
      r.reason = "not an image (" + std::to_string(fs::file_size(part)) +
                 " bytes that start like no image format)";
      r.keep_part = false;
      return r;
    }
    if (!synced) {
      r.reason = "cannot write " + part.string() + ": " + std::strerror(errno);
      return r;
    }
    r.resumed = have > 0 && code == 206;
    return r;
  }
  if (rc == CURLE_RANGE_ERROR) {  // the server cannot resume: start the file again
    r.keep_part = false;
    r.retryable = true;
    r.reason = "server does not support byte ranges";
    return r;
  }
  if (rc == CURLE_FILESIZE_EXCEEDED) {
    r.keep_part = false;
    r.reason =
        "larger than the size cap of " + std::to_string(o.max_bytes) + " bytes (--max-bytes)";
    return r;
  }
  if (rc == CURLE_TOO_MANY_REDIRECTS || rc == CURLE_UNSUPPORTED_PROTOCOL) {
    r.keep_part = false;
    r.reason = err[0] ? std::string(err) : std::string(curl_easy_strerror(rc));
    return r;
  }
  if (rc == CURLE_HTTP_RETURNED_ERROR) {
    // 416: the .part is already complete or larger than the file: restart from scratch.
    r.keep_part = false;
    r.retryable = code == 416 || code >= 500 || code == 408 || code == 429;
    r.reason = "HTTP " + std::to_string(code);
    return r;
  }
  r.retryable = true;  // timeouts, a dropped connection, a body shorter than Content-Length
  r.reason = err[0] ? std::string(err) : std::string(curl_easy_strerror(rc));
  return r;
}

}  // namespace

DownloadReport DownloadFiles(const std::vector<DownloadItem>& items_in,
                             const DownloadOptions& options) {
  options.Check();
  static std::once_flag init;
  std::call_once(init, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
  fs::create_directories(options.dir);
  DownloadReport report;
  std::mutex mu;
  std::vector<std::pair<std::size_t, DownloadFailure>> failures;
  // A name that could write outside the folder is refused for its row alone.
  std::vector<DownloadItem> items;
  std::vector<std::size_t> order;  // input position of each item, for the failures' order
  std::set<std::string> names;
  for (std::size_t i = 0; i < items_in.size(); ++i) {
    const auto& it = items_in[i];
    try {
      // The final name is only renamed over (which replaces a link, never writes through it) or,
      // when it exists, left alone; the .part file is written into.
      SafeJoin(options.dir, it.file_name, PathShape::kFlat);
      SafeJoinForWriting(options.dir, it.file_name + ".part", PathShape::kFlat);
    } catch (const UnsafePathError& e) {
      failures.push_back({i, {it.row, it.url, std::string("refused: ") + e.what()}});
      continue;
    }
    if (names.insert(it.file_name).second) {
      items.push_back(it);
      order.push_back(i);
    }
  }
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
      AttemptResult a;
      bool resumed = false;
      for (int attempt = 0; attempt <= options.retries; ++attempt) {
        if (attempt > 0 && options.backoff_s > 0) {
          std::this_thread::sleep_for(
              std::chrono::duration<double>(options.backoff_s * std::pow(2.0, attempt - 1)));
        }
        if (curl) {
          a = Attempt(curl, item, options, part);
        } else {
          a = AttemptResult{};
          a.reason = "curl_easy_init failed";
        }
        resumed |= a.resumed;
        std::error_code ec;
        if (!a.keep_part) fs::remove(part, ec);
        if (a.reason.empty() || !a.retryable) break;
      }
      std::string reason = a.reason;
      if (reason.empty()) {
        std::error_code ec;
        if (const fault::Hit h = fault::At("download-rename", final_path)) {
          if (h.action == fault::Action::kAbort) fault::Kill();
          ec = std::error_code(h.error, std::generic_category());
        } else {
          fs::rename(part, final_path, ec);
        }
        if (ec) reason = "cannot rename " + part.string() + " to its name: " + ec.message();
      }
      std::lock_guard<std::mutex> lock(mu);
      if (reason.empty()) {
        ++report.downloaded;
        report.resumed += resumed ? 1 : 0;
      } else {
        failures.push_back({order[i], {item.row, item.url, reason}});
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
