#include "underloc/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <sstream>
#include <unordered_set>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::eval {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void CheckKs(const std::vector<int>& ks) {
  if (ks.empty()) throw OptionError("eval: ks must not be empty");
  for (int k : ks) {
    if (k < 1) throw OptionError("eval: every K in ks must be >= 1, got " + std::to_string(k));
  }
}

void CheckRun(const GroundTruth& gt, const std::vector<std::vector<Candidate>>& ranked,
              const std::string& name) {
  if (ranked.size() != gt.num_queries()) {
    throw Error("eval: method '" + name + "' has " + std::to_string(ranked.size()) +
                " ranked lists but the ground truth has " + std::to_string(gt.num_queries()) +
                " queries");
  }
  for (std::size_t q = 0; q < ranked.size(); ++q) {
    for (const Candidate& c : ranked[q]) {
      if (c.db_index < 0 || static_cast<std::size_t>(c.db_index) >= gt.num_db()) {
        throw Error("eval: method '" + name + "' query " + std::to_string(q) +
                    " has database index " + std::to_string(c.db_index) + " outside [0, " +
                    std::to_string(gt.num_db()) + ")");
      }
      if (std::isnan(c.confidence)) {
        throw Error("eval: method '" + name + "' query " + std::to_string(q) +
                    " has a NaN confidence");
      }
    }
  }
}

std::string FormatDouble(double v) {
  if (std::isnan(v)) return "nan";
  std::ostringstream ss;
  ss.precision(10);
  ss << v;
  return ss.str();
}

nlohmann::json NumOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nullptr; }

}  // namespace

void EvalOptions::Check() const {
  CheckKs(ks);
  if (!(chi_px > 0.0)) throw OptionError("eval: chi_px must be > 0");
  if (recall_denominator != "all" && recall_denominator != "with_positive")
    throw OptionError("eval: recall_denominator must be all or with_positive, got '" +
                      recall_denominator + "'");
  if (pr_thresholds != "distinct" && pr_thresholds != "linspace")
    throw OptionError("eval: pr_thresholds must be distinct or linspace, got '" + pr_thresholds +
                      "'");
  if (pr_num_thresholds < 2) throw OptionError("eval: pr_num_thresholds must be >= 2");
  if (pr_area != "step" && pr_area != "trapezoid")
    throw OptionError("eval: pr_area must be step or trapezoid, got '" + pr_area + "'");
  if (top1 != "first" && top1 != "argmax")
    throw OptionError("eval: top1 must be first or argmax, got '" + top1 + "'");
}

void RandomGuesserOptions::Check() const {
  if (trials < 1) throw OptionError("eval: random guesser trials must be >= 1");
}

std::vector<double> RecallAtK(const GroundTruth& gt,
                              const std::vector<std::vector<Candidate>>& ranked,
                              const std::vector<int>& ks, std::vector<std::size_t>* hits) {
  CheckKs(ks);
  CheckRun(gt, ranked, "?");
  // First rank (0-based) of a positive per query; K hits when first < K.
  std::vector<std::size_t> first(ranked.size(), std::numeric_limits<std::size_t>::max());
  for (std::size_t q = 0; q < ranked.size(); ++q) {
    for (std::size_t r = 0; r < ranked[q].size(); ++r) {
      if (gt.IsPositive(q, ranked[q][r].db_index)) {
        first[q] = r;
        break;
      }
    }
  }
  std::vector<double> recall;
  if (hits) hits->clear();
  for (int k : ks) {
    std::size_t n = 0;
    for (std::size_t f : first) n += f < static_cast<std::size_t>(k) ? 1 : 0;
    if (hits) hits->push_back(n);
    recall.push_back(ranked.empty() ? kNaN : static_cast<double>(n) / ranked.size());
  }
  return recall;
}

