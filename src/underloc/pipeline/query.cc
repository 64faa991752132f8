#include "underloc/pipeline/query.h"

#include <omp.h>

#include <atomic>
#include <cmath>
#include <mutex>
#include <sstream>
#include <unordered_map>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/json_fields.h"
#include "underloc/core/progress.h"
#include "underloc/core/thread_scope.h"
#include "underloc/core/version.h"
#include "underloc/retrieval/search.h"

namespace underloc {
namespace fs = std::filesystem;

void QueryOptions::Check() const {
  if (top_k < 1) throw OptionError("top_k must be >= 1, got " + std::to_string(top_k));
  if (rerank_keypoints < 0) throw OptionError("rerank_keypoints must be >= 0");
  if (heading_search < 0 || heading_search > 72)
    throw OptionError("heading_search must be in [0, 72], got " + std::to_string(heading_search));
  if (rerank_score != "inliers" && rerank_score != "matches")
    throw OptionError("rerank_score must be inliers or matches, got '" + rerank_score + "'");
  if (retrieve_k != 0 && retrieve_k < top_k)
    throw OptionError("retrieve_k must be 0 or >= top_k (" + std::to_string(top_k) + ")");
  if (threads < 1 || threads > 1024) throw OptionError("threads must be in [1, 1024]");
  if (parallel != "auto" && parallel != "queries" && parallel != "within")
    throw OptionError("parallel must be auto, queries or within, got '" + parallel + "'");
  matcher.Check();
  registration.Check();
}

nlohmann::json QueryOptions::ToJson() const {
  return {{"top_k", top_k},
          {"retrieve_k", retrieve_k},
          {"rerank", rerank},
          {"rerank_keypoints", rerank_keypoints},
          {"rerank_score", rerank_score},
          {"global_score_range", global_score_range},
          {"heading_search", heading_search},
          {"matcher", matcher.ToJson()},
          {"registration", registration.ToJson()},
          {"threads", threads},
          {"parallel", parallel},
          {"strict", strict},
          {"calibration", calibration ? calibration->ToJson() : nlohmann::json(nullptr)}};
}

QueryOptions QueryOptions::FromJson(const nlohmann::json& j) {
  QueryOptions o;
  const JsonFields f(j, "query");
  f.Get("top_k", o.top_k);
  f.Get("retrieve_k", o.retrieve_k);
  f.Get("rerank", o.rerank);
  f.Get("rerank_keypoints", o.rerank_keypoints);
  f.Get("rerank_score", o.rerank_score);
  f.Get("global_score_range", o.global_score_range);
  f.Get("heading_search", o.heading_search);
  if (const auto* v = f.Find("matcher")) o.matcher = MatcherOptions::FromJson(*v);
  if (const auto* v = f.Find("registration")) o.registration = RegistrationOptions::FromJson(*v);
  f.Get("threads", o.threads);
  f.Get("parallel", o.parallel);
  f.Get("strict", o.strict);
  if (const auto* v = f.Find("calibration"); v && !v->is_null())
    o.calibration = PinholeCalibration::FromJson(*v);
  o.Check();
  return o;
}

// Everything one query needs that does not change between queries.
struct Relocalizer::State {
  const Index& index;
  QueryOptions opt;
  PreprocessOptions preprocess;  // the index's, with the query camera's calibration
  int k = 0;
  std::unordered_multimap<uint64_t, int> by_hash;
  std::unique_ptr<Matcher> matcher;             // rerank pass: one thread per pair
  RegistrationOptions coarse;                   // rerank pass: inlier counts only, one robust run
  std::unique_ptr<FeatureExtractor> extractor;  // for Query (one image at a time)
  std::mutex query_mu;
  std::vector<std::string> warnings;

  State(const Index& i, QueryOptions o) : index(i), opt(std::move(o)) {}

  // The winner's full-keypoint pass with `inner` threads per pair.
  std::unique_ptr<Matcher> FinalMatcher(int inner) const {
    MatcherOptions m = opt.matcher;
    m.threads = inner;
    return CreateMatcher(m);
  }
  RegistrationOptions FinalRegistration(int inner) const {
    RegistrationOptions r = opt.registration;
    r.homography.threads = inner;
    return r;
  }

