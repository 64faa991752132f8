// Crash safety through the binary, with the fault-injection hook (core/fault.h): every command is
// killed at every artefact boundary (the n-th atomic write or rename, n = 1, 2, ... until a run
// completes without reaching n), each killed run leaves only complete files under their final
// names, and a plain rerun then produces the outputs of an uninterrupted run. Failing writes
// (ENOSPC, a read-only file system, EACCES, a parent that is a file) give an error naming the path
// and lose nothing; a second writer of an index folder is refused while the first holds its lock.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>

#include "underloc/core/atomic_file.h"
#include "underloc/core/fs.h"
#include "underloc/core/shell_for_tests.h"
#include "underloc/pipeline/synthetic_views.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

using CliRun = testing::ShellResult;

// Runs the CLI with `args` (shell-quoted by the caller) and UNDERLOC_FAULT=`fault` (unset when
// empty).
CliRun Cli(const std::string& args, const std::string& fault = "") {
  std::string cmd = fault.empty() ? "unset UNDERLOC_FAULT; " : "UNDERLOC_FAULT=" + fault + " ";
  cmd.append("exec ").append(UNDERLOC_CLI_PATH).append(" ").append(args);
  return testing::RunShell(cmd);
}

fs::path Tmp(const std::string& n) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "crash" / n;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// Measured durations differ between two runs of anything; they are left out of the comparison.
void DropTimings(nlohmann::json& j) {
  if (j.is_object()) {
    for (const char* k : {"timing_ms", "wall_ms", "total_ms", "ms_per_query", "total_ms_per_query"})
      j.erase(k);
    // What this run extracted and what it reused (index_summary.json) differ after a resume.
    if (j.contains("extracted") && j.contains("reused")) {
      j.erase("extracted");
      j.erase("reused");
    }
    for (auto& [k, v] : j.items()) DropTimings(v);
  } else if (j.is_array()) {
    for (auto& v : j) DropTimings(v);
  }
}

// Every file under `root` by relative path: JSON without timings, the rest as bytes. The
// temporaries a killed run leaves (`<name>.tmp.<pid>.<n>`, never read) and the lock file (it
// names the last holder's pid) are left out.
std::map<std::string, std::string> Tree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file() || IsAtomicWriteTemporary(e.path())) continue;
    const std::string rel = fs::relative(e.path(), root).generic_string();
    if (e.path().filename() == "index.lock") continue;
    std::string bytes = ReadFileToString(e.path());
    if (e.path().filename() == "timing.csv") {  // bench's measured times: the rows' first fields
      std::string kept;
      for (std::size_t b = 0; b < bytes.size();) {
        const std::size_t nl = std::min(bytes.find('\n', b), bytes.size());
        const std::string line = bytes.substr(b, nl - b);
        kept.append(line.substr(0, line.find(',', line.find(',') + 1))).append("\n");
        b = nl + 1;
      }
      bytes = kept;
    }
    if (e.path().filename() == "report.md") {  // without its section of measured times
      const auto at = bytes.find("## Time per query");
      if (at != std::string::npos) bytes.erase(at, bytes.find("\n## ", at) - at);
    }
    if (e.path().filename() == "report.html") {  // the same section of the page
      const auto at = bytes.find("<h2>Time per query");
      if (at != std::string::npos) bytes.erase(at, bytes.find("<h2>", at + 4) - at);
    }
    if (e.path().extension() == ".json") {
      auto j = nlohmann::json::parse(bytes);
      DropTimings(j);
      bytes = j.dump();
    }
    files[rel] = bytes;
  }
  return files;
}

// The first way `got` differs from `want` ("" when it does not): a file missing (unless
// `subset`: then `got` may lack files but holds no other), extra or with other contents.
std::string Difference(const std::map<std::string, std::string>& got,
                       const std::map<std::string, std::string>& want, bool subset) {
  for (const auto& [rel, bytes] : got) {
    if (!want.count(rel)) return "unexpected file " + rel;
    if (want.at(rel) != bytes) return rel + " differs from the uninterrupted run's";
  }
  if (!subset)
    for (const auto& [rel, bytes] : want)
      if (!got.count(rel)) return rel + " is missing";
  return "";
}