std::vector<PrPoint> PrecisionRecallCurve(const GroundTruth& gt,
                                          const std::vector<std::vector<Candidate>>& ranked) {
  CheckRun(gt, ranked, "?");
  struct Pred {
    double confidence;
    bool is_true;
  };
  std::vector<Pred> preds;
  for (std::size_t q = 0; q < ranked.size(); ++q) {
    if (ranked[q].empty()) continue;
    preds.push_back({ranked[q][0].confidence, gt.IsPositive(q, ranked[q][0].db_index)});
  }
  std::sort(preds.begin(), preds.end(),
            [](const Pred& a, const Pred& b) { return a.confidence > b.confidence; });
  const double num_pos = static_cast<double>(gt.NumQueriesWithPositive());
  std::vector<PrPoint> pr;
  std::size_t accepted = 0, tp = 0;
  for (std::size_t i = 0; i < preds.size();) {
    std::size_t j = i;
    while (j < preds.size() && preds[j].confidence == preds[i].confidence) {
      tp += preds[j].is_true ? 1 : 0;
      ++accepted;
      ++j;
    }
    PrPoint p;
    p.threshold = preds[i].confidence;
    p.accepted = accepted;
    p.true_positives = tp;
    p.precision = static_cast<double>(tp) / accepted;
    p.recall = num_pos > 0 ? tp / num_pos : kNaN;
    pr.push_back(p);
    i = j;
  }
  return pr;
}

std::vector<PrPoint> PrecisionRecallCurve(const GroundTruth& gt, const MethodRun& run,
                                          const EvalOptions& options) {
  CheckRun(gt, run.ranked, run.name);
  const bool valid_only = options.recall_denominator == "with_positive";
  if (options.pr_thresholds == "distinct" && options.top1 == "first" && !valid_only)
    return PrecisionRecallCurve(gt, run.ranked);
  struct Pred {
    double confidence;
    bool is_true;
  };
  std::vector<Pred> preds;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (std::size_t q = 0; q < run.ranked.size(); ++q) {
    const auto& list = run.ranked[q];
    if (list.empty()) continue;
    if (valid_only && gt.Positives(q).empty()) continue;
    std::size_t top = 0;
    if (options.top1 == "argmax") {
      for (std::size_t i = 1; i < list.size(); ++i) {
        const auto& c = list[i];
        if (c.confidence > list[top].confidence ||
            (c.confidence == list[top].confidence && c.db_index < list[top].db_index))
          top = i;
      }
    }
    for (const auto& c : list) {
      if (!std::isfinite(c.confidence)) continue;
      lo = std::min(lo, c.confidence);
      hi = std::max(hi, c.confidence);
    }
    preds.push_back({list[top].confidence, gt.IsPositive(q, list[top].db_index)});
  }
  std::sort(preds.begin(), preds.end(),
            [](const Pred& a, const Pred& b) { return a.confidence > b.confidence; });
  const double num_pos = static_cast<double>(gt.NumQueriesWithPositive());
  auto point = [&](double threshold) {
    PrPoint p;
    p.threshold = threshold;
    for (const Pred& d : preds) {
      if (!(d.confidence >= threshold)) break;
      ++p.accepted;
      p.true_positives += d.is_true ? 1 : 0;
    }
    p.precision = p.accepted ? static_cast<double>(p.true_positives) / p.accepted : kNaN;
    p.recall = num_pos > 0 ? p.true_positives / num_pos : kNaN;
    return p;
  };
  std::vector<PrPoint> pr;
  if (options.pr_thresholds == "distinct") {
    for (std::size_t i = 0; i < preds.size(); ++i)
      if (i + 1 == preds.size() || preds[i + 1].confidence != preds[i].confidence)
        pr.push_back(point(preds[i].confidence));
    return pr;
  }
  if (run.score_min) lo = *run.score_min;
  if (run.score_max) hi = *run.score_max;
  if (!(lo <= hi)) return pr;
  const int n = options.pr_num_thresholds;
  for (int i = n - 1; i >= 0; --i) {
    // numpy.linspace: start + i·step, the last value exactly the stop.
    const double t = i == n - 1 ? hi : lo + i * ((hi - lo) / (n - 1));
    PrPoint p = point(t);
    if (p.accepted > 0) pr.push_back(p);
  }
  return pr;
}

