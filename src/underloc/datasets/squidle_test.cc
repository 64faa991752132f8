// SQUIDLE+ export import: robust CSV, rejected rows with their numbers, strict mode, UTM, and the
// `underloc import squidle` command end to end.
#include "underloc/datasets/squidle.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/datasets/utm.h"
#include "underloc/datasets/vslamlab.h"

namespace underloc::datasets {
namespace {
namespace fs = std::filesystem;

fs::path Fresh(const std::string& name) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "datasets_squidle" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// BOM, CRLF, quoted fields with commas and doubled quotes; rows 3-7 and 9 are bad.
const char* kExport =
    "\xEF\xBB\xBFid,path_best,timestamp_start,pose.lat,pose.lon,pose.alt,pose.dep,"
    "deployment.key\r\n"
    "1,imgs/img1.jpg,2018-07-18 03:12:45.5,26.6361,127.8653,2.1,37.2,\"ssk18-01, \"\"A\"\"\"\r\n"
    "2,imgs/img3.jpg,2018-07-18 03:12:46,,127.8653,2.0,37.0,ssk18-01\r\n"
    "3,imgs/img4.jpg,2018-07-18 03:12:47,NaN,127.8653,2.0,37.0,ssk18-01\r\n"
    "4,imgs/img5.jpg,2018-07-18 03:12:48,26.6362,127.8654,2.0,-3.5,ssk18-01\r\n"
    "5,imgs/img1.jpg,2018-07-18 03:12:49,26.6361,127.8653,2.1,37.2,ssk18-01\r\n"
    "6,imgs/img9.jpg,2018-07-18 03:12:50,26.6363,127.8655,2.0,37.0,ssk18-01\r\n"
    "7,\"https://squidle.org/api/media/img2.jpg?sig=a,b\",2018-07-18T03:12:40Z,26.6360,"
    "127.8652,,36.9,\"x, y\"\r\n"
    "8,imgs/img6.jpg,18/07/2018,26.6360,127.8652,2.0,36.9,ssk18-01\r\n";

fs::path WriteFixture(const std::string& name) {
  const fs::path d = Fresh(name);
  fs::create_directories(d / "imgs");
  for (const char* f : {"img1.jpg", "img2.jpg", "img3.jpg", "img4.jpg", "img5.jpg", "img6.jpg"}) {
    WriteFileAtomic(d / "imgs" / f, "jpeg");
  }
  WriteFileAtomic(d / "export.csv", kExport);
  return d;
}

TEST(Squidle, Iso8601AndMediaNames) {
  EXPECT_EQ(ParseIso8601Ns("1970-01-01T00:00:00Z"), 0);
  EXPECT_EQ(ParseIso8601Ns("2000-03-01 00:00:00"), 951868800LL * 1000000000LL);
  EXPECT_EQ(ParseIso8601Ns("1970-01-01T09:00:00+09:00"), 0);
  EXPECT_EQ(ParseIso8601Ns("1970-01-01 00:00:01.5"), 1500000000);
  EXPECT_EQ(ParseIso8601Ns("1970-01-02"), 86400LL * 1000000000LL);
  EXPECT_FALSE(ParseIso8601Ns("18/07/2018"));
  EXPECT_FALSE(ParseIso8601Ns("2018-13-01"));
  EXPECT_FALSE(ParseIso8601Ns("2018-07-18 03:12:45junk"));
  // Outside int64 nanoseconds (1678-2261): unparsable, not an overflow (found by fuzzing).
  EXPECT_FALSE(ParseIso8601Ns("0499-07-18 03:12:45.5"));
  EXPECT_FALSE(ParseIso8601Ns("9999-12-31 23:59:59"));
  EXPECT_TRUE(ParseIso8601Ns("2261-01-01 00:00:00"));
  EXPECT_EQ(MediaFileName("https://x.org/y/img%201.jpg?sig=a"), "img 1.jpg");
  EXPECT_EQ(MediaFileName("imgs/a.png"), "a.png");
}

TEST(Squidle, RejectsBadRowsWithRowNumbers) {
  const fs::path d = WriteFixture("report");
  SquidleOptions o;
  o.images_dir = d / "imgs";
  const SquidleImport imp = ReadSquidleExport(d / "export.csv", o);
  EXPECT_EQ(imp.rows_read, 8u);
  ASSERT_EQ(imp.issues.size(), 6u);
  const std::vector<std::size_t> rows = {3, 4, 5, 6, 7, 9};
  const std::vector<std::string> why = {"missing or NaN coordinates",
                                        "missing or NaN coordinates",
                                        "negative depth -3.5",
                                        "duplicate media of row 2",
                                        "missing image",
                                        "invalid timestamp '18/07/2018'"};
  for (std::size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(imp.issues[i].row, rows[i]);
    EXPECT_NE(imp.issues[i].reason.find(why[i]), std::string::npos) << imp.issues[i].reason;
  }
  const Sequence& s = imp.sequence;
  ASSERT_EQ(s.images.size(), 2u);
  // Sorted by time: the URL row (03:12:40) comes first.
  EXPECT_EQ(s.images[0].name, "img2.jpg");
  EXPECT_EQ(s.images[0].source_row, 8u);
  EXPECT_FALSE(s.images[0].altitude_m);
  EXPECT_EQ(s.images[1].name, "img1.jpg");
  EXPECT_EQ(*s.images[1].timestamp_ns - *s.images[0].timestamp_ns, 5500000000LL);
  EXPECT_EQ(s.utm_zone, "52N");
  const UtmPoint u = LatLonToUtm(26.6361, 127.8653, ParseUtmZone("52R"));
  EXPECT_DOUBLE_EQ(s.images[1].position->x_m, u.easting_m);
  EXPECT_DOUBLE_EQ(*s.images[1].position->z_m, -37.2);
  EXPECT_DOUBLE_EQ(*s.images[1].depth_m, 37.2);
  EXPECT_DOUBLE_EQ(*s.images[1].altitude_m, 2.1);
  // Forced zone + origin.
  o.utm_zone = "52R";
  o.origin_m = std::array<double, 2>{u.easting_m - 10.0, u.northing_m + 5.0};
  const SquidleImport imp2 = ReadSquidleExport(d / "export.csv", o);
  EXPECT_NEAR(imp2.sequence.images[1].position->x_m, 10.0, 1e-9);
  EXPECT_NEAR(imp2.sequence.images[1].position->y_m, -5.0, 1e-9);
}

TEST(Squidle, StrictAndMalformedFiles) {
  const fs::path d = WriteFixture("strict");
  SquidleOptions o;
  o.images_dir = d / "imgs";
  o.strict = true;
  try {
    ReadSquidleExport(d / "export.csv", o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("export.csv:3"), std::string::npos) << e.what();
  }
  WriteFileAtomic(d / "nolon.csv", "path_best,pose.lat,pose.dep\na.jpg,1,2\n");
  try {
    ReadSquidleExport(d / "nolon.csv", {});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nolon.csv:1: missing column 'pose.lon'"),
              std::string::npos)
        << e.what();
  }
  // Without --images, a URL cannot be mapped; a relative path is relative to the CSV.
  const SquidleImport imp = ReadSquidleExport(d / "export.csv", {});
  EXPECT_EQ(imp.sequence.images.size(), 1u);
  EXPECT_NE(imp.issues.back().reason.find("invalid timestamp"), std::string::npos);
  bool url_issue = false;
  for (const auto& is : imp.issues) url_issue |= is.reason.find("is a URL") != std::string::npos;
  EXPECT_TRUE(url_issue);
  o.images_dir = d / "nope";
  EXPECT_THROW(ReadSquidleExport(d / "export.csv", o), OptionError);
  o.images_dir.clear();
  o.utm_zone = "99Q";
  EXPECT_THROW(ReadSquidleExport(d / "export.csv", o), OptionError);
  // Auto-detection opens the export directly, reporting the skipped rows as warnings.
  DatasetOptions od;
  od.images_dir = d / "imgs";
  const Sequence s = OpenDataset(d / "export.csv", od);
  EXPECT_EQ(s.images.size(), 2u);
  EXPECT_EQ(s.warnings.size(), 6u);
}

int RunCli(const std::string& cmd) {
  const int rc = std::system((cmd + " > /dev/null 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(ImportCli, SquidleEndToEnd) {
  const fs::path cli = UNDERLOC_CLI_PATH;
  if (!fs::exists(cli)) GTEST_SKIP() << "underloc binary not built: " << cli;
  const fs::path d = WriteFixture("cli");
  const fs::path out = d / "seq";
  const std::string base = "'" + cli.string() + "' import squidle '" + (d / "export.csv").string() +
                           "' --images '" + (d / "imgs").string() + "' --out '" + out.string() +
                           "' --utm-zone 52R";
  EXPECT_EQ(RunCli(base + " --strict"), 2);  // bad rows are fatal under --strict
  EXPECT_FALSE(fs::exists(out / "rgb.csv"));
  ASSERT_EQ(RunCli(base), 0);
  const Sequence s = ReadVslamLab(out);
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_EQ(s.utm_zone, "52N");
  EXPECT_TRUE(fs::exists(out / "rgb_0" / "img1.jpg"));
  EXPECT_DOUBLE_EQ(*s.images[1].depth_m, 37.2);
  const std::string issues = ReadFileToString(out / "import_issues.csv");
  EXPECT_NE(issues.find("5,negative depth,negative depth -3.5"), std::string::npos) << issues;
  EXPECT_NE(issues.find("9,"), std::string::npos) << issues;
  EXPECT_EQ(RunCli(base), 2);  // refuses a non-empty output folder
  EXPECT_EQ(RunCli(base + " --overwrite --origin 1000,2000"), 0);
  const Sequence s2 = ReadVslamLab(out);
  EXPECT_NEAR(s2.images[1].position->x_m, s.images[1].position->x_m - 1000.0, 1e-6);
  EXPECT_EQ(RunCli(base + " --overwrite --origin 1000"), 2);  // malformed origin
}

// The real export layout (pandas' unnamed index column first, URLs, navigation in radians) of two
// deployments, the later one listed first.
const char* kRealExport =
    ",path_best,timestamp_start,id,pose.alt,pose.data.roll,pose.data.pitch,pose.data.heading,"
    "pose.timestamp,pose.lat,pose.dep,pose.lon\n"
    "7,http://h.example/c18/auv/d2/images/B1.png,2018-10-02 01:00:00.5,11,2.5,0.01,-0.02,3.0,"
    "2018-10-02 01:00:00.5,26.66984,37.0,127.86568\n"
    "8,http://h.example/c18/auv/d2/images/B2.png,2018-10-02 01:00:02,12,2.4,0.01,-0.02,3.1,"
    "2018-10-02 01:00:02,26.66985,37.1,127.86569\n"
    "1,http://h.example/c17/auv/d1/images/A1.png,2017-08-17 03:54:57.629,1,2.219,-0.09,0.02,"
    "1.5036,2017-08-17 03:54:57.629,26.66984,37.03,127.86568\n"
    "2,http://h.example/c17/auv/d1/images/A2.png,2017-08-17 03:54:59.630,2,2.169,-0.10,0.016,"
    ",2017-08-17 03:54:59.630,26.66985,36.92,127.86569\n"
    "3,http://h.example/c17/auv/d1/images/A3.png,2017-08-17 03:55:01,3,2.1,0,0,1.5,"
    "2017-08-17 03:55:01,,36.9,127.86570\n";

TEST(Squidle, RealExportPositionsOnlySplitByDeployment) {
  const fs::path d = Fresh("real");
  WriteFileAtomic(d / "export.csv", kRealExport);
  SquidleOptions o;
  EXPECT_EQ(ReadSquidleExport(d / "export.csv", o).sequence.images.size(), 0u);  // URLs, no images
  o.positions_only = true;
  const SquidleImport imp = ReadSquidleExport(d / "export.csv", o);
  ASSERT_EQ(imp.sequence.images.size(), 4u);
  ASSERT_EQ(imp.issues.size(), 1u);
  EXPECT_EQ(imp.issues[0].row, 6u);
  EXPECT_EQ(imp.issues[0].kind, "missing coordinates");
  EXPECT_TRUE(imp.sequence.positions_only);
  const SequenceImage& a1 = imp.sequence.images[0];  // timestamp order: 2017 first
  EXPECT_EQ(a1.name, "A1.png");
  EXPECT_EQ(a1.source, "http://h.example/c17/auv/d1/images/A1.png");
  EXPECT_DOUBLE_EQ(*a1.heading_rad, 1.5036);
  EXPECT_DOUBLE_EQ(*a1.roll_rad, -0.09);
  EXPECT_DOUBLE_EQ(*a1.pitch_rad, 0.02);
  EXPECT_DOUBLE_EQ(*a1.altitude_m, 2.219);
  EXPECT_FALSE(imp.sequence.images[1].heading_rad);  // empty field: no heading, row kept
  ASSERT_EQ(imp.deployment.size(), 4u);
  EXPECT_EQ(imp.deployment[0], "h.example/c17/auv/d1/images");

  const auto parts = SplitImport(imp, SplitBy::kDeployment);
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_EQ(parts[0].key, "c17_auv_d1");  // shared host prefix and "images" suffix dropped
  EXPECT_EQ(parts[1].key, "c18_auv_d2");
  EXPECT_EQ(parts[0].sequence.images.size(), 2u);
  EXPECT_EQ(parts[1].sequence.images.size(), 2u);
  EXPECT_EQ(parts[1].sequence.images[0].name, "B1.png");
  EXPECT_EQ(parts[0].sequence.utm_zone, imp.sequence.utm_zone);
  const auto years = SplitImport(imp, SplitBy::kYear);
  ASSERT_EQ(years.size(), 2u);
  EXPECT_EQ(years[0].key, "2017");
  EXPECT_EQ(years[1].key, "2018");
  EXPECT_EQ(SplitImport(imp, SplitBy::kNone).size(), 1u);
  EXPECT_EQ(ParseSplitBy("deployment"), SplitBy::kDeployment);
  EXPECT_THROW(ParseSplitBy("month"), OptionError);

  // Written and read back: positions and navigation without images.
  WriteSequenceOptions w;
  WriteSequence(parts[0].sequence, d / "seq17", w);
  EXPECT_FALSE(fs::exists(d / "seq17" / "rgb_0" / "A1.png"));
  const Sequence back = ReadVslamLab(d / "seq17");
  EXPECT_TRUE(back.positions_only);
  ASSERT_EQ(back.images.size(), 2u);
  ASSERT_TRUE(back.images[0].position);
  EXPECT_NEAR(*back.images[0].heading_rad, 1.5036, 1e-12);
}

TEST(Squidle, IssuesAreSummarisedByKind) {
  std::vector<ImportIssue> issues;
  for (std::size_t r = 2; r < 10; ++r) issues.push_back({r, "missing image", "missing image x"});
  issues.push_back({20, "negative depth", "negative depth -1"});
  const auto lines = SummarizeIssues(issues, 3);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0], "8 x missing image (rows 2, 3, 4, ...)");
  EXPECT_EQ(lines[1], "1 x negative depth (row 20)");
}

fs::path DemoOkinawa() { return fs::path(UNDERLOC_SHARED_DATA) / "squidle" / "demo_okinawa.csv"; }

TEST(Squidle, DemoOkinawaExportSplitsIntoItsTwoDeployments) {
  if (!fs::exists(DemoOkinawa())) GTEST_SKIP() << "shared data absent: " << DemoOkinawa();
  SquidleOptions o;
  o.positions_only = true;
  const SquidleImport imp = ReadSquidleExport(DemoOkinawa(), o);
  EXPECT_EQ(imp.rows_read, 880u);
  EXPECT_TRUE(imp.issues.empty()) << imp.issues.front().reason;
  const auto parts = SplitImport(imp, SplitBy::kDeployment);
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_EQ(parts[0].sequence.images.size(), 500u);
  EXPECT_EQ(parts[1].sequence.images.size(), 380u);
  EXPECT_EQ(parts[0].key.rfind("ssk17-01", 0), 0u) << parts[0].key;
  EXPECT_EQ(parts[1].key.rfind("ssk18-01", 0), 0u) << parts[1].key;
  EXPECT_EQ(imp.sequence.utm_zone, "52N");
  for (const auto& im : imp.sequence.images) {
    ASSERT_TRUE(im.heading_rad && im.altitude_m) << im.name;
    EXPECT_LE(std::abs(*im.heading_rad), 2 * 3.1416) << "heading is in radians";
  }
}

// The issue's acceptance run: positions-only import of the authors' demo, then the random
// guesser under the authors' protocol, close to the closed form (about 34 % at 5 m).
TEST(ImportCli, DemoOkinawaPositionsOnlyBenchUnderTheAuthorsProtocol) {
  const fs::path cli = UNDERLOC_CLI_PATH;
  if (!fs::exists(cli)) GTEST_SKIP() << "underloc binary not built: " << cli;
  if (!fs::exists(DemoOkinawa())) GTEST_SKIP() << "shared data absent: " << DemoOkinawa();
  const fs::path d = Fresh("demo_okinawa");
  ASSERT_EQ(RunCli("'" + cli.string() + "' import squidle '" + DemoOkinawa().string() +
                   "' --positions-only --split-by deployment --out '" + (d / "seq").string() + "'"),
            0);
  std::vector<fs::path> seqs;
  for (const auto& e : fs::directory_iterator(d / "seq"))
    if (e.is_directory()) seqs.push_back(e.path());
  std::sort(seqs.begin(), seqs.end());
  ASSERT_EQ(seqs.size(), 2u);
  EXPECT_EQ(ReadVslamLab(seqs[0]).images.size(), 500u);
  EXPECT_EQ(ReadVslamLab(seqs[1]).images.size(), 380u);
  const fs::path out = d / "bench";
  ASSERT_EQ(RunCli("'" + cli.string() + "' bench --db '" + seqs[0].string() + "' --queries '" +
                   seqs[1].string() + "' --radius-m 5 --protocol underloc-code --quiet --out '" +
                   out.string() + "'"),
            0);
  const auto j = ReadJsonFile(out / "results.json");
  EXPECT_EQ(j["protocol"]["name"], "underloc-code");
  EXPECT_EQ(j["protocol"]["distance"], "haversine");
  EXPECT_EQ(j["ground_truth_stats"]["queries_with_positive"], 380);
  ASSERT_EQ(j["methods"].size(), 1u);  // every image method skipped: positions only
  const auto& r = j["methods"][0];
  const double mc = r["recall_at_k_with_positive"]["1"].get<double>();
  const double closed = r["random_guesser"]["closed_form"]["1"].get<double>();
  EXPECT_NEAR(closed, 0.341, 0.01);
  // 380 queries x 10 draws: standard error about 0.8 %; 4 of them is a generous bound.
  EXPECT_NEAR(mc, closed, 0.032);
  EXPECT_EQ(r["random_guesser"]["trials"], 10);
  // The plan before a download: the same closed form, and a cover far smaller than the database.
  const fs::path plan = d / "plan";
  ASSERT_EQ(RunCli("'" + cli.string() + "' plan --db '" + seqs[0].string() + "' --queries '" +
                   seqs[1].string() + "' --radius-m 5 --distance haversine --out '" +
                   plan.string() + "'"),
            0);
  const auto p = ReadJsonFile(plan / "plan.json");
  EXPECT_EQ(p["queries_with_positive"], 380);
  EXPECT_NEAR(p["random_recall_closed_form"]["1"].get<double>(), closed, 1e-12);
  const std::size_t cover = p["cover_size"].get<std::size_t>();
  EXPECT_GE(cover, 1u);
  EXPECT_LT(cover, 50u);
  const std::string dl = ReadFileToString(plan / "download.csv");
  EXPECT_NE(dl.find("http://soi-uos-data.storage.googleapis.com/ssk17-01/"), std::string::npos);
  EXPECT_EQ(static_cast<std::size_t>(std::count(dl.begin(), dl.end(), '\n')), cover + 1);
}

}  // namespace
}  // namespace underloc::datasets
