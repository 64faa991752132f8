#include "underloc/workflows/demo.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "underloc/change/accuracy.h"
#include "underloc/change/change_map.h"
#include "underloc/change/compare.h"
#include "underloc/change/mask_source.h"
#include "underloc/change/regions.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/geometry/homography.h"
#include "underloc/report/html.h"
#include "underloc/report/markdown.h"
#include "underloc/simulate/simulator.h"
#include "underloc/simulate/truth.h"
#include "underloc/workflows/bench.h"
#include "underloc/workflows/track_eval.h"

namespace underloc::workflows {
namespace fs = std::filesystem;

void DemoOptions::Check() const {
  if (!(size_m >= 2 && size_m <= 100)) throw OptionError("demo.size_m must be in [2, 100]");
  if (images_per_visit < 4 || images_per_visit > 5000)
    throw OptionError("demo.images_per_visit must be in [4, 5000]");
  if (!(radius_m > 0)) throw OptionError("demo.radius_m must be > 0");
  if (threads < 1) throw OptionError("demo.threads must be >= 1");
  if (change_pairs < 0 || pairs_to_draw < 0) throw OptionError("demo: pair counts must be >= 0");
  if (!lens_distortion.empty() && lens_distortion.size() != 5)
    throw OptionError("demo.lens_distortion needs 5 values (k1 k2 p1 p2 k3), got " +
                      std::to_string(lens_distortion.size()));
}

namespace {
double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  const double f = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}
nlohmann::json Num(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}
}  // namespace