double TrapezoidArea(const std::vector<PrPoint>& pr) {
  double area = 0.0;
  for (std::size_t i = 0; i < pr.size(); ++i) {
    if (std::isnan(pr[i].recall)) return kNaN;
    if (i == 0) continue;
    area += (pr[i].recall - pr[i - 1].recall) * (pr[i].precision + pr[i - 1].precision) / 2.0;
  }
  return std::abs(area);
}

double AveragePrecision(const std::vector<PrPoint>& pr) {
  double ap = 0.0, prev_recall = 0.0;
  for (const PrPoint& p : pr) {
    if (std::isnan(p.recall)) return kNaN;
    ap += (p.recall - prev_recall) * p.precision;
    prev_recall = p.recall;
  }
  return ap;
}

FilteredPrecision ComputeFilteredPrecision(const GroundTruth& gt,
                                           const std::vector<std::vector<Candidate>>& ranked,
                                           const std::vector<double>& best_error_px,
                                           double chi_px) {
  CheckRun(gt, ranked, "?");
  if (best_error_px.size() != ranked.size()) {
    throw Error("eval: " + std::to_string(best_error_px.size()) + " reprojection errors for " +
                std::to_string(ranked.size()) + " queries");
  }
  FilteredPrecision f;
  f.chi_px = chi_px;
  for (std::size_t q = 0; q < ranked.size(); ++q) {
    if (ranked[q].empty() || !std::isfinite(best_error_px[q]) || best_error_px[q] > chi_px) {
      continue;
    }
    ++f.kept;
    f.kept_true += gt.IsPositive(q, ranked[q][0].db_index) ? 1 : 0;
  }
  f.precision = f.kept ? static_cast<double>(f.kept_true) / f.kept : kNaN;
  return f;
}

MethodResult EvaluateMethod(const GroundTruth& gt, const MethodRun& run,
                            const EvalOptions& options) {
  options.Check();
  CheckRun(gt, run.ranked, run.name);
  MethodResult r;
  r.name = run.name;
  r.num_queries = gt.num_queries();
  r.num_db = gt.num_db();
  r.num_queries_with_positive = gt.NumQueriesWithPositive();
  r.ks = options.ks;
  std::vector<std::size_t> hits;
  r.recall_at_k = RecallAtK(gt, run.ranked, options.ks, &hits);
  for (std::size_t h : hits) {
    r.recall_at_k_with_positive.push_back(
        r.num_queries_with_positive ? static_cast<double>(h) / r.num_queries_with_positive : kNaN);
  }
  r.recall_denominator = options.recall_denominator;
  r.pr = PrecisionRecallCurve(gt, run, options);
  r.average_precision =
      options.pr_area == "trapezoid" ? TrapezoidArea(r.pr) : AveragePrecision(r.pr);
  if (!run.best_reprojection_error_px.empty()) {
    r.has_filtered_precision = true;
    r.filtered =
        ComputeFilteredPrecision(gt, run.ranked, run.best_reprojection_error_px, options.chi_px);
  }
  r.timing = run.timing;
  double total = 0.0;
  for (const StageTime& t : run.timing) total += t.total_ms;
  r.total_ms_per_query = r.num_queries ? total / r.num_queries : 0.0;
  r.best.resize(r.num_queries);
  for (std::size_t q = 0; q < r.num_queries; ++q) {
    if (run.ranked[q].empty()) continue;
    ++r.num_queries_with_prediction;
    BestMatch& b = r.best[q];
    b.db_index = run.ranked[q][0].db_index;
    b.confidence = run.ranked[q][0].confidence;
    b.is_true = gt.IsPositive(q, b.db_index);
    if (!run.best_reprojection_error_px.empty()) {
      b.reprojection_error_px = run.best_reprojection_error_px[q];
    }
  }
  return r;
}

