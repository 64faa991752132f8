#include "underloc/workflows/bench.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include "underloc/core/error.h"
#include "underloc/core/progress.h"
#include "underloc/core/thread_scope.h"
#include "underloc/core/version.h"
#include "underloc/report/bench_report.h"

namespace underloc::workflows {
namespace fs = std::filesystem;

void BenchOptions::Check() const {
  if (!(radius_m > 0) || !std::isfinite(radius_m)) throw OptionError("bench.radius_m must be > 0");
  if (ks.empty()) throw OptionError("bench.ks must not be empty");
  for (int k : ks)
    if (k < 1) throw OptionError("bench.ks: every K must be >= 1");
  static const std::vector<std::string> known = {"global", "rerank", "rerank_gate", "bruteforce",
                                                 "random"};
  const auto types = GlobalDescriptorTypes();
  for (const auto& m : methods) {
    const auto colon = m.find(':');
    const std::string base = m.substr(0, colon);
    if (std::find(known.begin(), known.end(), base) == known.end())
      throw OptionError("bench.methods: unknown method '" + m +
                        "' (known: global, rerank, rerank_gate, bruteforce, random; the first "
                        "three also as METHOD:GLOBAL, e.g. global:vlad)");
    if (colon == std::string::npos) continue;
    const std::string g = m.substr(colon + 1);
    if (base != "global" && base != "rerank" && base != "rerank_gate")
      throw OptionError("bench.methods: '" + m + "': only global, rerank and rerank_gate take a " +
                        "global descriptor");
    if (std::find(types.begin(), types.end(), g) == types.end()) {
      std::string list;
      for (const auto& t : types) list += (list.empty() ? "" : ", ") + t;
      throw OptionError("bench.methods: '" + m + "': unknown global descriptor '" + g +
                        "' (known: " + list + ")");
    }
  }
  if (max_pairs < 0) throw OptionError("bench.max_pairs must be >= 0");
  if (trials < 1) throw OptionError("bench.trials must be >= 1");
  index.Check();
  query.Check();
}

namespace {

bool Has(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

// Images with a position, as pipeline items, plus their index in the sequence.
std::vector<ImageItem> Items(const datasets::Sequence& seq, std::vector<std::size_t>* src) {
  std::vector<ImageItem> items;
  for (std::size_t i = 0; i < seq.images.size(); ++i) {
    if (!seq.images[i].position) continue;
    items.push_back({seq.images[i].name, seq.images[i].path});
    src->push_back(i);
  }
  return items;
}

eval::Point2 Xy(const datasets::SequenceImage& im) { return {im.position->x_m, im.position->y_m}; }

// The ranked lists of the hierarchical method: the winner first, then the other matched
// candidates by inliers (ties: better global rank), then the unmatched ones in global order.
eval::MethodRun RerankRun(const QueryRun& run, const std::string& name) {
  eval::MethodRun m;
  m.name = name;
  double t_global = 0, t_match = 0, t_final = 0;
  for (const auto& r : run.results) {
    std::vector<eval::Candidate> list;
    double err = std::numeric_limits<double>::quiet_NaN();
    if (r.ok && r.best >= 0) {
      const auto& b = r.candidates[r.best];
      list.push_back({b.db, static_cast<double>(b.registration.num_inliers)});
      if (b.registration.has_homography && b.registration.error.count > 0)
        err = b.registration.error.bidirectional_px;
      std::vector<const CandidateResult*> rest;
      for (std::size_t c = 0; c < r.candidates.size(); ++c)
        if (static_cast<int>(c) != r.best && r.candidates[c].verified)
          rest.push_back(&r.candidates[c]);
      std::stable_sort(rest.begin(), rest.end(), [](const auto* a, const auto* b) {
        return a->registration.num_inliers > b->registration.num_inliers;
      });
      for (const auto* c : rest)
        list.push_back({c->db, static_cast<double>(c->registration.num_inliers)});
      for (const auto& c : r.candidates)
        if (!c.verified) list.push_back({c.db, -1.0});
    }
    m.ranked.push_back(std::move(list));
    m.best_reprojection_error_px.push_back(err);
    t_global += r.times.load_ms + r.times.extract_ms + r.times.global_ms + r.times.retrieve_ms;
    t_match += r.times.match_ms;
    t_final += r.times.verify_ms;
  }
  m.timing = {{"global", t_global}, {"rerank_match", t_match}, {"final_registration", t_final}};
  return m;
}

eval::MethodRun GlobalRun(const QueryRun& run, const std::string& name) {
  eval::MethodRun m;
  m.name = name;
  double t = 0;
  for (const auto& r : run.results) {
    std::vector<eval::Candidate> list;
    if (r.ok)
      for (const auto& c : r.candidates) list.push_back({c.db, c.global_score});
    m.ranked.push_back(std::move(list));
    t += r.times.load_ms + r.times.extract_ms + r.times.global_ms + r.times.retrieve_ms;
  }
  m.timing = {{"global", t}};
  return m;
}

// Hard links (copies where links fail) of the feature files of index `from` into `to`, so an index
// of another global descriptor over the same images reuses them (BuildIndex checks their tags).
void LinkFeatureFiles(const fs::path& from, const fs::path& to) {
  fs::create_directories(to / "features");
  for (const auto& e : fs::directory_iterator(from / "features")) {
    const fs::path dst = to / "features" / e.path().filename();
    if (e.path().extension() != ".ulf" || fs::exists(dst)) continue;
    std::error_code ec;
    fs::create_hard_link(e.path(), dst, ec);
    if (ec) fs::copy_file(e.path(), dst);
  }
}

// Every query against every database image (the slow baseline), ranked by inliers.
eval::MethodRun BruteForceRun(const Index& index, const std::vector<ImageItem>& queries,
                              const QueryOptions& qopt, bool quiet) {
  eval::MethodRun m;
  m.name = "bruteforce";
  m.ranked.resize(queries.size());
  m.best_reprojection_error_px.assign(queries.size(), std::numeric_limits<double>::quiet_NaN());
  const auto matcher = CreateMatcher(qopt.matcher);
  RegistrationOptions reg = qopt.registration;
  reg.homography.restarts = 1;
  double t_extract = 0, t_match = 0;
  Progress progress("bench: brute force pairs", queries.size() * index.size(), quiet);
  auto extractor = CreateFeatureExtractor(index.options().features);
  const PreprocessOptions preprocess = index.QueryPreprocess(qopt.calibration);
  const ThreadScope threads(1, 1);  // SIFT and OpenBLAS single-threaded: parallel over pairs
  for (std::size_t q = 0; q < queries.size(); ++q) {
    Stopwatch sw;
    LocalFeatures qf;
    try {
      qf = extractor->Extract(Preprocess(LoadImageBgr(queries[q].path), preprocess));
    } catch (const std::exception&) {
      progress.Tick(index.size());
      continue;  // reported by the hierarchical run already
    }
    SortByScore(&qf);
    const LocalFeatures qc = Strongest(qf, qopt.rerank_keypoints);
    t_extract += sw.ElapsedMs();
    sw.Reset();
    std::vector<RegistrationResult> regs(index.size());
#pragma omp parallel for num_threads(qopt.threads) schedule(dynamic, 4)
    for (int d = 0; d < index.size(); ++d)
      regs[d] =
          RegisterFeatures(qc, Strongest(*index.Features(d), qopt.rerank_keypoints), *matcher, reg);
    t_match += sw.ElapsedMs();
    progress.Tick(index.size());
    std::vector<int> order(index.size());
    for (int d = 0; d < index.size(); ++d) order[d] = d;
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return regs[a].num_inliers > regs[b].num_inliers; });
    for (int d : order) m.ranked[q].push_back({d, static_cast<double>(regs[d].num_inliers)});
    const auto& best = regs[order[0]];
    if (best.has_homography && best.error.count > 0)
      m.best_reprojection_error_px[q] = best.error.bidirectional_px;
  }
  progress.Finish();
  m.timing = {{"extract", t_extract}, {"match_all_pairs", t_match}};
  return m;
}

}  // namespace

