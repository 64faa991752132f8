// libcurl downloads against a local HTTP/1.1 server on 127.0.0.1 started by the test: parallel
// fetches, retries after 500s, no retry after 404, resume with a Range request, a server that
// ignores Range, files already present; and `underloc import squidle --download` end to end.
#include "underloc/datasets/download.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/shell_for_tests.h"
#include "underloc/datasets/vslamlab.h"

namespace underloc::datasets {
namespace {
namespace fs = std::filesystem;

class TestServer {
 public:
  std::map<std::string, std::string> files;  // path → body
  std::map<std::string, int> fail_first;     // path → 500 responses before success
  std::set<std::string> ignore_range;        // paths that answer 200 to a Range request
  // Misbehaviour per path: "stall" (headers and 10 bytes, then nothing), "drop" (the first
  // response closes half-way through the body), "long" (Content-Length 1000 above the body),
  // "loop" (a redirect to itself), "html" (Content-Type text/html), "endless" (a body that
  // never ends).
  std::map<std::string, std::string> mode;

  void Start() {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    ASSERT_GE(fd_, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    ASSERT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    ASSERT_EQ(::listen(fd_, 64), 0);
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
    thread_ = std::thread([this] { Loop(); });
  }
  void Stop() {
    stop_ = true;
    ::shutdown(fd_, SHUT_RDWR);
    ::close(fd_);
    if (thread_.joinable()) thread_.join();
    for (auto& t : workers_) t.join();
  }
  ~TestServer() {
    if (!stop_) Stop();
  }
  std::string Url(const std::string& path) const {
    return "http://127.0.0.1:" + std::to_string(port_) + path;
  }
  int Requests(const std::string& path) {
    std::lock_guard<std::mutex> l(mu_);
    return requests_[path];
  }
  std::string LastRange(const std::string& path) {
    std::lock_guard<std::mutex> l(mu_);
    return ranges_[path];
  }

 private:
  void Loop() {
    while (!stop_) {
      const int c = ::accept(fd_, nullptr, nullptr);
      if (c < 0) break;
      std::lock_guard<std::mutex> l(mu_);
      workers_.emplace_back([this, c] { Handle(c); });
    }
  }
  void Handle(int c) {
    std::string req;
    char buf[4096];
    while (req.find("\r\n\r\n") == std::string::npos) {
      const ssize_t n = ::recv(c, buf, sizeof buf, 0);
      if (n <= 0) break;
      req.append(buf, n);
    }
    const auto sp1 = req.find(' '), sp2 = req.find(' ', sp1 + 1);
    std::string path = req.substr(sp1 + 1, sp2 - sp1 - 1);
    path = path.substr(0, path.find('?'));  // static files: the query string is ignored
    std::string range;
    std::string lower = req;
    for (char& ch : lower) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (const auto r = lower.find("\r\nrange: bytes="); r != std::string::npos) {
      const auto e = req.find("\r\n", r + 2);
      range = req.substr(r + 15, e - r - 15);
    }
    std::string head, body, how;
    std::size_t send_only = std::string::npos;  // "drop": bytes sent before closing
    {
      std::lock_guard<std::mutex> l(mu_);
      ++requests_[path];
      ranges_[path] = range;
      auto f = files.find(path);
      how = mode.count(path) ? mode[path] : "";
      if (how == "drop" && requests_[path] > 1) how.clear();
      if (how == "loop") {
        head = "HTTP/1.1 302 Found\r\nLocation: " + path + "\r\nContent-Length: 0\r\n";
      } else if (how == "stall" || how == "endless") {
        head = "HTTP/1.1 200 OK\r\nContent-Type: image/jpeg\r\n";
      } else if (f != files.end() && how == "drop") {
        body = f->second;
        send_only = body.size() / 2;
        head = "HTTP/1.1 200 OK\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
      } else if (f != files.end() && how == "long") {
        body = f->second;
        head = "HTTP/1.1 200 OK\r\nContent-Length: " + std::to_string(body.size() + 1000) + "\r\n";
      } else if (f != files.end() && how == "html") {
        body = f->second;
        head = "HTTP/1.1 200 OK\r\nContent-Type: text/html\r\nContent-Length: " +
               std::to_string(body.size()) + "\r\n";
      } else if (f == files.end()) {
        head = "HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n";
      } else if (fail_first[path] > 0) {
        --fail_first[path];
        head = "HTTP/1.1 500 Internal Server Error\r\nContent-Length: 0\r\n";
      } else if (!range.empty() && !ignore_range.count(path)) {
        const std::size_t start = std::stoul(range);
        if (start >= f->second.size()) {
          head = "HTTP/1.1 416 Range Not Satisfiable\r\nContent-Length: 0\r\n";
        } else {
          body = f->second.substr(start);
          head = "HTTP/1.1 206 Partial Content\r\nContent-Range: bytes " + std::to_string(start) +
                 "-" + std::to_string(f->second.size() - 1) + "/" +
                 std::to_string(f->second.size()) +
                 "\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
        }
      } else {
        body = f->second;
        head = "HTTP/1.1 200 OK\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
      }
    }
    std::string resp = head;
    resp.append("Connection: close\r\n\r\n").append(body.substr(0, send_only));
    if (how == "stall") resp.append("\xFF\xD8\xFF stall");
    bool ok = SendAll(c, resp);
    if (how == "endless") {
      const std::string chunk(1 << 16, 'x');
      while (ok && !stop_) ok = SendAll(c, chunk);
    }
    if (how == "stall") {
      // Hold the connection open, sending nothing, until the client gives up (or the test ends).
      pollfd p{c, POLLIN, 0};
      char b[256];
      while (!stop_ && ::poll(&p, 1, 20) >= 0)
        if ((p.revents & (POLLIN | POLLHUP | POLLERR)) && ::recv(c, b, sizeof b, 0) <= 0) break;
    }
    ::close(c);
  }
  static bool SendAll(int c, const std::string& s) {
    for (std::size_t sent = 0; sent < s.size();) {
      const ssize_t n = ::send(c, s.data() + sent, s.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return false;
      sent += n;
    }
    return true;
  }
  int fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::vector<std::thread> workers_;
  std::mutex mu_;
  std::map<std::string, int> requests_;
  std::map<std::string, std::string> ranges_;
};

fs::path Fresh(const std::string& name) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "datasets_download" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string Body(int n, char seed) {
  std::string s(n, ' ');
  for (int i = 0; i < n; ++i) s[i] = static_cast<char>(seed + i % 23);
  return s;
}

DownloadOptions Fast(const fs::path& dir) {
  DownloadOptions o;
  o.dir = dir;
  o.parallel = 3;
  o.retries = 3;
  o.backoff_s = 0.01;
  o.connect_timeout_s = 5;
  o.timeout_s = 20;
  o.quiet = true;
  return o;
}

TEST(Download, ParallelRetriesNotFoundResumeAndSkip) {
  if (!HaveDownloadSupport()) GTEST_SKIP() << "built without libcurl";
  TestServer srv;
  for (int i = 0; i < 6; ++i)
    srv.files["/m/img" + std::to_string(i) + ".jpg"] = Body(3000 + i, 'a');
  srv.fail_first["/m/img2.jpg"] = 2;  // two 500s, then OK
  srv.files["/m/big.bin"] = Body(5000, 'A');
  srv.files["/m/norange.bin"] = Body(4000, '0');
  srv.ignore_range.insert("/m/norange.bin");
  srv.Start();
  const fs::path dir = Fresh("basic");
  WriteFileAtomic(dir / "big.bin.part", srv.files["/m/big.bin"].substr(0, 1000));
  WriteFileAtomic(dir / "norange.bin.part", "garbage that must be replaced");
  WriteFileAtomic(dir / "present.jpg", "already here");
  std::vector<DownloadItem> items;
  for (int i = 0; i < 6; ++i) {
    items.push_back({srv.Url("/m/img" + std::to_string(i) + ".jpg"),
                     "img" + std::to_string(i) + ".jpg", static_cast<std::size_t>(i + 2)});
  }
  items.push_back({srv.Url("/m/missing.jpg"), "missing.jpg", 20});
  items.push_back({srv.Url("/m/big.bin"), "big.bin", 21});
  items.push_back({srv.Url("/m/norange.bin"), "norange.bin", 22});
  items.push_back({srv.Url("/m/present.jpg"), "present.jpg", 23});
  items.push_back({srv.Url("/m/img0.jpg"), "img0.jpg", 24});  // duplicate name: fetched once
  const DownloadReport r = DownloadFiles(items, Fast(dir));
  srv.Stop();
  EXPECT_EQ(r.downloaded, 8u);
  EXPECT_EQ(r.resumed, 1u);
  EXPECT_EQ(r.already_present, 1u);
  ASSERT_EQ(r.failures.size(), 1u);
  EXPECT_EQ(r.failures[0].row, 20u);
  EXPECT_EQ(r.failures[0].reason, "HTTP 404");
  EXPECT_EQ(srv.Requests("/m/missing.jpg"), 1);  // a 404 is not retried
  EXPECT_EQ(srv.Requests("/m/img2.jpg"), 3);     // 500, 500, 200
  EXPECT_EQ(srv.Requests("/m/img0.jpg"), 1);
  EXPECT_EQ(srv.LastRange("/m/big.bin"), "1000-");
  for (int i = 0; i < 6; ++i) {
    const std::string f = "img" + std::to_string(i) + ".jpg";
    EXPECT_EQ(ReadFileToString(dir / f), srv.files["/m/" + f]) << f;
  }
  EXPECT_EQ(ReadFileToString(dir / "big.bin"), srv.files["/m/big.bin"]);
  EXPECT_EQ(ReadFileToString(dir / "norange.bin"), srv.files["/m/norange.bin"]);
  EXPECT_EQ(ReadFileToString(dir / "present.jpg"), "already here");
  EXPECT_FALSE(fs::exists(dir / "big.bin.part"));
  EXPECT_FALSE(fs::exists(dir / "missing.jpg"));
  EXPECT_FALSE(fs::exists(dir / "missing.jpg.part") && fs::file_size(dir / "missing.jpg.part") > 0);
}

TEST(Download, BadOptionsAndNames) {
  DownloadOptions o;
  EXPECT_THROW(DownloadFiles({}, o), OptionError);  // no dir
  o.dir = Fresh("bad");
  o.parallel = 0;
  EXPECT_THROW(DownloadFiles({}, o), OptionError);
}

// Every way a server can misbehave, one row each: each row is retried (when it may succeed) or
// not, and reported; the size cap and the timeouts hold; nothing partial or refused is left under
// a final name.
TEST(Download, MisbehavingServer) {
  if (!HaveDownloadSupport()) GTEST_SKIP() << "built without libcurl";
  TestServer srv;
  const std::string jpeg = "\xFF\xD8\xFF" + Body(30000, 'j');
  for (const char* p : {"/ok.jpg", "/drop.jpg", "/long.jpg", "/html.jpg", "/fake.jpg"})
    srv.files[p] = jpeg;
  srv.files["/fake.jpg"] = "<html><body>login</body></html>";
  srv.files["/e500.jpg"] = jpeg;
  srv.fail_first["/e500.jpg"] = 100;  // always 500
  srv.mode["/drop.jpg"] = "drop";
  srv.mode["/long.jpg"] = "long";
  srv.mode["/html.jpg"] = "html";
  srv.mode["/stall.jpg"] = "stall";
  srv.mode["/loop.jpg"] = "loop";
  srv.mode["/endless.jpg"] = "endless";
  srv.Start();
  const fs::path dir = Fresh("misbehaving");
  std::vector<DownloadItem> items;
  std::size_t row = 2;
  for (const char* n :
       {"ok", "drop", "long", "html", "fake", "e500", "e404", "stall", "loop", "endless"})
    items.push_back({srv.Url("/" + std::string(n) + ".jpg"), std::string(n) + ".jpg", row++});
  DownloadOptions o = Fast(dir);
  o.retries = 1;
  o.timeout_s = 2;  // the stall is cut after max(1, 2/10) s below 100 B/s
  o.max_bytes = 200000;
  o.require_image = true;
  const DownloadReport r = DownloadFiles(items, o);
  srv.Stop();
  std::map<std::string, std::string> failed;  // file name -> reason
  for (const auto& f : r.failures) failed[items[f.row - 2].file_name] = f.reason;
  EXPECT_EQ(r.downloaded, 2u);  // ok, and drop on its second try (resumed)
  EXPECT_EQ(r.resumed, 1u);
  EXPECT_EQ(ReadFileToString(dir / "ok.jpg"), jpeg);
  EXPECT_EQ(ReadFileToString(dir / "drop.jpg"), jpeg);
  EXPECT_EQ(srv.LastRange("/drop.jpg"), std::to_string(jpeg.size() / 2) + "-");
  EXPECT_EQ(failed.size(), 8u);
  EXPECT_NE(failed["html.jpg"].find("text/html, not an image"), std::string::npos);
  EXPECT_NE(failed["fake.jpg"].find("not an image"), std::string::npos);
  EXPECT_EQ(failed["e500.jpg"], "HTTP 500");
  EXPECT_EQ(failed["e404.jpg"], "HTTP 404");
  EXPECT_NE(failed["loop.jpg"].find("redirect"), std::string::npos) << failed["loop.jpg"];
  EXPECT_NE(failed["endless.jpg"].find("size cap of 200000 bytes"), std::string::npos);
  EXPECT_FALSE(failed["stall.jpg"].empty());
  EXPECT_FALSE(failed["long.jpg"].empty());
  // Retried: what may succeed later; not retried: what cannot.
  EXPECT_EQ(srv.Requests("/e500.jpg"), 2);
  EXPECT_EQ(srv.Requests("/stall.jpg"), 2);
  EXPECT_EQ(srv.Requests("/e404.jpg"), 1);
  EXPECT_EQ(srv.Requests("/html.jpg"), 1);
  EXPECT_EQ(srv.Requests("/endless.jpg"), 1);
  for (const auto& [name, reason] : failed) {
    EXPECT_FALSE(fs::exists(dir / name)) << name << ": " << reason;
    // Garbage is removed; a transient failure keeps its .part for a later run to resume.
    if (name != "stall.jpg" && name != "long.jpg") {
      EXPECT_FALSE(fs::exists(dir / (name + ".part"))) << name;
    }
  }
}

TEST(Download, NamesThatCouldWriteOutsideAreRefusedRowByRow) {
  if (!HaveDownloadSupport()) GTEST_SKIP() << "built without libcurl";
  TestServer srv;
  srv.files["/good.jpg"] = "\xFF\xD8\xFF good";
  srv.Start();
  const fs::path dir = Fresh("names") / "images";
  fs::create_directories(dir);
  const fs::path outside = dir.parent_path() / "outside.jpg";
  WriteFileAtomic(outside, "do not touch");
  fs::create_symlink(outside, dir / "link.jpg.part");  // planted in the output tree
  const std::string url = srv.Url("/good.jpg");
  const std::vector<DownloadItem> items = {
      {url, "../outside.jpg", 2}, {url, "/tmp/abs.jpg", 3}, {url, std::string("a\0b.jpg", 7), 4},
      {url, "a\nb.jpg", 5},       {url, "sub/x.jpg", 6},    {url, "..", 7},
      {url, "link.jpg", 8},       {url, "good.jpg", 9}};
  DownloadOptions o = Fast(dir);
  o.require_image = true;
  const DownloadReport r = DownloadFiles(items, o);
  srv.Stop();
  EXPECT_EQ(r.downloaded, 1u);
  ASSERT_EQ(r.failures.size(), 7u);
  for (std::size_t i = 0; i < 7; ++i) {
    EXPECT_EQ(r.failures[i].row, i + 2);
    EXPECT_EQ(r.failures[i].reason.rfind("refused: ", 0), 0u) << r.failures[i].reason;
  }
  EXPECT_NE(r.failures[2].reason.find("NUL"), std::string::npos);
  EXPECT_NE(r.failures[3].reason.find("'a\\x0ab.jpg' has a control character"), std::string::npos)
      << r.failures[3].reason;
  EXPECT_NE(r.failures[6].reason.find("symbolic link"), std::string::npos);
  EXPECT_EQ(ReadFileToString(outside), "do not touch");
  EXPECT_EQ(ReadFileToString(dir / "good.jpg"), "\xFF\xD8\xFF good");
}

int RunCli(const std::string& cmd) {
  const int rc = std::system((cmd + " > /dev/null 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

using Ran = underloc::testing::ShellResult;
Ran RunCapture(const std::string& cmd) { return underloc::testing::RunShell(cmd); }

std::map<std::string, std::string> TreeOf(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file())
      files[fs::relative(e.path(), root).generic_string()] = ReadFileToString(e.path());
  return files;
}

// `import squidle --download` killed in the middle of every body chunk and at every rename of a
// finished download: the rerun resumes (a Range request for what the .part holds) and gives the
// files and the sequence of an uninterrupted run; a .part is never taken for a finished file.
TEST(Download, ImportDownloadKilledAnywhereResumes) {
  if (!HaveDownloadSupport()) GTEST_SKIP() << "built without libcurl";
  const fs::path cli = UNDERLOC_CLI_PATH;
  if (!fs::exists(cli)) GTEST_SKIP() << "underloc binary not built: " << cli;
  TestServer srv;
  srv.files["/m/a.jpg"] = "\xFF\xD8\xFF" + Body(40000, 'a');  // several write chunks
  srv.files["/m/b.jpg"] = "\xFF\xD8\xFF" + Body(30000, 'b');
  srv.Start();
  const fs::path root = Fresh("kill");
  WriteFileAtomic(root / "export.csv",
                  "path_best,timestamp_start,pose.lat,pose.lon,pose.dep\n" + srv.Url("/m/a.jpg") +
                      ",2018-07-18 03:00:00,26.6361,127.8653,37\n" + srv.Url("/m/b.jpg") +
                      ",2018-07-18 03:00:01,26.6362,127.8654,37\n");
  auto cmd = [&](const std::string& run, const std::string& fault) {
    std::string c = fault.empty() ? "unset UNDERLOC_FAULT; " : "UNDERLOC_FAULT=" + fault + " ";
    c.append("exec '").append(cli.string()).append("' import squidle '");
    c.append((root / "export.csv").string()).append("' --images '");
    c.append((root / run / "imgs").string()).append("' --out '");
    c.append((root / run / "seq").string()).append("' --download --downloads 1 --retries 0");
    return c;
  };
  ASSERT_EQ(RunCapture(cmd("clean", "")).code, 0);
  const auto want = TreeOf(root / "clean" / "seq");
  int kills = 0;
  for (const char* site : {"download", "download-rename"}) {
    for (int n = 1; n < 100; ++n) {
      fs::remove_all(root / "killed");
      const std::string fault = std::string(site) + ":" + std::to_string(n) + ":abort";
      const Ran k = RunCapture(cmd("killed", fault));
      if (!k.killed) {
        EXPECT_EQ(k.code, 0) << fault << ": " << k.out;
        break;
      }
      ++kills;
      for (const char* f : {"a.jpg", "b.jpg"}) {  // only a finished file carries its name
        if (fs::exists(root / "killed" / "imgs" / f)) {
          EXPECT_EQ(ReadFileToString(root / "killed" / "imgs" / f),
                    srv.files[std::string("/m/") + f]);
        }
      }
      const Ran r = RunCapture(cmd("killed", ""));
      ASSERT_EQ(r.code, 0) << fault << ", rerun: " << r.out;
      EXPECT_EQ(ReadFileToString(root / "killed" / "imgs" / "a.jpg"), srv.files["/m/a.jpg"]);
      EXPECT_EQ(ReadFileToString(root / "killed" / "imgs" / "b.jpg"), srv.files["/m/b.jpg"]);
      EXPECT_FALSE(fs::exists(root / "killed" / "imgs" / "a.jpg.part"));
      auto got = TreeOf(root / "killed" / "seq");
      ASSERT_EQ(got.size(), want.size()) << fault;
      for (const auto& [rel, bytes] : want) {
        // The sequence's files name the folder they were written in; compare with it replaced.
        std::string g = got[rel];
        const std::string from = (root / "killed").string(), to = (root / "clean").string();
        for (std::size_t p; (p = g.find(from)) != std::string::npos;) g.replace(p, from.size(), to);
        EXPECT_TRUE(g == bytes) << fault << ": " << rel;
      }
    }
  }
  EXPECT_GE(kills, 4);  // a.jpg in >= 3 chunks, b.jpg in >= 2, and 2 renames
  EXPECT_GE(srv.Requests("/m/a.jpg"), 3);
  srv.Stop();
}

// One `..%2F` URL among good rows: that row alone is refused (with its row number) and reported;
// the others are downloaded and imported. --strict makes it fatal.
TEST(Download, ImportSkipsAnUnsafeNameAndImportsTheRest) {
  if (!HaveDownloadSupport()) GTEST_SKIP() << "built without libcurl";
  const fs::path cli = UNDERLOC_CLI_PATH;
  if (!fs::exists(cli)) GTEST_SKIP() << "underloc binary not built: " << cli;
  TestServer srv;
  srv.files["/m/a.jpg"] = "\xFF\xD8\xFF a";
  srv.files["/m/b.jpg"] = "\xFF\xD8\xFF b";
  srv.files["/m/../evil.jpg"] = "\xFF\xD8\xFF evil";
  srv.Start();
  const fs::path d = Fresh("unsafe");
  WriteFileAtomic(d / "export.csv",
                  "path_best,timestamp_start,pose.lat,pose.lon,pose.dep\n" + srv.Url("/m/a.jpg") +
                      ",2018-07-18 03:00:00,26.6361,127.8653,37\n" + srv.Url("/m/..%2Fevil.jpg") +
                      ",2018-07-18 03:00:01,26.6362,127.8654,37\n" + srv.Url("/m/b.jpg") +
                      ",2018-07-18 03:00:02,26.6363,127.8655,37\n");
  const std::string base = "'" + cli.string() + "' import squidle '" + (d / "export.csv").string() +
                           "' --images '" + (d / "imgs").string() + "' --download --retries 0";
  Ran r = RunCapture(base + " --out '" + (d / "seq").string() + "'");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(ReadVslamLab(d / "seq").images.size(), 2u);
  EXPECT_FALSE(fs::exists(d / "evil.jpg"));
  const std::string issues = ReadFileToString(d / "seq" / "import_issues.csv");
  EXPECT_NE(issues.find("3,unsafe file name,file name '../evil.jpg' has a folder separator"),
            std::string::npos)
      << issues;
  EXPECT_NE(ReadFileToString(d / "seq" / "download_failures.csv").find("3,"), std::string::npos);
  r = RunCapture(base + " --strict --out '" + (d / "strict").string() + "'");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("export.csv:3: download failed"), std::string::npos) << r.out;
  srv.Stop();
}

TEST(Download, ImportSquidleDownloadEndToEnd) {
  if (!HaveDownloadSupport()) GTEST_SKIP() << "built without libcurl";
  const fs::path cli = UNDERLOC_CLI_PATH;
  if (!fs::exists(cli)) GTEST_SKIP() << "underloc binary not built: " << cli;
  TestServer srv;
  srv.files["/media/a.jpg"] = "\xFF\xD8\xFF" + Body(2000, 'a');
  srv.files["/media/b.jpg"] = "\xFF\xD8\xFF" + Body(2100, 'b');
  srv.Start();
  const fs::path d = Fresh("cli");
  WriteFileAtomic(d / "export.csv",
                  "path_best,timestamp_start,pose.lat,pose.lon,pose.dep\n" +
                      srv.Url("/media/a.jpg") + "?sig=1,2018-07-18 03:00:00,26.6361,127.8653,37\n" +
                      srv.Url("/media/b.jpg") + ",2018-07-18 03:00:01,26.6362,127.8654,37\n" +
                      srv.Url("/media/gone.jpg") + ",2018-07-18 03:00:02,26.6363,127.8655,37\n");
  const std::string cmd = "'" + cli.string() + "' import squidle '" + (d / "export.csv").string() +
                          "' --images '" + (d / "imgs").string() + "' --out '" +
                          (d / "seq").string() + "' --download --retries 1 --downloads 2";
  ASSERT_EQ(RunCli(cmd), 0);
  srv.Stop();
  EXPECT_EQ(ReadFileToString(d / "imgs" / "a.jpg"), srv.files["/media/a.jpg"]);
  const Sequence s = ReadVslamLab(d / "seq");
  EXPECT_EQ(s.images.size(), 2u);  // gone.jpg: 404, then a "missing image" row
  const std::string issues = ReadFileToString(d / "seq" / "import_issues.csv");
  EXPECT_NE(issues.find("4,missing image"), std::string::npos) << issues;
  EXPECT_TRUE(fs::exists(d / "seq" / "download_failures.csv"));
}

}  // namespace
}  // namespace underloc::datasets