double RandomHitProbability(std::size_t num_db, std::size_t num_positive, int k) {
  if (num_db == 0 || num_positive == 0 || k <= 0) return 0.0;
  const std::size_t kk = std::min<std::size_t>(static_cast<std::size_t>(k), num_db);
  const std::size_t neg = num_db - std::min(num_positive, num_db);
  if (neg < kk) return 1.0;
  // C(neg, K)/C(D, K) = Π_{i<K} (neg − i)/(D − i) = Π (1 − P/(D − i)).
  double log_ratio = 0.0;
  const double p = static_cast<double>(num_db - neg);
  if (kk <= 512) {
    for (std::size_t i = 0; i < kk; ++i) log_ratio += std::log1p(-p / (num_db - i));
  } else {
    const double d = static_cast<double>(num_db), n = static_cast<double>(neg);
    const double kd = static_cast<double>(kk);
    log_ratio =
        std::lgamma(n + 1) - std::lgamma(n - kd + 1) - std::lgamma(d + 1) + std::lgamma(d - kd + 1);
  }
  return -std::expm1(log_ratio);
}

double RandomRecallClosedForm(const GroundTruth& gt, int k) {
  if (gt.num_queries() == 0) return kNaN;
  std::map<std::size_t, double> cache;  // many queries share P
  double sum = 0.0;
  for (std::size_t q = 0; q < gt.num_queries(); ++q) {
    const std::size_t p = gt.Positives(q).size();
    auto it = cache.find(p);
    if (it == cache.end()) it = cache.emplace(p, RandomHitProbability(gt.num_db(), p, k)).first;
    sum += it->second;
  }
  return sum / gt.num_queries();
}

namespace {
// K distinct indices in [0, n) (Floyd's algorithm), shuffled into random order.
// Small K uses a linear scan instead of the hash set (K ≤ 32 is the common case and 5× faster).
void SampleDistinct(std::size_t n, std::size_t k, std::mt19937_64& rng, std::vector<int>& out,
                    std::unordered_set<int>& seen) {
  out.clear();
  const bool small = k <= 32;
  if (!small) seen.clear();
  auto contains = [&](int v) {
    return small ? std::find(out.begin(), out.end(), v) != out.end() : seen.count(v) > 0;
  };
  for (std::size_t j = n - k; j < n; ++j) {
    const int t = static_cast<int>(std::uniform_int_distribution<std::size_t>(0, j)(rng));
    const int pick = contains(t) ? static_cast<int>(j) : t;
    out.push_back(pick);
    if (!small) seen.insert(pick);
  }
  std::shuffle(out.begin(), out.end(), rng);
}
}  // namespace