BenchOutcome RunBench(const datasets::Sequence& db, const datasets::Sequence& queries,
                      const fs::path& out, const BenchOptions& opt, const std::string& title) {
  opt.Check();
  BenchOutcome o;
  std::vector<std::size_t> db_src, q_src;
  const auto db_items = Items(db, &db_src);
  const auto q_items = Items(queries, &q_src);
  if (db_items.empty())
    throw Error("bench: no database image has a position (" + db.root.string() + ")");
  if (q_items.empty())
    throw Error("bench: no query image has a position (" + queries.root.string() + ")");

  IndexOptions io = opt.index;
  io.quiet = opt.quiet;
  if (db.calibration && db.calibration->HasDistortion()) io.preprocess.calibration = db.calibration;
  const auto isum = BuildIndex(db_items, out / "index", io);
  const Index index = Index::Open(out / "index");
  std::map<std::string, std::size_t> by_key;
  for (std::size_t i = 0; i < db_items.size(); ++i) by_key[db_items[i].key] = db_src[i];
  std::vector<eval::Point2> db_xy, q_xy;
  for (int i = 0; i < index.size(); ++i) {
    o.db_image.push_back(by_key.at(index.key(i)));
    db_xy.push_back(Xy(db.images[o.db_image.back()]));
  }
  for (std::size_t i = 0; i < q_items.size(); ++i) {
    o.query_image.push_back(q_src[i]);
    q_xy.push_back(Xy(queries.images[q_src[i]]));
  }
  o.ground_truth = eval::GroundTruth::Build(db_xy, q_xy, opt.radius_m);

  QueryOptions qo = opt.query;
  qo.quiet = opt.quiet;
  qo.retrieve_k = std::max(qo.top_k, *std::max_element(opt.ks.begin(), opt.ks.end()));
  if (queries.calibration && queries.calibration->HasDistortion())
    qo.calibration = queries.calibration;  // queries undistorted with their own camera's
  o.query_run = RunQueries(index, q_items, qo);
  WriteQueryOutputs(index, o.query_run, qo, out / "query");

  eval::EvalOptions eo;
  eo.ks = opt.ks;
  eo.chi_px = qo.registration.max_reprojection_error_px;
  // The hierarchical methods of one global descriptor's run, in the order of opt.methods.
  auto evaluate_run = [&](const QueryRun& run, const std::string& suffix) {
    for (const auto& m : opt.methods) {
      const auto colon = m.find(':');
      const std::string base = m.substr(0, colon);
      const std::string g = colon == std::string::npos ? "" : m.substr(colon);
      if (g != suffix) continue;
      if (base == "global")
        o.results.push_back(eval::EvaluateMethod(o.ground_truth, GlobalRun(run, m), eo));
      if (base == "rerank")
        o.results.push_back(eval::EvaluateMethod(o.ground_truth, RerankRun(run, m), eo));
      if (base == "rerank_gate")
        o.results.push_back(eval::EvaluateMethod(
            o.ground_truth,
            eval::GateByReprojectionError(RerankRun(run, "rerank" + g), eo.chi_px, "_gate"), eo));
    }
  };
  evaluate_run(o.query_run, "");
  // Methods of other global descriptors ("global:NAME"): one index and query run each.
  std::vector<std::string> other_globals;
  for (const auto& m : opt.methods) {
    const auto colon = m.find(':');
    if (colon == std::string::npos) continue;
    const std::string g = m.substr(colon + 1);
    if (std::find(other_globals.begin(), other_globals.end(), g) == other_globals.end())
      other_globals.push_back(g);
  }
  for (const auto& g : other_globals) {
    if (g == io.global.type) {
      evaluate_run(o.query_run, ":" + g);  // the primary descriptor under its own name
      continue;
    }
    IndexOptions gio = io;
    gio.global.type = g;
    const bool learned_primary = io.global.type != "vlad";
    if (learned_primary) gio.global.model.model_path.clear();  // the primary's own file
    const fs::path gdir = out / ("index-" + g);
    LinkFeatureFiles(out / "index", gdir);
    gio.quiet = true;
    BuildIndex(db_items, gdir, gio);
    const Index gindex = Index::Open(gdir);
    for (int i = 0; i < gindex.size(); ++i)
      if (i >= index.size() || gindex.key(i) != index.key(i))
        throw Error("bench: index of global descriptor " + g + " holds other images than " +
                    (out / "index").string());
    const auto grun = RunQueries(gindex, q_items, qo);
    WriteQueryOutputs(gindex, grun, qo, out / ("query-" + g));
    evaluate_run(grun, ":" + g);
  }
  if (Has(opt.methods, "bruteforce")) {
    const long long pairs = static_cast<long long>(q_items.size()) * index.size();
    if (pairs <= opt.max_pairs) {
      o.results.push_back(
          eval::EvaluateMethod(o.ground_truth, BruteForceRun(index, q_items, qo, opt.quiet), eo));
    } else {
      o.notes.push_back("bruteforce skipped: " + std::to_string(pairs) + " pairs > --max-pairs " +
                        std::to_string(opt.max_pairs));
    }
  }
  if (Has(opt.methods, "random")) {
    eval::RandomGuesserOptions ro;
    ro.trials = opt.trials;
    ro.seed = opt.seed;
    o.results.push_back(eval::EvaluateRandomGuesser(o.ground_truth, eo, ro));
  }

  // Speed-up of the hierarchical method over brute force, measured in this run.
  const eval::MethodResult *hier = nullptr, *brute = nullptr;
  for (const auto& r : o.results) {
    if (r.name == "rerank") hier = &r;
    if (r.name == "bruteforce") brute = &r;
  }
  nlohmann::json speedup = nullptr;
  if (hier && brute && hier->total_ms_per_query > 0) {
    speedup = brute->total_ms_per_query / hier->total_ms_per_query;
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "hierarchical (rerank) %.1f ms/query vs brute force %.1f ms/query: %.1fx faster",
                  hier->total_ms_per_query, brute->total_ms_per_query, speedup.get<double>());
    o.notes.push_back(buf);
  }
  int failed_queries = 0;
  for (const auto& r : o.query_run.results) failed_queries += !r.ok;
  nlohmann::json extra = {{"underloc_version", Version()},
                          {"git_revision", GitRevision()},
                          {"seed", opt.seed},
                          {"radius_m", opt.radius_m},
                          {"datasets",
                           {{"db",
                             {{"name", db.name},
                              {"root", db.root.string()},
                              {"format", db.format},
                              {"images", db.images.size()},
                              {"with_position", db_items.size()},
                              {"indexed", index.size()}}},
                            {"queries",
                             {{"name", queries.name},
                              {"root", queries.root.string()},
                              {"format", queries.format},
                              {"images", queries.images.size()},
                              {"with_position", q_items.size()},
                              {"failed", failed_queries}}}}},
                          {"configuration",
                           {{"index_producer", index.manifest().at("producer")},
                            {"query", qo.ToJson()},
                            {"methods", opt.methods},
                            {"max_pairs", opt.max_pairs},
                            {"trials", opt.trials}}},
                          {"index_summary", isum.ToJson()},
                          {"speedup_rerank_over_bruteforce", speedup},
                          {"notes", o.notes}};
  report::BenchReportInput in;
  char radius[32];
  std::snprintf(radius, sizeof radius, "%g", opt.radius_m);
  in.title =
      title.empty() ? db.name + " (DB) vs " + queries.name + ", radius " + radius + " m" : title;
  in.ground_truth = &o.ground_truth;
  in.results = o.results;
  in.db_positions = db_xy;
  in.query_positions = q_xy;
  in.map_method = Has(opt.methods, "rerank") ? "rerank" : "";
  in.extra = extra;
  in.hardware = report::DescribeMachine() + ", CPU only";
  report::WriteBenchReport(out, in);
  return o;
}

}  // namespace underloc::workflows