// Kills `args` (with "OUT" replaced by a fresh folder) at the n-th call of `site`, for every n
// until a run completes without the fault firing. After each kill the files present must be
// complete (each equal to the uninterrupted run's file of that name), and a plain rerun of the
// same command (or `rerun_args` when given) must give the uninterrupted run's tree. `prepare`
// fills the fresh folder before each run. Returns how many runs were killed.
int KillAtEveryBoundary(const std::string& name, const std::string& args, const std::string& site,
                        const std::function<void(const fs::path&)>& prepare = {},
                        const std::string& rerun_args = "") {
  auto with = [](std::string a, const fs::path& out) {
    for (std::size_t p; (p = a.find("OUT")) != std::string::npos;) a.replace(p, 3, out.string());
    return a;
  };
  // Every run uses the same folder: outputs may name it.
  const fs::path clean = Tmp(name);
  if (prepare) prepare(clean);
  const CliRun c = Cli(with(args, clean));
  EXPECT_EQ(c.code, 0) << c.out;
  const auto want = Tree(clean);
  int kills = 0;
  for (int n = 1; n < 500; ++n) {
    const fs::path out = Tmp(name);
    if (prepare) prepare(out);
    const std::string fault = site + ":" + std::to_string(n) + ":abort";
    const CliRun k = Cli(with(args, out), fault);
    if (!k.killed) {
      EXPECT_EQ(k.code, 0) << fault << ": " << k.out;
      EXPECT_EQ(Difference(Tree(out), want, false), "") << fault << ": the fault did not fire";
      break;
    }
    ++kills;
    if (const std::string d = Difference(Tree(out), want, true); !d.empty()) {
      ADD_FAILURE() << fault << ", after the kill: " << d;
      return -1;
    }
    const CliRun r = Cli(with(rerun_args.empty() ? args : rerun_args, out));
    if (r.code != 0) {
      ADD_FAILURE() << fault << ", rerun: " << r.out;
      return -1;
    }
    if (const std::string d = Difference(Tree(out), want, false); !d.empty()) {
      ADD_FAILURE() << fault << ", rerun: " << d;
      return -1;
    }
  }
  return kills;
}

// A small survey shared by the tests: 6 database views, 2 queries.
const testing::SyntheticSurvey& Survey() {
  static const testing::SyntheticSurvey s = testing::WriteSyntheticSurvey(Tmp("survey"), 6, {1, 4});
  return s;
}

std::string IndexArgs(const std::string& out = "OUT") {
  return "index --quiet --threads 1 --vlad-clusters 8 --max-keypoints 512 --images " +
         Survey().db.string() + " --out " + out;
}

TEST(Crash, IndexKilledAtEveryWriteAndRenameResumes) {
  // 6 feature files, vocabulary.bin, global.bin, index.json, index_summary.json.
  EXPECT_GE(KillAtEveryBoundary("index_w", IndexArgs(), "write"), 10);
  EXPECT_GE(KillAtEveryBoundary("index_r", IndexArgs(), "rename"), 10);
}

// `<site>.<ext>` counts only the files of that kind: killed at the first JSON write, the index
// holds its 6 feature files and binary matrices but no index.json yet.
TEST(Crash, FaultSiteNarrowedToOneKindOfFile) {
  const fs::path idx = Tmp("index_kind");
  const CliRun r = Cli(IndexArgs(idx.string()), "write.json:1");
  ASSERT_TRUE(r.killed) << r.out;
  int ulf = 0;
  for (const auto& e : fs::directory_iterator(idx / "features"))
    ulf += e.path().extension() == ".ulf";
  EXPECT_EQ(ulf, 6);
  EXPECT_TRUE(fs::exists(idx / "global.bin"));
  EXPECT_FALSE(fs::exists(idx / "index.json"));
}

TEST(Crash, QueryKilledAtEveryWriteReruns) {
  const fs::path idx = Tmp("query_index");
  ASSERT_EQ(Cli(IndexArgs(idx.string())).code, 0);
  const std::string args = "query --quiet --threads 1 --top-k 3 --index " + idx.string() +
                           " --images " + Survey().queries.string() + " --out OUT";
  EXPECT_GE(KillAtEveryBoundary("query", args, "write"), 3);  // matches, homographies, summary
}