MethodResult EvaluateRandomGuesser(const GroundTruth& gt, const EvalOptions& options,
                                   const RandomGuesserOptions& random_options) {
  options.Check();
  random_options.Check();
  MethodResult r;
  r.name = "Random guesser";
  r.is_random_guesser = true;
  r.num_queries = gt.num_queries();
  r.num_db = gt.num_db();
  r.num_queries_with_positive = gt.NumQueriesWithPositive();
  r.ks = options.ks;
  r.random.seed = random_options.seed;
  r.random.trials = random_options.trials;
  r.recall_denominator = options.recall_denominator;
  const std::size_t nq = gt.num_queries();
  for (int k : options.ks) {
    r.random.closed_form.push_back(RandomRecallClosedForm(gt, k));
    if (nq == 0 || gt.num_db() == 0) {
      r.random.monte_carlo.push_back(nq ? 0.0 : kNaN);
      r.random.standard_error.push_back(0.0);
      continue;
    }
    const std::size_t kk = std::min<std::size_t>(k, gt.num_db());
    // One stream per (seed, K, query): the result does not depend on the thread count.
    std::vector<std::size_t> query_hits(nq, 0);
#pragma omp parallel for schedule(dynamic, 64)
    for (std::int64_t qi = 0; qi < static_cast<std::int64_t>(nq); ++qi) {
      const std::size_t q = static_cast<std::size_t>(qi);
      const auto& pos = gt.Positives(q);
      if (pos.empty()) continue;
      std::seed_seq seq{static_cast<std::uint64_t>(random_options.seed),
                        static_cast<std::uint64_t>(k), static_cast<std::uint64_t>(q)};
      std::mt19937_64 rng(seq);
      std::vector<int> sample;
      std::unordered_set<int> seen;
      std::size_t qh = 0;
      const std::size_t n = gt.num_db();
      for (int t = 0; t < random_options.trials; ++t) {
        // Floyd's algorithm draws K distinct images; the trial stops at the first positive
        // (the hit indicator has the same distribution as drawing all K first).
        sample.clear();
        seen.clear();
        for (std::size_t j = n - kk; j < n; ++j) {
          int pick = static_cast<int>(std::uniform_int_distribution<std::size_t>(0, j)(rng));
          const bool taken = kk <= 32
                                 ? std::find(sample.begin(), sample.end(), pick) != sample.end()
                                 : seen.count(pick) > 0;
          if (taken) pick = static_cast<int>(j);
          if (std::binary_search(pos.begin(), pos.end(), pick)) {
            ++qh;
            break;
          }
          sample.push_back(pick);
          if (kk > 32) seen.insert(pick);
        }
      }
      query_hits[q] = qh;
    }
    std::size_t hits = 0;
    double var_sum = 0.0;  // Σ_q p̂_q (1 − p̂_q) / n
    for (std::size_t q = 0; q < nq; ++q) {
      hits += query_hits[q];
      const double ph = static_cast<double>(query_hits[q]) / random_options.trials;
      var_sum += ph * (1.0 - ph) / random_options.trials;
    }
    r.random.monte_carlo.push_back(static_cast<double>(hits) /
                                   (static_cast<double>(nq) * random_options.trials));
    r.random.standard_error.push_back(std::sqrt(var_sum) / nq);
  }
  r.recall_at_k = r.random.monte_carlo;
  for (std::size_t i = 0; i < r.ks.size(); ++i) {
    r.recall_at_k_with_positive.push_back(r.num_queries_with_positive
                                              ? r.recall_at_k[i] * static_cast<double>(nq) /
                                                    r.num_queries_with_positive
                                              : kNaN);
  }
  r.best.resize(nq);
  return r;
}

MethodRun MakeRandomRun(std::size_t num_db, std::size_t num_queries, int k, std::uint64_t seed) {
  if (k < 1) throw OptionError("eval: MakeRandomRun k must be >= 1");
  MethodRun run;
  run.name = "Random guesser";
  run.ranked.resize(num_queries);
  if (num_db == 0) return run;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> conf(0.0, 1.0);
  std::vector<int> sample;
  std::unordered_set<int> seen;
  const std::size_t kk = std::min<std::size_t>(k, num_db);
  for (std::size_t q = 0; q < num_queries; ++q) {
    SampleDistinct(num_db, kk, rng, sample, seen);
    std::vector<double> c(kk);
    for (double& v : c) v = conf(rng);
    std::sort(c.begin(), c.end(), std::greater<double>());
    for (std::size_t i = 0; i < kk; ++i) run.ranked[q].push_back({sample[i], c[i]});
  }
  return run;
}

MethodRun GateByReprojectionError(const MethodRun& run, double chi_px, const std::string& suffix) {
  if (run.best_reprojection_error_px.size() != run.ranked.size()) {
    throw Error("eval: gating method '" + run.name + "' needs one reprojection error per query");
  }
  MethodRun out = run;
  out.name += suffix;
  for (std::size_t q = 0; q < out.ranked.size(); ++q) {
    const double e = out.best_reprojection_error_px[q];
    if (!std::isfinite(e) || e > chi_px) out.ranked[q].clear();
  }
  return out;
}