  // One query image end to end. `inner` > 1 matches the candidates concurrently (the final
  // matcher and registration use the same threads; the caller sets OpenCV's for SIFT).
  void Process(const cv::Mat& bgr, uint64_t hash, bool has_hash, FeatureExtractor& extractor,
               const Matcher& final_matcher, const RegistrationOptions& winner, int inner,
               QueryResult& r, Stopwatch& sw) const;
};

namespace {
void CheckFeatureProducer(const Index& index, const FeatureExtractor& extractor) {
  const ProducerTags have = index.tags();
  IndexOptions o = index.options();
  const std::string now = MakeProducerTags(o, extractor, index.global_descriptor()).features;
  if (now != have.features)
    throw Error("index " + index.dir().string() + " holds local features made by [" +
                have.features + "], this query would make [" + now +
                "]: use the model files the index was built with (--models), or rebuild it");
}
}  // namespace

Relocalizer::Relocalizer(const Index& index, QueryOptions options)
    : state_(std::make_unique<State>(index, std::move(options))) {
  State& s = *state_;
  s.opt.Check();
  if (s.opt.matcher.model_dir.empty()) s.opt.matcher.model_dir = index.options().features.model_dir;
  s.preprocess = index.QueryPreprocess(s.opt.calibration);
  s.k = std::min(s.opt.top_k, index.size());
  if (s.opt.top_k > index.size())
    s.warnings.push_back("--top-k " + std::to_string(s.opt.top_k) +
                         " is larger than the database (" + std::to_string(index.size()) +
                         " images): using " + std::to_string(s.k));
  for (int i = 0; i < index.size(); ++i) s.by_hash.emplace(index.content_hash(i), i);
  MatcherOptions rerank_matcher = s.opt.matcher;
  rerank_matcher.threads = 1;  // the candidates themselves run in parallel
  s.matcher = CreateMatcher(rerank_matcher);
  s.coarse = s.opt.registration;
  s.coarse.homography.restarts = 1;
  s.extractor = CreateFeatureExtractor(index.options().features);
  CheckFeatureProducer(index, *s.extractor);
}

Relocalizer::~Relocalizer() = default;
const QueryOptions& Relocalizer::options() const { return state_->opt; }
const Index& Relocalizer::index() const { return state_->index; }

void Relocalizer::State::Process(const cv::Mat& bgr, uint64_t hash, bool has_hash,
                                 FeatureExtractor& ex, const Matcher& final_matcher,
                                 const RegistrationOptions& winner, int inner, QueryResult& r,
                                 Stopwatch& sw) const {
  // Against upright views a query without a heading is tried at evenly spaced headings; the one
  // whose nearest database image is most similar is kept.
  const bool search_heading = opt.heading_search > 0 && preprocess.normalize == "nav" &&
                              preprocess.normalize_upright &&
                              !(r.query.nav && r.query.nav->heading_rad);
  const int tries = search_heading ? opt.heading_search : 1;
  // The working image is prepared once; each heading only warps it to its view.
  const PreparedImage working =
      search_heading ? Preprocess(bgr, preprocess) : Preprocess(bgr, preprocess, r.query.nav);
  LocalFeatures qf;
  Eigen::VectorXf g;
  std::vector<Neighbour> nn;
  for (int t = 0; t < tries; ++t) {
    ImageNav nav = r.query.nav.value_or(ImageNav{});
    nav.heading_rad = 2 * CV_PI * t / tries;
    const PreparedImage prepared = search_heading ? ViewOf(working, nav, preprocess) : working;
    r.times.load_ms += sw.ElapsedMs();
    sw.Reset();
    LocalFeatures f = ExtractFeatures(ex, prepared);
    SortByScore(&f);
    r.times.extract_ms += sw.ElapsedMs();
    sw.Reset();
    Eigen::VectorXf d = index.Describe(prepared, f);
    if (!d.allFinite()) throw Error("non-finite global descriptor for " + r.query.key);
    r.times.global_ms += sw.ElapsedMs();
    sw.Reset();
    auto near = index.Search(RowMatrixXf(d.transpose()), std::max(k, opt.retrieve_k))[0];
    r.times.retrieve_ms += sw.ElapsedMs();
    sw.Reset();
    if (t == 0 || (!near.empty() && (nn.empty() || near[0].similarity > nn[0].similarity))) {
      qf = std::move(f);
      g = std::move(d);
      nn = std::move(near);
    }
  }
  const LocalFeatures q_coarse = Strongest(qf, opt.rerank_keypoints);
  const RowMatrixXf gq = g.transpose();
  if (opt.global_score_range) {
    // The farthest database image is the nearest one of the negated descriptor.
    const RowMatrixXf neg = -gq;
    const auto far = ExactTopK(index.global(), neg, 1)[0];
    if (!far.empty()) r.global_score_min = -far[0].similarity;
  }
  r.times.retrieve_ms += sw.ElapsedMs();
  if (has_hash) {
    auto range = by_hash.equal_range(hash);
    for (auto it = range.first; it != range.second; ++it)
      r.warnings.push_back("query is byte-identical to database image " + index.key(it->second));
  }
  sw.Reset();
  r.candidates.resize(nn.size());
  for (std::size_t c = 0; c < nn.size(); ++c) {
    CandidateResult& cr = r.candidates[c];
    cr.db = nn[c].index;
    cr.rank = static_cast<int>(c) + 1;
    cr.global_score = nn[c].similarity;
    if (static_cast<int>(c) >= k) {
      cr.verified = false;
      cr.registration.reason = "not matched (rank > top_k)";
    }
  }
  const int n_match = std::min<int>(k, static_cast<int>(nn.size()));
  std::exception_ptr failure;
#pragma omp parallel for num_threads(inner) schedule(dynamic, 1) if (inner > 1)
  for (int c = 0; c < n_match; ++c) {
    try {
      CandidateResult& cr = r.candidates[c];
      const auto dbf = index.Features(cr.db);  // cached DB features, never recomputed
      cr.registration =
          RegisterFeatures(q_coarse, Strongest(*dbf, opt.rerank_keypoints), *matcher, coarse);
    } catch (...) {
#pragma omp critical(query_candidate_failure)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  r.times.match_ms = sw.ElapsedMs();
  sw.Reset();
  // Rerank: the highest rerank score wins; ties keep the better global rank.
  const bool by_matches = opt.rerank_score == "matches";
  auto score = [&](const CandidateResult& c) {
    return by_matches ? c.registration.num_matches : c.registration.num_inliers;
  };
  for (std::size_t c = 0; c < r.candidates.size(); ++c) {
    if (!r.candidates[c].verified) continue;
    if (r.best < 0 || (opt.rerank && score(r.candidates[c]) > score(r.candidates[r.best])))
      r.best = static_cast<int>(c);
  }
  for (std::size_t c = 0; c < r.candidates.size(); ++c)
    if (static_cast<int>(c) != r.best) r.candidates[c].registration.DropPoints();
  if (r.best >= 0) {
    auto& b = r.candidates[r.best];
    const auto dbf = index.Features(b.db);
    const int rk = opt.rerank_keypoints;
    if (rk > 0 && (qf.size() > rk || dbf->size() > rk)) {
      b.registration = RegisterFeatures(qf, *dbf, final_matcher, winner);
      b.final_pass = true;
    }
    // The final registration of the winner against its database image, read again (only this
    // one) for the full-resolution features and the photometric alignment.
    const RefineOptions& ro = winner.refine;
    const bool refine = ro.full_resolution || ro.photometric != "none" || ro.fallback != "none";
    if (refine && (b.registration.accepted || ro.fallback != "none")) {
      try {
        const cv::Mat db_bgr = LoadImageBgr(index.path(b.db));
        const PreprocessOptions& db_pre = index.options().preprocess;
        // The database image's stored full-resolution features, when made with this budget.
        const auto db_full = [&]() -> std::shared_ptr<const LocalFeatures> {
          if (index.options().full_resolution_keypoints != ro.full_resolution_keypoints)
            return nullptr;
          return index.FullResolutionFeatures(b.db);
        };
        RefineRegistration({bgr, preprocess, qf}, {db_bgr, db_pre, *dbf, db_full},
                           index.options().features, final_matcher, winner, &b.registration);
      } catch (const Error& e) {
        b.registration.refinement.note =
            std::string("not refined: database image unusable: ") + e.what();
      }
    }
    b.registration.DropPoints();
  }
  r.times.verify_ms = sw.ElapsedMs();
  r.ok = true;
}

QueryResult Relocalizer::Query(const cv::Mat& bgr, const std::string& key,
                               const std::optional<ImageNav>& nav) const {
  const State& s = *state_;
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw Error("query " + key + ": expected a non-empty 8-bit BGR image (3 channels)");
  std::lock_guard lock(state_->query_mu);
  const int inner = s.opt.threads;  // all threads on this one query
  const ThreadScope threads(inner, 1);
  const auto final_matcher = s.FinalMatcher(inner);
  QueryResult r;
  r.query = {key, {}, nav};
  Stopwatch sw;
  s.Process(bgr, 0, false, *s.extractor, *final_matcher, s.FinalRegistration(inner), inner, r, sw);
  return r;
}

QueryRun Relocalizer::Run(const std::vector<ImageItem>& queries) const {
  const State& s = *state_;
  const QueryOptions& opt = s.opt;
  QueryRun run;
  run.results.resize(queries.size());
  run.top_k_used = s.k;
  run.warnings = s.warnings;
  if (s.preprocess.normalize == "nav") {
    // The index's views are north-up: queries without navigation are described as they are.
    std::vector<std::string> no_heading, no_altitude;
    for (const auto& q : queries) {
      if (!q.nav || !q.nav->heading_rad) no_heading.push_back(q.key);
      if (!q.nav || !q.nav->altitude_m) no_altitude.push_back(q.key);
    }
    const std::string what =
        !s.preprocess.normalize_upright ? "have no heading (not rotated north-up like the index)"
        : opt.heading_search > 0
            ? "have no heading (each tried north-up at " + std::to_string(opt.heading_search) +
                  " headings, the most similar kept: that many extractions per query)"
            : "have no heading (not rotated north-up like the index; rotation-invariant "
              "descriptors match its upright ones poorly: give them headings, use "
              "--heading-search, or an index built with --no-upright)";
    if (auto w = MissingNavWarning(no_heading, queries.size(), what); !w.empty())
      run.warnings.push_back(w);
    if (s.preprocess.normalize_altitude_m > 0)
      if (auto w =
              MissingNavWarning(no_altitude, queries.size(), "have no altitude (not rescaled)");
          !w.empty())
        run.warnings.push_back(w);
  }
  const bool within =
      opt.parallel == "within" ||
      (opt.parallel == "auto" && queries.size() < static_cast<std::size_t>(opt.threads));
  const int outer = within ? 1 : opt.threads;
  const int inner = within ? opt.threads : 1;
  const auto final_matcher = s.FinalMatcher(inner);
  const RegistrationOptions winner = s.FinalRegistration(inner);
  run.parallel = within ? "within" : "queries";
  std::lock_guard lock(state_->query_mu);  // the relocalizer's extractor serves one run at a time

  Stopwatch wall;
  Progress progress("query", queries.size(), opt.quiet);
  std::atomic<bool> abort{false};
  std::mutex mu;
  std::string abort_msg;
  // SIFT's own parallel loops get all threads in "within", none in "queries". OpenBLAS (behind
  // Eigen's products) stays single-threaded: the products here are small (one query's
  // descriptors) and its thread team only adds wake-up and spinning (on a busy machine the match
  // stage once ran 23x slower with it); the threads go to the loops of this file instead.
  const ThreadScope threads(inner, 1);
#pragma omp parallel num_threads(outer) if (outer > 1)
  {
    std::unique_ptr<FeatureExtractor> own;
    FeatureExtractor* extractor = nullptr;
#pragma omp for schedule(dynamic, 1)
    for (std::size_t qi = 0; qi < queries.size(); ++qi) {
      if (abort) continue;
      QueryResult& r = run.results[qi];
      r.query = queries[qi];
      try {
        if (!extractor) {
          // One extractor per worker; the first worker uses the relocalizer's own.
          if (omp_get_thread_num() == 0) {
            extractor = s.extractor.get();
          } else {
            own = CreateFeatureExtractor(s.index.options().features);
            extractor = own.get();
          }
        }
        Stopwatch sw;
        uint64_t hash = 0;  // flags queries byte-identical to a database image
        const cv::Mat bgr = LoadImageBgr(queries[qi].path, &hash);
        s.Process(bgr, hash, true, *extractor, *final_matcher, winner, inner, r, sw);
      } catch (const std::exception& e) {
        r.ok = false;
        r.error = e.what();
        if (opt.strict) {
          std::lock_guard lock(mu);
          abort = true;
          abort_msg = queries[qi].key + ": " + e.what();
        }
      }
#pragma omp critical(query_progress)
      progress.Tick();
    }
  }
  progress.Finish();
  if (abort) throw Error("strict mode: " + abort_msg);
  run.wall_ms = wall.ElapsedMs();
  return run;
}

QueryRun RunQueries(const Index& index, const std::vector<ImageItem>& queries,
                    const QueryOptions& opt) {
  return Relocalizer(index, opt).Run(queries);
}

namespace {
std::string Fmt(double v) {
  if (!std::isfinite(v)) return "inf";
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}
}  // namespace

void WriteQueryOutputs(const Index& index, const QueryRun& run, const QueryOptions& opt,
                       const fs::path& out) {
  fs::create_directories(out);
  std::ostringstream csv;
  csv << "query,rank,db,global_score,num_inliers,reprojection_error_px,accepted,is_best,"
         "num_matches,reason,predicted_corner_error_px\n";
  nlohmann::json pairs = nlohmann::json::array();
  nlohmann::json errors = nlohmann::json::array();
  nlohmann::json warnings = run.warnings;
  int ok = 0, accepted = 0;
  StageTimes sum;
  for (const auto& r : run.results) {
    if (!r.ok) {
      errors.push_back(
          {{"query", r.query.key}, {"path", r.query.path.string()}, {"error", r.error}});
      continue;
    }
    ++ok;
    for (const auto& w : r.warnings) warnings.push_back(r.query.key + ": " + w);
    sum.load_ms += r.times.load_ms;
    sum.extract_ms += r.times.extract_ms;
    sum.global_ms += r.times.global_ms;
    sum.retrieve_ms += r.times.retrieve_ms;
    sum.match_ms += r.times.match_ms;
    sum.verify_ms += r.times.verify_ms;
    for (std::size_t c = 0; c < r.candidates.size(); ++c) {
      const auto& cr = r.candidates[c];
      if (!cr.verified) continue;
      const auto& reg = cr.registration;
      csv << CsvEscape(r.query.key) << ',' << cr.rank << ',' << CsvEscape(index.key(cr.db)) << ','
          << Fmt(cr.global_score) << ',' << reg.num_inliers << ','
          << (reg.has_homography ? Fmt(reg.error.bidirectional_px) : "") << ','
          << (reg.accepted ? 1 : 0) << ',' << (static_cast<int>(c) == r.best ? 1 : 0) << ','
          << reg.num_matches << ',' << CsvEscape(reg.accepted ? "" : reg.reason) << ','
          << (std::isfinite(reg.predicted_corner_error_px) ? Fmt(reg.predicted_corner_error_px)
                                                           : "")
          << '\n';
    }
    if (r.accepted()) {
      ++accepted;
      const auto& b = r.candidates[r.best];
      pairs.push_back({{"query", r.query.key},
                       {"db", index.key(b.db)},
                       {"H", HomographyToJson(b.registration.H)},
                       {"H_working", HomographyToJson(b.registration.H_working)},
                       {"num_inliers", b.registration.num_inliers},
                       {"reprojection_error_px", b.registration.error.bidirectional_px},
                       {"predicted_corner_error_px",
                        std::isfinite(b.registration.predicted_corner_error_px)
                            ? nlohmann::json(b.registration.predicted_corner_error_px)
                            : nlohmann::json()},
                       {"refined", b.registration.refinement.refined},
                       {"refinement", b.registration.refinement.ToJson()}});
    }
  }
  WriteFileAtomic(out / "matches.csv", csv.str());
  WriteJsonAtomic(
      out / "homographies.json",
      {{"schema_version", 1},
       {"convention",
        "H maps a query pixel (x, y, 1) to the database image, original-image pixels, "
        "pixel centres at integer coordinates; H_working maps working-resolution pixels"},
       {"producer", index.manifest().at("producer").at("producer_tag")},
       {"pairs", pairs}});
  const double n = std::max(ok, 1);
  nlohmann::json summary = {
      {"schema_version", 1},
      {"underloc_version", Version()},
      {"git_revision", GitRevision()},
      {"index", fs::absolute(index.dir()).string()},
      {"database_images", index.size()},
      {"queries", run.results.size()},
      {"queries_ok", ok},
      {"queries_failed", run.results.size() - ok},
      {"accepted", accepted},
      {"top_k_used", run.top_k_used},
      {"parallel", run.parallel},
      {"timing_ms",
       {{"wall_total", run.wall_ms},
        {"wall_per_query", run.wall_ms / std::max<std::size_t>(run.results.size(), 1)},
        {"per_query_mean",
         {{"load", sum.load_ms / n},
          {"extract", sum.extract_ms / n},
          {"global", sum.global_ms / n},
          {"retrieve", sum.retrieve_ms / n},
          {"match_and_homography", sum.match_ms / n},
          {"final_registration", sum.verify_ms / n},
          {"total", sum.total_ms() / n}}}}},
      {"configuration",
       {{"query", opt.ToJson()}, {"index_producer", index.manifest().at("producer")}}},
      {"errors", errors},
      {"warnings", warnings}};
  WriteJsonAtomic(out / "summary.json", summary);
}

std::vector<ImageItem> QueryShardSlice(const std::vector<ImageItem>& queries, int shard,
                                       int shards) {
  if (shards < 1 || shard < 0 || shard >= shards)
    throw OptionError("query shard must be I/N with 0 <= I < N, got " + std::to_string(shard) +
                      "/" + std::to_string(shards));
  const std::size_t lo = queries.size() * static_cast<std::size_t>(shard) / shards;
  const std::size_t hi = queries.size() * static_cast<std::size_t>(shard + 1) / shards;
  return {queries.begin() + lo, queries.begin() + hi};
}

void WriteQueryShardMarker(const fs::path& out, int shard, int shards, std::size_t queries_total,
                           const QueryRun& run) {
  nlohmann::json keys = nlohmann::json::array();
  for (const auto& r : run.results) keys.push_back(r.query.key);
  WriteJsonAtomic(out / "query_shard.json", {{"schema", "underloc.query_shard/1"},
                                             {"shard", shard},
                                             {"shards", shards},
                                             {"queries_total", queries_total},
                                             {"run_warnings", run.warnings.size()},
                                             {"queries", keys}});
}

void MergeQueryOutputs(const std::vector<fs::path>& parts, const fs::path& out) {
  if (parts.empty()) throw OptionError("query merge: no shard folder given");
  std::map<int, fs::path> by_shard;
  std::map<int, nlohmann::json> markers;
  int n = -1;
  std::size_t total = 0;
  for (const auto& d : parts) {
    if (!fs::is_regular_file(d / "query_shard.json"))
      throw Error("query merge: " + d.string() +
                  " has no query_shard.json: is it the output of `underloc query --shard I/N`?");
    const auto m = ReadJsonFile(d / "query_shard.json");
    const int shard = m.at("shard").get<int>(), shards = m.at("shards").get<int>();
    if (n < 0) {
      n = shards;
      total = m.at("queries_total").get<std::size_t>();
    }
    if (shards != n || m.at("queries_total").get<std::size_t>() != total)
      throw Error("query merge: " + d.string() + " is shard " + std::to_string(shard) + " of " +
                  std::to_string(shards) + " over " + std::to_string(m.value("queries_total", 0)) +
                  " queries; the others are of " + std::to_string(n) + " over " +
                  std::to_string(total));
    if (by_shard.count(shard))
      throw Error("query merge: shard " + std::to_string(shard) + " given twice (" +
                  by_shard[shard].string() + " and " + d.string() + ")");
    by_shard[shard] = d;
    markers[shard] = m;
  }
  for (int i = 0; i < n; ++i)
    if (!by_shard.count(i))
      throw Error("query merge: shard " + std::to_string(i) + " of " + std::to_string(n) +
                  " is missing");
  std::string csv;
  nlohmann::json hom, summary;
  double wall = 0, ok_total = 0;
  nlohmann::json mean_sum = nlohmann::json::object();
  for (int i = 0; i < n; ++i) {
    const fs::path& d = by_shard[i];
    const std::string m = ReadFileToString(d / "matches.csv");
    const auto eol = m.find('\n');
    if (eol == std::string::npos)
      throw Error("query merge: " + (d / "matches.csv").string() + ": no header");
    csv += i == 0 ? m : m.substr(eol + 1);
    const auto h = ReadJsonFile(d / "homographies.json");
    const auto sm = ReadJsonFile(d / "summary.json");
    if (i == 0) {
      hom = h;
      summary = sm;
      summary["errors"] = nlohmann::json::array();
      summary["warnings"] = nlohmann::json::array();
      for (const char* k : {"queries", "queries_ok", "queries_failed", "accepted"}) summary[k] = 0;
    } else {
      if (h.at("producer") != hom.at("producer") ||
          sm.at("configuration") != summary.at("configuration") ||
          sm.at("index") != summary.at("index"))
        throw Error("query merge: shard " + std::to_string(i) + " (" + d.string() +
                    ") ran against another index or with other options than shard 0");
      for (const auto& p : h.at("pairs")) hom["pairs"].push_back(p);
    }
    for (const char* k : {"queries", "queries_ok", "queries_failed", "accepted"})
      summary[k] = summary[k].get<long long>() + sm.at(k).get<long long>();
    for (const auto& e : sm.at("errors")) summary["errors"].push_back(e);
    // The run-level warnings (of the relocalizer) once; every shard's per-query ones.
    const std::size_t run_warnings = markers[i].value("run_warnings", std::size_t{0});
    const auto& w = sm.at("warnings");
    for (std::size_t k = i == 0 ? 0 : run_warnings; k < w.size(); ++k)
      summary["warnings"].push_back(w[k]);
    const auto& t = sm.at("timing_ms");
    wall += t.at("wall_total").get<double>();
    const double ok = sm.at("queries_ok").get<double>();
    ok_total += ok;
    for (const auto& [k, v] : t.at("per_query_mean").items())
      mean_sum[k] = mean_sum.value(k, 0.0) + v.get<double>() * ok;
  }
  summary["timing_ms"]["wall_total"] = wall;
  summary["timing_ms"]["wall_per_query"] =
      wall / std::max<double>(1, summary["queries"].get<double>());
  for (const auto& [k, v] : mean_sum.items())
    summary["timing_ms"]["per_query_mean"][k] = v.get<double>() / std::max(1.0, ok_total);
  summary["parallel"] = "sharded";
  summary["shards"] = n;
  fs::create_directories(out);
  WriteFileAtomic(out / "matches.csv", csv);
  WriteJsonAtomic(out / "homographies.json", hom);
  WriteJsonAtomic(out / "summary.json", summary);
}

}  // namespace underloc