// Small images and a coarse map keep the ~40 runs short.
fs::path TinySimulatorConfig() {
  const fs::path f = Tmp("sim_config") / "tiny.yaml";
  WriteFileAtomic(f,
                  "map:\n  resolution_mm: 8\ncamera:\n  width_px: 160\n  height_px: 120\n"
                  "output:\n  preview_max_px: 128\n");
  return f;
}

TEST(Crash, SimulateKilledAtEveryWriteReruns) {
  const std::string args = "simulate --quiet --seed 3 --preset easy --config " +
                           TinySimulatorConfig().string() +
                           " --visits 2 --size-m 2 --images-per-visit 2 --out OUT";
  EXPECT_GE(KillAtEveryBoundary("simulate", args, "write"), 10);
}

TEST(Crash, BenchKilledAtEveryWriteReruns) {
  const fs::path sim = Tmp("bench_sim");
  ASSERT_EQ(Cli("simulate --quiet --seed 4 --preset easy --visits 2 --size-m 2 "
                "--images-per-visit 4 --out " +
                sim.string())
                .code,
            0);
  const std::string args =
      "bench --quiet --threads 1 --vlad-clusters 8 --max-keypoints 512 "
      "--methods global --radius-m 1 --db " +
      (sim / "visit_1").string() + " --queries " + (sim / "visit_2").string() + " --out OUT";
  EXPECT_GE(KillAtEveryBoundary("bench", args, "write"), 12);
}

TEST(Crash, ImportKilledAtEveryWriteReruns) {
  // A SQUIDLE+ export of the survey's images, copied into the sequence.
  const fs::path src = Tmp("import_src");
  std::string csv = "path_best,timestamp_start,pose.lat,pose.lon,pose.dep\n";
  int i = 0;
  for (const auto& e : fs::directory_iterator(Survey().db)) {
    fs::copy_file(e.path(), src / e.path().filename());
    csv.append(e.path().filename().string())
        .append(",2018-07-18 03:00:0" + std::to_string(i) + ",26.63")
        .append(std::to_string(i))
        .append(",127.86,37\n");
    ++i;
  }
  WriteFileAtomic(src / "export.csv", csv);
  const std::string args = "import squidle " + (src / "export.csv").string() + " --out OUT";
  // A killed import left files behind: the rerun says --overwrite, as the refusal asks.
  EXPECT_GE(KillAtEveryBoundary("import", args, "write", {}, args + " --overwrite"), 8);
}

TEST(Crash, FailingWritesNameThePathAndKeepWhatWasWritten) {
  const fs::path out = Tmp("enospc");
  // The 4th write (of 6 feature files) fails as a full disk would.
  CliRun r = Cli(IndexArgs(out.string()), "write.ulf:4:enospc");
  EXPECT_EQ(r.code, 0) << r.out;  // one image failed; the index holds the other five
  EXPECT_NE(r.out.find("No space left on device"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find((out / "features").string()), std::string::npos) << r.out;
  EXPECT_EQ(ReadJsonFile(out / "index.json")["images"].size(), 5u);
  r = Cli(IndexArgs(out.string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("(1 new, 5 reused, 0 failed)"), std::string::npos) << r.out;
  // index.json on a read-only file system: a clear error naming it, the features kept.
  const fs::path ro = Tmp("erofs");
  r = Cli(IndexArgs(ro.string()), "write.json:1:erofs");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("cannot write " + (ro / "index.json").string() +
                       " (write): Read-only file system"),
            std::string::npos)
      << r.out;
  EXPECT_FALSE(fs::exists(ro / "index.json"));
  // Permission denied at the rename (tests run as root, whom chmod does not stop: the hook
  // gives the errno an unprivileged user would get).
  r = Cli(IndexArgs(ro.string()), "rename.json:1:eacces");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("(rename): Permission denied"), std::string::npos) << r.out;
  r = Cli(IndexArgs(ro.string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("(0 new, 6 reused, 0 failed)"), std::string::npos) << r.out;
  // A parent of the output that is a file (ENOTDIR, whoever runs it).
  const fs::path file = Tmp("notdir") / "file";
  WriteFileAtomic(file, "x");
  r = Cli(IndexArgs((file / "idx").string()));
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(
      r.out.find("cannot create index folder " + (file / "idx").string() + ": Not a directory"),
      std::string::npos)
      << r.out;
  EXPECT_EQ(ReadFileToString(file), "x");
  // Missing parent folders are created.
  r = Cli(IndexArgs((Tmp("deep") / "a" / "b" / "idx").string()));
  EXPECT_EQ(r.code, 0) << r.out;
  // A malformed hook is refused, not ignored.
  r = Cli(IndexArgs(Tmp("typo").string()), "wirte:1");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("unknown site 'wirte'"), std::string::npos) << r.out;
}