nlohmann::json ToJson(const MethodResult& r) {
  nlohmann::json j;
  j["name"] = r.name;
  j["num_queries"] = r.num_queries;
  j["num_db"] = r.num_db;
  j["num_queries_with_positive"] = r.num_queries_with_positive;
  j["num_queries_with_prediction"] = r.num_queries_with_prediction;
  nlohmann::json rk = nlohmann::json::object();
  nlohmann::json rkp = nlohmann::json::object();
  for (std::size_t i = 0; i < r.ks.size(); ++i) {
    rk[std::to_string(r.ks[i])] = NumOrNull(r.recall_at_k[i]);
    rkp[std::to_string(r.ks[i])] = NumOrNull(r.recall_at_k_with_positive[i]);
  }
  j["recall_at_k"] = rk;
  j["recall_at_k_with_positive"] = rkp;
  j["recall_denominator"] = r.recall_denominator;
  j["average_precision"] = NumOrNull(r.average_precision);
  nlohmann::json pr = nlohmann::json::array();
  for (const PrPoint& p : r.pr) {
    pr.push_back({{"threshold", p.threshold},
                  {"precision", p.precision},
                  {"recall", NumOrNull(p.recall)},
                  {"accepted", p.accepted},
                  {"true_positives", p.true_positives}});
  }
  j["pr_curve"] = pr;
  if (r.has_filtered_precision) {
    j["filtered_precision"] = {{"chi_px", r.filtered.chi_px},
                               {"kept", r.filtered.kept},
                               {"kept_true", r.filtered.kept_true},
                               {"precision", NumOrNull(r.filtered.precision)}};
  }
  nlohmann::json timing = nlohmann::json::array();
  for (const StageTime& t : r.timing) {
    timing.push_back({{"stage", t.stage},
                      {"total_ms", t.total_ms},
                      {"ms_per_query", r.num_queries ? t.total_ms / r.num_queries : 0.0}});
  }
  j["timing"] = timing;
  j["total_ms_per_query"] = r.total_ms_per_query;
  if (r.is_random_guesser) {
    nlohmann::json rg;
    rg["seed"] = r.random.seed;
    rg["trials"] = r.random.trials;
    for (std::size_t i = 0; i < r.ks.size(); ++i) {
      const std::string k = std::to_string(r.ks[i]);
      rg["monte_carlo"][k] = NumOrNull(r.random.monte_carlo[i]);
      rg["standard_error"][k] = r.random.standard_error[i];
      rg["closed_form"][k] = NumOrNull(r.random.closed_form[i]);
    }
    j["random_guesser"] = rg;
  }
  return j;
}

nlohmann::json ToJson(const GroundTruth& gt) {
  return {{"radius_m", gt.radius_m()},
          {"num_queries", gt.num_queries()},
          {"num_db", gt.num_db()},
          {"num_queries_with_positive", gt.NumQueriesWithPositive()},
          {"num_positive_pairs", gt.NumPositivePairs()}};
}

std::string MethodSlug(const std::string& name) {
  std::string s;
  for (char c : name) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (std::isalnum(u)) {
      s += static_cast<char>(std::tolower(u));
    } else if (c == '-' || c == '.') {
      s += c;
    } else if (!s.empty() && s.back() != '_') {
      s += '_';
    }
  }
  while (!s.empty() && s.back() == '_') s.pop_back();
  return s.empty() ? "method" : s;
}