nlohmann::json RunDemo(const DemoOptions& opt) {
  opt.Check();
  Stopwatch total;
  const fs::path survey = opt.out / "survey";
  // Every demo run starts from a new simulation: nothing of an earlier run's survey or index
  // (made with other options) is reused.
  fs::remove_all(survey);
  fs::remove_all(opt.out / "report");
  fs::remove_all(opt.out / "pairs");
  // 1. Simulate.
  auto so = simulate::PresetOptions(opt.preset);
  so.seed = opt.seed;
  so.site.size_m = opt.size_m;
  so.site.images_per_visit = opt.images_per_visit;
  if (!opt.lens_distortion.empty()) {
    so.camera.k1 = opt.lens_distortion[0];
    so.camera.k2 = opt.lens_distortion[1];
    so.camera.p1 = opt.lens_distortion[2];
    so.camera.p2 = opt.lens_distortion[3];
    so.camera.k3 = opt.lens_distortion[4];
  }
  so.site.visits = 2;
  Stopwatch sw;
  simulate::Simulate(so, survey, opt.quiet);
  const double sim_ms = sw.ElapsedMs();
  const auto truth = simulate::LoadSurveyTruth(survey);

  // 2. Index visit 1, query visit 2, the benchmark protocol (report/).
  const auto db = datasets::OpenDataset(survey / "visit_1");
  const auto q = datasets::OpenDataset(survey / "visit_2");
  BenchOptions bo;
  bo.radius_m = opt.radius_m;
  bo.ks = {1, 5, 10};
  bo.methods = {"global", "rerank", "rerank_gate", "random"};
  bo.index.threads = opt.threads;
  bo.index.global = opt.global;
  bo.index.preprocess = opt.preprocess;
  bo.index.pca = opt.pca;
  bo.query.threads = opt.threads;
  bo.quiet = opt.quiet;
  sw.Reset();
  char title[160];
  std::snprintf(title, sizeof title, "Demo (%s preset): visit 1 DB vs visit 2, radius %g m",
                opt.preset.c_str(), opt.radius_m);
  const auto bench = RunBench(db, q, opt.out / "report", bo, title);
  const double bench_ms = sw.ElapsedMs();

  // 3. Registration accuracy of accepted best matches against the exact homographies.
  std::vector<double> corner_err;
  int accepted = 0, accepted_true = 0, over10 = 0, answered = 0;
  struct Pair {
    std::size_t qi;
    int best;
  };
  std::vector<Pair> accepted_pairs;
  for (std::size_t i = 0; i < bench.query_run.results.size(); ++i) {
    const auto& r = bench.query_run.results[i];
    if (!r.ok || r.best < 0) continue;
    ++answered;
    if (!r.accepted()) continue;
    ++accepted;
    const auto& b = r.candidates[r.best];
    accepted_true += bench.ground_truth.IsPositive(i, b.db);
    const auto& qim = q.images[bench.query_image[i]];
    const auto& dim = db.images[bench.db_image[b.db]];
    const cv::Matx33d Ht = simulate::TrueHomography(truth, qim.path.string(), dim.path.string());
    const double e =
        MeanCornerError(b.registration.H, Ht, truth.image_size.width, truth.image_size.height);
    corner_err.push_back(e);
    over10 += e > 10;
    accepted_pairs.push_back({i, r.best});
  }

  // 4. Change on accepted pairs: classical masks, the paper's IoU and detection vs true change.
  sw.Reset();
  change::MaskSourceOptions mo;
  mo.name = "classical";
  auto masks = change::MaskSource::Create(mo);
  change::ChangeOptions co;
  co.scale_m_per_px = 0;  // image GSD varies with altitude; areas in pixels only
  std::ostringstream csv;
  csv << change::ChangeCsvHeader();
  std::vector<double> ious;
  std::map<std::string, change::DetectionScores> pooled;
  TrackingVsTruth tracking;  // pooled over the pairs
  std::vector<report::HtmlPair> html_pairs;
  const int n_change = std::min<int>(opt.change_pairs, static_cast<int>(accepted_pairs.size()));
  Progress progress("demo: change", n_change, opt.quiet);
  for (int p = 0; p < n_change; ++p) {
    const auto& r = bench.query_run.results[accepted_pairs[p].qi];
    const auto& b = r.candidates[accepted_pairs[p].best];
    const auto& qim = q.images[bench.query_image[accepted_pairs[p].qi]];
    const auto& dim = db.images[bench.db_image[b.db]];
    const cv::Mat qb = LoadImageBgr(qim.path), dbb = LoadImageBgr(dim.path);
    change::MaskPair mp{masks->Masks(qb, qim.path), masks->Masks(dbb, dim.path)};
    const auto cr = change::CompareRegisteredPair(qb, dbb, b.registration.H, mp, co);
    ious.push_back(cr.iou.iou);
    csv << change::ChangeCsvRow(qim.name, dim.name, cr);
    const cv::Mat true_change = simulate::TrueChangeMaskInImage(truth, dim.path.string(), 2);
    for (const auto& ms : change::ScoreChangeMethods(cr, true_change))
      pooled[ms.method].Add(ms.scores);
    const TrackingVsTruth t = ScoreTrackingVsSimulator(
        truth, dim.path.string(), 1, {{qim.path.string(), 2}}, {cr}, change::TrackOptions{});
    tracking.segmentation.Add(t.segmentation);
    tracking.true_labels.Add(t.true_labels);
    tracking.true_classes.Add(t.true_classes);
    if (p < opt.pairs_to_draw) {
      std::vector<change::KeypointPair> none;
      const fs::path pdir = opt.out / "pairs" / ("pair_" + std::to_string(p));
      change::WriteChangeArtefacts(pdir, dbb, cr, co, none);
      // Region tracking of the classical masks (TagLab's labels) for the drawn pairs.
      const change::TrackResult tr = change::TrackRegisteredVisits({cr}, change::TrackOptions{});
      WriteFileAtomic(pdir / "regions.csv", change::RegionsCsv(tr, cr.classes, {"db", "query"}));
      WriteFileAtomic(pdir / "transitions.csv",
                      change::TransitionsCsv(tr, cr.classes, {"db", "query"}));
      report::HtmlPair hp =
          change::HtmlPairOf("visit 2 " + qim.name + " -> visit 1 " + dim.name, qb, dbb, cr, &tr);
      change::WritePngAtomic(pdir / "region_labels.png", hp.region_labels);
      char reg[160];
      std::snprintf(reg, sizeof reg,
                    "%d inliers of %d matches, %.2f px (corner error vs truth %.2f px)",
                    b.registration.num_inliers, b.registration.num_matches,
                    b.registration.error.bidirectional_px, corner_err[p]);
      hp.facts.insert(hp.facts.begin(), {"registration", reg});
      html_pairs.push_back(std::move(hp));
    }
    progress.Tick();
  }
  progress.Finish();
  WriteFileAtomic(opt.out / "change.csv", csv.str());
  const double change_ms = sw.ElapsedMs();

  auto recall = [&](const std::string& method, int k_index) -> double {
    for (const auto& m : bench.results)
      if (m.name == method) return m.recall_at_k[k_index];
    return std::nan("");
  };
  nlohmann::json change_j = nlohmann::json::object();
  for (const auto& [name, s] : pooled)
    change_j[name] = {
        {"precision", s.precision}, {"recall", s.recall}, {"f1", s.f1}, {"iou", s.iou}};
  const std::size_t nq = bench.ground_truth.num_queries();
  // The preprocessing the index resolved (navigation-normalised views: mode and altitude).
  const nlohmann::json pre = ReadJsonFile(opt.out / "report" / "index" / "index.json")
                                 .at("producer")
                                 .at("options")
                                 .at("preprocess");
  const nlohmann::json views = {{"normalize", pre.at("normalize")},
                                {"normalize_altitude_m", pre.at("normalize_altitude_m")},
                                {"upright", pre.at("normalize_upright")}};
  nlohmann::json summary = {
      {"preset", opt.preset},
      {"seed", opt.seed},
      {"site_m", opt.size_m},
      {"images_per_visit", opt.images_per_visit},
      {"radius_m", opt.radius_m},
      {"queries", nq},
      {"queries_with_positive", bench.ground_truth.NumQueriesWithPositive()},
      {"views", views},
      {"recall_global",
       {{"R@1", recall("global", 0)}, {"R@5", recall("global", 1)}, {"R@10", recall("global", 2)}}},
      {"recall_rerank",
       {{"R@1", recall("rerank", 0)}, {"R@5", recall("rerank", 1)}, {"R@10", recall("rerank", 2)}}},
      {"accepted", accepted},
      {"accepted_fraction", nq ? static_cast<double>(accepted) / nq : 0.0},
      {"accepted_true", accepted_true},
      {"corner_error_px",
       {{"median", Num(Quantile(corner_err, 0.5))},
        {"p90", Num(Quantile(corner_err, 0.9))},
        {"max", Num(corner_err.empty() ? std::nan("")
                                       : *std::max_element(corner_err.begin(), corner_err.end()))},
        {"over_10px", over10}}},
      {"mask_iou_classical_median", Num(Quantile(ious, 0.5))},
      {"change_detection_vs_truth", change_j},
      {"change_pairs", n_change},
      {"region_tracking_vs_truth", tracking.ToJson()},
      {"timing_s",
       {{"simulate", sim_ms / 1000},
        {"index_query_evaluate", bench_ms / 1000},
        {"change", change_ms / 1000},
        {"total", total.ElapsedMs() / 1000}}}};
  WriteJsonAtomic(opt.out / "summary.json", summary);

  std::ostringstream md;
  char buf[256];
  md << "# UnderLoc demo summary\n\n| measure | value |\n| :--- | ---: |\n";
  auto row = [&](const std::string& k, const std::string& v) {
    md << "| " << k << " | " << v << " |\n";
  };
  std::snprintf(buf, sizeof buf, "%zu (%zu with a positive within %.1f m)", nq,
                bench.ground_truth.NumQueriesWithPositive(), opt.radius_m);
  row("queries", buf);
  std::snprintf(buf, sizeof buf, "%.1f / %.1f / %.1f %%", 100 * recall("global", 0),
                100 * recall("global", 1), 100 * recall("global", 2));
  row("R@1/5/10, global VLAD only", buf);
  std::snprintf(buf, sizeof buf, "%.1f / %.1f / %.1f %%", 100 * recall("rerank", 0),
                100 * recall("rerank", 1), 100 * recall("rerank", 2));
  row("R@1/5/10, global + rerank", buf);
  if (views["normalize"] == "nav") {
    const double alt = views["normalize_altitude_m"].get<double>();
    std::string v = views["upright"].get<bool>() ? "north-up, upright RootSIFT" : "north-up";
    if (alt > 0) {
      std::snprintf(buf, sizeof buf, ", rescaled to %.3g m altitude", alt);
      v += buf;
    }
    row("navigation-normalised views", v);
  }
  std::snprintf(buf, sizeof buf, "%d / %zu (%d true)", accepted, nq, accepted_true);
  row("accepted registrations", buf);
  std::snprintf(buf, sizeof buf, "%.2f / %.2f px (%d > 10 px)", Quantile(corner_err, 0.5),
                Quantile(corner_err, 0.9), over10);
  row("corner error of accepted vs truth, median / p90", buf);
  std::snprintf(buf, sizeof buf, "%.3f (classical masks, %d pairs)", Quantile(ious, 0.5), n_change);
  row("paper's mask IoU, median", buf);
  for (const auto& [name, s] : pooled) {
    std::snprintf(buf, sizeof buf, "P %.2f R %.2f F1 %.2f", s.precision, s.recall, s.f1);
    row("change detection vs truth: " + name, buf);
  }
  for (const auto& [what, sc] : {std::pair<const char*, const change::TrackingScores*>{
                                     "classical masks", &tracking.segmentation},
                                 {"true structure maps", &tracking.true_labels},
                                 {"true class maps", &tracking.true_classes}}) {
    std::string cells;
    for (const auto& [label, ls] : sc->labels) {
      if (ls.truth == 0 && ls.predicted == 0) continue;
      char cell[96];
      const std::string p = ls.predicted ? report::FormatFixed(ls.precision, 2) : "-";
      const std::string r = ls.truth ? report::FormatFixed(ls.recall, 2) : "-";
      std::snprintf(cell, sizeof cell, "%s%s P %s R %s (%lld)", cells.empty() ? "" : "; ",
                    change::RegionLabelName(label).c_str(), p.c_str(), r.c_str(),
                    static_cast<long long>(ls.truth));
      cells += cell;
    }
    row(std::string("region labels vs known objects, ") + what, cells.empty() ? "none" : cells);
  }
  std::snprintf(buf, sizeof buf, "%.0f s (simulate %.0f, index+query+evaluate %.0f, change %.0f)",
                total.ElapsedMs() / 1000, sim_ms / 1000, bench_ms / 1000, change_ms / 1000);
  row("time", buf);
  md << "\nFiles: `report.html` (everything below in one page, for a browser), "
        "`report/report.md` (Recall@K, PR, trajectory map), `report/query/matches.csv`, "
        "`change.csv`, `pairs/pair_*/` (change maps, warped-query overlays, region labels), "
        "`survey/` (the simulated VSLAM-LAB sequences and truth).\n";
  WriteFileAtomic(opt.out / "summary.md", md.str());
  {
    // One self-contained page: the summary, the benchmark report and the drawn pairs.
    report::HtmlReport html("UnderLoc demo (" + opt.preset + " preset, seed " +
                            std::to_string(opt.seed) + ")");
    const std::string m = md.str();
    html.Markdown(m.substr(m.find('\n') + 1), opt.out);
    const std::string bench_md = ReadFileToString(opt.out / "report" / "report.md");
    html.Heading("Benchmark", 1);
    html.Markdown(bench_md.substr(bench_md.find('\n') + 1), opt.out / "report");
    html.Heading("Registered pairs", 1);
    for (const auto& hp : html_pairs) html.Pair(hp);
    html.Write(opt.out / "report.html");
  }
  summary["markdown"] = md.str();
  return summary;
}

}  // namespace underloc::workflows
