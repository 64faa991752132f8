#include "underloc/report/bench_report.h"

#include <sys/utsname.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <thread>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/version.h"
#include "underloc/report/html.h"
#include "underloc/report/markdown.h"
#include "underloc/report/plot.h"

namespace underloc::report {
namespace fs = std::filesystem;
using eval::MethodResult;

std::string DescribeMachine() {
  std::string cpu = "unknown CPU";
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("model name", 0) == 0) {
      const auto c = line.find(':');
      if (c != std::string::npos) cpu = line.substr(line.find_first_not_of(" \t", c + 1));
      break;
    }
  }
  std::string os;
  utsname u{};
  if (::uname(&u) == 0) os = std::string(u.sysname) + " " + u.release + " " + u.machine;
  return cpu + " (" + std::to_string(std::thread::hardware_concurrency()) + " hardware threads), " +
         os;
}

namespace {
std::vector<int> UnionKs(const std::vector<MethodResult>& results) {
  std::vector<int> ks;
  for (const auto& r : results) ks.insert(ks.end(), r.ks.begin(), r.ks.end());
  std::sort(ks.begin(), ks.end());
  ks.erase(std::unique(ks.begin(), ks.end()), ks.end());
  return ks;
}
double RecallAt(const MethodResult& r, int k) {
  for (std::size_t i = 0; i < r.ks.size(); ++i) {
    if (r.ks[i] == k) return r.headline_recall()[i];
  }
  return std::nan("");
}
}  // namespace

std::string RecallTableMarkdown(const std::vector<MethodResult>& results) {
  const std::vector<int> ks = UnionKs(results);
  MarkdownTable t;
  t.header = {"Method"};
  for (int k : ks) t.header.push_back("R@" + std::to_string(k) + " (%)");
  bool any_filtered = false;
  double chi = 10.0;
  for (const auto& r : results) {
    if (r.has_filtered_precision) any_filtered = true, chi = r.filtered.chi_px;
  }
  t.header.push_back("AP (%)");
  if (any_filtered) t.header.push_back("Precision, e_r ≤ " + FormatFixed(chi, 0) + " px (%)");
  t.header.push_back("Queries answered");
  for (const auto& r : results) {
    std::vector<std::string> row = {r.name};
    for (int k : ks) {
      std::string c = FormatPercent(RecallAt(r, k));
      if (r.is_random_guesser) {
        for (std::size_t i = 0; i < r.ks.size(); ++i) {
          if (r.ks[i] == k) c += " (closed form " + FormatPercent(r.random.closed_form[i]) + ")";
        }
      }
      row.push_back(c);
    }
    row.push_back(r.pr.empty() ? FormatPercent(std::nan("")) : FormatPercent(r.average_precision));
    if (any_filtered) {
      row.push_back(r.has_filtered_precision ? FormatPercent(r.filtered.precision) + " (" +
                                                   std::to_string(r.filtered.kept_true) + "/" +
                                                   std::to_string(r.filtered.kept) + ")"
                                             : FormatPercent(std::nan("")));
    }
    row.push_back(r.is_random_guesser ? "–"
                                      : std::to_string(r.num_queries_with_prediction) + "/" +
                                            std::to_string(r.num_queries));
    t.rows.push_back(row);
  }
  return t.ToString();
}

std::string TimingTableMarkdown(const std::vector<MethodResult>& results) {
  std::vector<std::string> stages;
  for (const auto& r : results) {
    for (const auto& s : r.timing) {
      if (std::find(stages.begin(), stages.end(), s.stage) == stages.end()) {
        stages.push_back(s.stage);
      }
    }
  }
  MarkdownTable t;
  t.header = {"Method"};
  for (const auto& s : stages) t.header.push_back(s + " (ms/query)");
  t.header.push_back("Total (ms/query)");
  for (const auto& r : results) {
    if (r.is_random_guesser) continue;
    std::vector<std::string> row = {r.name};
    for (const auto& s : stages) {
      double ms = std::nan("");
      for (const auto& st : r.timing) {
        if (st.stage == s) ms = r.num_queries ? st.total_ms / r.num_queries : std::nan("");
      }
      row.push_back(FormatFixed(ms, 1));
    }
    row.push_back(r.timing.empty() ? FormatFixed(std::nan(""))
                                   : FormatFixed(r.total_ms_per_query, 1));
    t.rows.push_back(row);
  }
  return t.ToString();
}