void WriteRecallCsv(const std::filesystem::path& path, const std::vector<MethodResult>& results) {
  std::string out = "method,k,recall,recall_with_positive,hits,num_queries\n";
  for (const MethodResult& r : results) {
    for (std::size_t i = 0; i < r.ks.size(); ++i) {
      const double hits = r.recall_at_k[i] * r.num_queries;
      out += CsvEscape(r.name) + "," + std::to_string(r.ks[i]) + "," +
             FormatDouble(r.recall_at_k[i]) + "," + FormatDouble(r.recall_at_k_with_positive[i]) +
             "," + FormatDouble(std::isfinite(hits) ? std::round(hits * 1e6) / 1e6 : hits) + "," +
             std::to_string(r.num_queries) + "\n";
    }
  }
  WriteFileAtomic(path, out);
}

void WritePrCsv(const std::filesystem::path& path, const MethodResult& result) {
  std::string out = "threshold,precision,recall,accepted,true_positives\n";
  for (const PrPoint& p : result.pr) {
    out += FormatDouble(p.threshold) + "," + FormatDouble(p.precision) + "," +
           FormatDouble(p.recall) + "," + std::to_string(p.accepted) + "," +
           std::to_string(p.true_positives) + "\n";
  }
  WriteFileAtomic(path, out);
}

void WriteTimingCsv(const std::filesystem::path& path, const std::vector<MethodResult>& results) {
  std::string out = "method,stage,total_ms,ms_per_query,num_queries\n";
  for (const MethodResult& r : results) {
    double total = 0.0;
    for (const StageTime& t : r.timing) {
      total += t.total_ms;
      out += CsvEscape(r.name) + "," + CsvEscape(t.stage) + "," + FormatDouble(t.total_ms) + "," +
             FormatDouble(r.num_queries ? t.total_ms / r.num_queries : 0.0) + "," +
             std::to_string(r.num_queries) + "\n";
    }
    out += CsvEscape(r.name) + ",total," + FormatDouble(total) + "," +
           FormatDouble(r.total_ms_per_query) + "," + std::to_string(r.num_queries) + "\n";
  }
  WriteFileAtomic(path, out);
}

void WriteBestMatchesCsv(const std::filesystem::path& path, const GroundTruth& gt,
                         const MethodResult& result) {
  std::string out = "query,db_index,confidence,is_true,reprojection_error_px,num_positives\n";
  for (std::size_t q = 0; q < result.best.size(); ++q) {
    const BestMatch& b = result.best[q];
    out += std::to_string(q) + "," + std::to_string(b.db_index) + "," +
           (b.db_index >= 0 ? FormatDouble(b.confidence) : "") + "," + (b.is_true ? "1" : "0") +
           "," +
           (std::isfinite(b.reprojection_error_px) ? FormatDouble(b.reprojection_error_px) : "") +
           "," + std::to_string(q < gt.num_queries() ? gt.Positives(q).size() : 0) + "\n";
  }
  WriteFileAtomic(path, out);
}

void WriteResultFiles(const std::filesystem::path& dir, const GroundTruth& gt,
                      const std::vector<MethodResult>& results, const nlohmann::json& extra) {
  std::filesystem::create_directories(dir);
  nlohmann::json j = extra.is_object() ? extra : nlohmann::json::object();
  j["schema"] = "underloc.bench.results/1";
  j["ground_truth"] = ToJson(gt);
  nlohmann::json methods = nlohmann::json::array();
  std::map<std::string, int> used;
  for (const MethodResult& r : results) {
    std::string slug = MethodSlug(r.name);
    if (used[slug]++) slug += "_" + std::to_string(used[slug]);
    nlohmann::json m = ToJson(r);
    m["slug"] = slug;
    m["pr_csv"] = "pr_" + slug + ".csv";
    m["best_csv"] = "best_" + slug + ".csv";
    methods.push_back(m);
    WritePrCsv(dir / ("pr_" + slug + ".csv"), r);
    WriteBestMatchesCsv(dir / ("best_" + slug + ".csv"), gt, r);
  }
  j["methods"] = methods;
  WriteRecallCsv(dir / "recall.csv", results);
  WriteTimingCsv(dir / "timing.csv", results);
  WriteJsonAtomic(dir / "results.json", j);
}

}  // namespace underloc::eval