// A read that fails (here: EIO on the index's manifest) names the file.
TEST(Crash, FailingReadNamesTheFile) {
  const fs::path idx = Tmp("read_index");
  ASSERT_EQ(Cli(IndexArgs(idx.string())).code, 0);
  const CliRun r = Cli("query --quiet --index " + idx.string() + " --images " +
                           Survey().queries.string() + " --out " + Tmp("read_out").string(),
                       "read.json:1:fail");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(
      r.out.find("cannot read file: " + (idx / "index.json").string() + ": Input/output error"),
      std::string::npos)
      << r.out;
}

// Two `index` processes into one folder: the first is stopped at its second write (holding the
// lock, UNDERLOC_FAULT=write:2:stop), the second is refused naming the first's pid, and the first
// then finishes the index it started.
TEST(Crash, TwoIndexProcessesIntoOneFolder) {
  const fs::path idx = Tmp("two_writers"), one = Tmp("two_writers_alone");
  ASSERT_EQ(Cli(IndexArgs(one.string())).code, 0);
  const std::string images = Survey().db.string(), out = idx.string();
  const pid_t first = fork();
  if (first == 0) {
    setenv("UNDERLOC_FAULT", "write:2:stop", 1);
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(null, 2);
    execl(UNDERLOC_CLI_PATH, UNDERLOC_CLI_PATH, "index", "--quiet", "--threads", "1",
          "--vlad-clusters", "8", "--max-keypoints", "512", "--images", images.c_str(), "--out",
          out.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  int st = 0;
  ASSERT_EQ(waitpid(first, &st, WUNTRACED), first);
  ASSERT_TRUE(WIFSTOPPED(st)) << "the first run ended before its second write";
  const CliRun second = Cli(IndexArgs(out));
  EXPECT_EQ(second.code, 2) << second.out;
  EXPECT_NE(second.out.find("index " + out + " is locked by pid " + std::to_string(first)),
            std::string::npos)
      << second.out;
  kill(first, SIGCONT);
  ASSERT_EQ(waitpid(first, &st, 0), first);
  ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << st;
  for (const char* f : {"index.json", "global.bin", "vocabulary.bin"})
    EXPECT_EQ(ReadFileToString(idx / f), ReadFileToString(one / f)) << f;
}

TEST(Crash, SecondWriterOfAnIndexIsRefusedWhileTheFirstHoldsTheLock) {
  const fs::path idx = Tmp("locked");
  // This process plays the first writer: it holds IDX/index.lock as `index` would.
  const fs::path lock = idx / "index.lock";
  WriteFileAtomic(lock, std::to_string(::getpid()) + "\n");
  const int fd = ::open(lock.c_str(), O_RDWR);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  CliRun r = Cli(IndexArgs(idx.string()));
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("index " + idx.string() + " is locked by pid " + std::to_string(::getpid())),
            std::string::npos)
      << r.out;
  EXPECT_FALSE(fs::exists(idx / "features")) << "the refused run wrote into the index";
  // Shards share the folder with each other, not with a full run.
  r = Cli(IndexArgs(idx.string()) + " --shard 0/2");
  EXPECT_EQ(r.code, 2) << r.out;
  ::close(fd);  // released
  // A lock file left by a dead process (here: a child that has exited) is taken over.
  const pid_t child = fork();
  if (child == 0) _exit(0);
  waitpid(child, nullptr, 0);
  WriteFileAtomic(lock, std::to_string(child) + "\n");
  r = Cli(IndexArgs(idx.string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(ReadFileToString(lock), "") << "released on exit";
}

}  // namespace
}  // namespace underloc