void WriteBenchReport(const fs::path& dir, const BenchReportInput& in) {
  if (!in.ground_truth) throw Error("bench report: no ground truth");
  const eval::GroundTruth& gt = *in.ground_truth;
  if (in.db_positions.size() != gt.num_db() || in.query_positions.size() != gt.num_queries()) {
    throw Error("bench report: " + std::to_string(in.db_positions.size()) + " database and " +
                std::to_string(in.query_positions.size()) +
                " query positions for a ground truth of " + std::to_string(gt.num_db()) + " × " +
                std::to_string(gt.num_queries()));
  }
  fs::create_directories(dir);
  nlohmann::json extra = in.extra.is_object() ? in.extra : nlohmann::json::object();
  if (!extra.contains("title")) extra["title"] = in.title;
  if (!extra.contains("hardware")) extra["hardware"] = in.hardware;
  if (!extra.contains("machine")) extra["machine"] = DescribeMachine();
  if (!extra.contains("underloc_version")) extra["underloc_version"] = Version();
  if (!extra.contains("git_revision")) extra["git_revision"] = GitRevision();
  eval::WriteResultFiles(dir, gt, in.results, extra);

  // Plots.
  std::vector<Curve> recall, pr;
  for (const auto& r : in.results) {
    Curve c{r.name, {}, r.headline_recall()};
    for (int k : r.ks) c.x.push_back(k);
    recall.push_back(c);
    if (!r.pr.empty()) {
      Curve p{r.name + " (AP " + FormatPercent(r.average_precision) + "%)", {}, {}};
      for (const auto& pt : r.pr) p.x.push_back(pt.recall), p.y.push_back(pt.precision);
      pr.push_back(p);
    }
  }
  WriteRecallAtKPlot(dir / "recall_at_k", recall, "Recall@K — " + in.title);
  WritePrPlot(dir / "pr_curves", pr, "Best single match — " + in.title);

  const MethodResult* map = nullptr;
  for (const auto& r : in.results) {
    if (!in.map_method.empty() ? r.name == in.map_method
                               : (!r.is_random_guesser && r.num_queries_with_prediction > 0)) {
      map = &r;
    }
  }
  if (!in.map_method.empty() && !map) {
    throw Error("bench report: map_method '" + in.map_method + "' is not among the results");
  }
  std::size_t n_true = 0, n_false = 0;
  if (map) {
    std::vector<MapPoint> db, q;
    for (const auto& p : in.db_positions) db.push_back({p.x_m, p.y_m});
    for (const auto& p : in.query_positions) q.push_back({p.x_m, p.y_m});
    std::vector<MapMatch> matches;
    for (std::size_t i = 0; i < map->best.size(); ++i) {
      matches.push_back({i, map->best[i].db_index, map->best[i].is_true});
      if (map->best[i].db_index >= 0) (map->best[i].is_true ? n_true : n_false) += 1;
    }
    WriteTrajectoryMap(dir / "trajectory_map", db, q, matches, map->name + " — " + in.title);
  }

  // report.md
  std::string md =
      "# " + (in.title.empty() ? std::string("UnderLoc benchmark") : in.title) + "\n\n";
  md += "Generated by underloc " + Version() + " (git " + GitRevision() + ").\n\n";
  md += "| | |\n| :--- | ---: |\n";
  md += "| Database images | " + std::to_string(gt.num_db()) + " |\n";
  md += "| Query images | " + std::to_string(gt.num_queries()) + " |\n";
  if (in.ground_truth_label.empty()) {
    md += "| Localisation radius | " + FormatFixed(gt.radius_m(), 2) + " m |\n";
  } else {
    md += "| Ground truth | " + in.ground_truth_label + " |\n";
  }
  md += "| Queries with ≥ 1 positive | " + std::to_string(gt.NumQueriesWithPositive()) + " (" +
        FormatPercent(gt.num_queries()
                          ? static_cast<double>(gt.NumQueriesWithPositive()) / gt.num_queries()
                          : std::nan("")) +
        "%) |\n";
  md += "| Positive pairs | " + std::to_string(gt.NumPositivePairs()) + " |\n\n";
  md += "## Recall@K (paper Table II layout)\n\n";
  const bool all_queries = in.results.empty() || in.results[0].recall_denominator == "all";
  md += std::string(
            "A query counts as found at K when one of its first K candidates is a positive. ") +
        (all_queries ? "Queries without any positive stay in the denominator, so R@K cannot exceed "
                       "the share of queries with a positive above. "
                     : "Recall is over the queries that have a positive. ") +
        "AP: area under the PR curve of the best single match (docs/benchmark.md).\n\n";
  md += RecallTableMarkdown(in.results) + "\n";
  if (!in.results_alt.empty()) {
    md += "### The same methods under " + in.alt_label + "\n\n";
    md += RecallTableMarkdown(in.results_alt) + "\n";
  }
  for (const auto& r : in.results) {
    if (!r.is_random_guesser) continue;
    md += "Random guesser: Monte Carlo with " + std::to_string(r.random.trials) +
          " draws per query (seed " + std::to_string(r.random.seed) +
          "); closed form 1 − C(|D|−P, K)/C(|D|, K) averaged over queries. |MC − closed form| in "
          "standard errors:";
    for (std::size_t i = 0; i < r.ks.size(); ++i) {
      const double se = r.random.standard_error[i];
      const double z =
          se > 0 ? std::abs(r.random.monte_carlo[i] - r.random.closed_form[i]) / se : 0.0;
      md += " K=" + std::to_string(r.ks[i]) + ": " + FormatFixed(z, 2) + ";";
    }
    md += "\n\n";
  }
  md += "![Recall@K](recall_at_k.png)\n\n";
  md += "## Precision–recall of the best single match\n\n";
  md +=
      "Each query's first candidate is accepted when its confidence is at least the threshold; "
      "precision = true / accepted, recall = true / queries with a positive.\n\n";
  md += "![PR curves](pr_curves.png)\n\n";
  if (map) {
    md += "## Trajectory map\n\n";
    md += "Best match per query of **" + map->name + "**: " + std::to_string(n_true) +
          " true (green), " + std::to_string(n_false) + " false (red), " +
          std::to_string(map->num_queries - n_true - n_false) + " unanswered.\n\n";
    md += "![Trajectory map](trajectory_map.png)\n\n";
  }
  // Skipped methods, fallbacks and other notes of the run (results.json "notes").
  if (in.extra.contains("notes") && in.extra["notes"].is_array() && !in.extra["notes"].empty()) {
    md += "## Notes\n\n";
    for (const auto& n : in.extra["notes"])
      if (n.is_string()) md += "- " + n.get<std::string>() + "\n";
    md += "\n";
  }
  md += "## Time per query (paper Table III layout)\n\n";
  md += TimingTableMarkdown(in.results) + "\n";
  if (!in.hardware.empty()) md += "Hardware: " + in.hardware + ".\n\n";
  md +=
      "## Files\n\n"
      "`results.json` (every number and the configuration), `recall.csv`, `timing.csv`, "
      "`pr_<method>.csv`, `best_<method>.csv`, plots as PNG and SVG.\n";
  WriteFileAtomic(dir / "report.md", md);
  // The same as one self-contained page (plots embedded), for a browser.
  HtmlReport html(in.title);
  html.Markdown(md.substr(md.find('\n') + 1), dir);  // the title is the page's own heading
  html.Write(dir / "report.html");
}

}  // namespace underloc::report
