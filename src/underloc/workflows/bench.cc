#include "underloc/workflows/bench.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"
#include "underloc/core/thread_scope.h"
#include "underloc/core/version.h"
#include "underloc/datasets/utm.h"
#include "underloc/eval/footprint.h"
#include "underloc/report/bench_report.h"

namespace underloc::workflows {
namespace fs = std::filesystem;

void BenchOptions::Check() const {
  if (!(radius_m > 0) || !std::isfinite(radius_m)) throw OptionError("bench.radius_m must be > 0");
  if (ground_truth != "radius" && ground_truth != "footprint")
    throw OptionError("bench.ground_truth must be radius or footprint, got '" + ground_truth + "'");
  if (!(min_overlap > 0 && min_overlap <= 1))
    throw OptionError("bench.min_overlap must be in (0, 1]");
  if (!(footprint_hfov_deg >= 0 && footprint_hfov_deg < 180))
    throw OptionError("bench.footprint_hfov_deg must be in [0, 180)");
  if (!(footprint_aspect > 0)) throw OptionError("bench.footprint_aspect must be > 0");
  if (distance != "planar" && distance != "haversine")
    throw OptionError("bench.distance must be planar or haversine, got '" + distance + "'");
  if (similarity != "cosine" && similarity != "inverse_squared_l2")
    throw OptionError("bench.similarity must be cosine or inverse_squared_l2, got '" + similarity +
                      "'");
  Evaluation().Check();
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

eval::EvalOptions BenchOptions::Evaluation() const {
  eval::EvalOptions e;
  e.ks = ks;
  e.chi_px = query.registration.max_reprojection_error_px;
  e.recall_denominator = recall_denominator;
  e.pr_thresholds = pr_thresholds;
  e.pr_num_thresholds = pr_num_thresholds;
  e.pr_area = pr_area;
  e.top1 = top1;
  return e;
}

std::vector<std::string> BenchProtocolNames() {
  return {"underloc", "underloc-code", "underloc-paper", "vpr-eval"};
}

BenchOptions BenchProtocol(const std::string& name) {
  BenchOptions o;
  o.protocol = name;
  if (name == "underloc") return o;
  if (name == "underloc-code") {
    o.ks = {1, 5, 10, 20, 50, 75, 100};
    o.recall_denominator = "with_positive";
    o.distance = "haversine";
    o.similarity = "inverse_squared_l2";
    o.pr_thresholds = "linspace";
    o.pr_num_thresholds = 100;
    o.pr_area = "trapezoid";
    o.top1 = "argmax";
    o.trials = 10;
    o.index.preprocess.resize = "area";
    o.index.preprocess.max_long_side = 640;
    o.index.preprocess.max_short_side = 480;
    o.index.preprocess.allow_upscale = true;
    o.index.features.max_keypoints = 2048;
    o.query.top_k = 10;
    o.query.rerank_score = "matches";
    o.query.rerank_keypoints = 0;
    o.query.global_score_range = true;
    auto& r = o.query.registration;
    r.homography.method = "ransac";
    r.homography.threshold_px = 5.0;
    r.homography.min_inliers = 4;
    r.homography.restarts = 1;
    r.min_matches = 10;
    r.reprojection_over = "matches";
    r.reprojection_average = "mean";
    r.min_inlier_ratio = 0.0;
    r.max_reprojection_error_px = 10.0;
    return o;
  }
  if (name == "underloc-paper") {
    o.query.rerank_score = "inliers";
    o.query.registration.reprojection_over = "matches";
    o.query.registration.reprojection_average = "rmse";
    o.query.registration.max_reprojection_error_px = 10.0;
    return o;
  }
  if (name == "vpr-eval") {
    o.radius_m = 25.0;
    o.ks = {1, 5, 10, 20};
    o.recall_denominator = "all";
    return o;
  }
  std::string list;
  for (const auto& n : BenchProtocolNames()) list += (list.empty() ? "" : ", ") + n;
  throw OptionError("unknown benchmark protocol '" + name + "' (known: " + list + ")");
}

std::vector<ImageItem> SequenceItems(const datasets::Sequence& seq, bool with_position_only,
                                     std::vector<std::size_t>* source) {
  std::vector<ImageItem> items;
  for (std::size_t i = 0; i < seq.images.size(); ++i) {
    if (with_position_only && !seq.images[i].position) continue;
    items.push_back({seq.images[i].name, seq.images[i].path, seq.images[i].Nav()});
    if (source) source->push_back(i);
  }
  return items;
}

double BenchProtocolRadius(const std::string& name) {
  BenchProtocol(name);  // validates the name
  return name == "vpr-eval" ? 25.0 : 0.0;
}

namespace {

bool Has(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

eval::Point2 Xy(const datasets::SequenceImage& im) { return {im.position->x_m, im.position->y_m}; }

// The ranked lists of the hierarchical method: the winner first, then the other matched
// candidates by inliers (ties: better global rank), then the unmatched ones in global order.
eval::MethodRun RerankRun(const QueryRun& run, const std::string& name, bool by_matches) {
  eval::MethodRun m;
  m.name = name;
  auto score = [by_matches](const CandidateResult& c) {
    return static_cast<double>(by_matches ? c.registration.num_matches
                                          : c.registration.num_inliers);
  };
  double t_global = 0, t_match = 0, t_final = 0;
  for (const auto& r : run.results) {
    std::vector<eval::Candidate> list;
    double err = std::numeric_limits<double>::quiet_NaN();
    if (r.ok && r.best >= 0) {
      const auto& b = r.candidates[r.best];
      list.push_back({b.db, score(b)});
      if (b.registration.has_homography && b.registration.error.count > 0)
        err = b.registration.error.bidirectional_px;
      std::vector<const CandidateResult*> rest;
      for (std::size_t c = 0; c < r.candidates.size(); ++c)
        if (static_cast<int>(c) != r.best && r.candidates[c].verified)
          rest.push_back(&r.candidates[c]);
      std::stable_sort(rest.begin(), rest.end(),
                       [&](const auto* a, const auto* b) { return score(*a) > score(*b); });
      for (const auto* c : rest) list.push_back({c->db, score(*c)});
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

// 1 / ||a − b||² of unit vectors from their cosine (||a − b||² = 2 − 2 cos), the squared distance
// floored at 1e-12 so an identical pair stays finite.
double InverseSquaredL2(double cosine) { return 1.0 / std::max(1e-12, 2.0 - 2.0 * cosine); }

eval::MethodRun GlobalRun(const QueryRun& run, const std::string& name,
                          const std::string& similarity) {
  eval::MethodRun m;
  m.name = name;
  const bool inverse = similarity == "inverse_squared_l2";
  auto conf = [&](double cosine) { return inverse ? InverseSquaredL2(cosine) : cosine; };
  double t = 0;
  for (const auto& r : run.results) {
    std::vector<eval::Candidate> list;
    if (r.ok)
      for (const auto& c : r.candidates) list.push_back({c.db, conf(c.global_score)});
    if (r.ok && !r.candidates.empty()) {
      const double hi = list.front().confidence;
      m.score_max = m.score_max ? std::max(*m.score_max, hi) : hi;
      if (std::isfinite(r.global_score_min)) {
        const double lo = conf(r.global_score_min);
        m.score_min = m.score_min ? std::min(*m.score_min, lo) : lo;
      }
    }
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
      qf = ExtractFeatures(*extractor,
                           Preprocess(LoadImageBgr(queries[q].path), preprocess, queries[q].nav));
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

// Latitude/longitude of a sequence image from its UTM position (zone and origin of the sequence).
datasets::LatLon ImageLatLon(const datasets::Sequence& seq, const datasets::SequenceImage& im) {
  const auto zone = datasets::ParseUtmZone(seq.utm_zone);
  return datasets::UtmToLatLon(im.position->x_m + seq.origin_m[0],
                               im.position->y_m + seq.origin_m[1], zone);
}

// Ground truth under opt.distance, and a note when haversine had to fall back to 3-D.
eval::GroundTruth BuildGroundTruth(const datasets::Sequence& db, const datasets::Sequence& queries,
                                   const std::vector<std::size_t>& db_image,
                                   const std::vector<std::size_t>& query_image,
                                   const BenchOptions& opt, std::vector<std::string>* notes,
                                   std::string* used) {
  std::vector<eval::Point2> db_xy, q_xy;
  for (std::size_t i : db_image) db_xy.push_back(Xy(db.images[i]));
  for (std::size_t i : query_image) q_xy.push_back(Xy(queries.images[i]));
  if (opt.distance == "planar") {
    *used = "planar";
    return eval::GroundTruth::Build(db_xy, q_xy, opt.radius_m);
  }
  if (!db.utm_zone.empty() && db.utm_zone == queries.utm_zone) {
    std::vector<datasets::LatLon> dl, ql;
    for (std::size_t i : db_image) dl.push_back(ImageLatLon(db, db.images[i]));
    for (std::size_t i : query_image) ql.push_back(ImageLatLon(queries, queries.images[i]));
    *used = "haversine";
    // UTM scale (<= 0.1 % inside a zone) and sphere vs ellipsoid (<= 0.6 %) bound the planar
    // distance of every haversine positive by 2 % more.
    return eval::GroundTruth::Build(
        db_xy, q_xy, opt.radius_m, opt.radius_m * 1.02 + 0.01,
        [&](std::size_t d, std::size_t q) { return datasets::HaversineM(dl[d], ql[q]); });
  }
  notes->push_back("distance haversine needs both sequences in one UTM zone (db '" + db.utm_zone +
                   "', queries '" + queries.utm_zone +
                   "'): 3-D Euclidean distance used, as the authors' code does for a local frame");
  *used = "euclidean-3d";
  auto z = [](const datasets::SequenceImage& im) { return im.position->z_m.value_or(0.0); };
  return eval::GroundTruth::Build(db_xy, q_xy, opt.radius_m, opt.radius_m,
                                  [&](std::size_t d, std::size_t q) {
                                    const auto& a = db.images[db_image[d]];
                                    const auto& b = queries.images[query_image[q]];
                                    const double dx = a.position->x_m - b.position->x_m;
                                    const double dy = a.position->y_m - b.position->y_m;
                                    const double dz = z(a) - z(b);
                                    return std::sqrt(dx * dx + dy * dy + dz * dz);
                                  });
}

// Method name -> {K: headline recall}, for the side-by-side ground-truth comparison.
nlohmann::json RecallTable(const std::vector<eval::MethodResult>& results) {
  if (results.empty()) return nullptr;
  nlohmann::json j = nlohmann::json::object();
  for (const auto& r : results)
    for (std::size_t i = 0; i < r.ks.size(); ++i)
      j[r.name][std::to_string(r.ks[i])] = r.headline_recall()[i];
  return j;
}

// Positives per query and the random guesser's closed form: what the ground truth alone says.
nlohmann::json GroundTruthStats(const eval::GroundTruth& gt, const std::vector<int>& ks) {
  std::vector<std::size_t> counts;
  for (std::size_t q = 0; q < gt.num_queries(); ++q) counts.push_back(gt.Positives(q).size());
  std::sort(counts.begin(), counts.end());
  const double mean = gt.num_queries() ? static_cast<double>(gt.NumPositivePairs()) /
                                             static_cast<double>(gt.num_queries())
                                       : 0.0;
  nlohmann::json closed = nlohmann::json::object();
  for (int k : ks) closed[std::to_string(k)] = eval::RandomRecallClosedForm(gt, k);
  return {{"num_queries", gt.num_queries()},
          {"num_db", gt.num_db()},
          {"queries_with_positive", gt.NumQueriesWithPositive()},
          {"positive_pairs", gt.NumPositivePairs()},
          {"positives_per_query_mean", mean},
          {"positives_per_query_median", counts.empty() ? 0 : counts[counts.size() / 2]},
          {"positives_per_query_max", counts.empty() ? 0 : counts.back()},
          {"random_recall_closed_form", closed}};
}

// The footprint of every listed image, or nullopt with the reason counted in `missing`.
std::vector<std::optional<eval::Polygon>> Footprints(const datasets::Sequence& seq,
                                                     const std::vector<std::size_t>& images,
                                                     const BenchOptions& opt,
                                                     std::map<std::string, int>* missing) {
  std::optional<eval::PinholeIntrinsics> cam;
  if (seq.calibration && seq.calibration->fx > 0 && seq.calibration->width > 0 &&
      seq.calibration->height > 0) {
    const auto& c = *seq.calibration;
    cam = eval::PinholeIntrinsics{c.fx, c.fy, c.cx, c.cy, c.width, c.height};
  } else if (opt.footprint_hfov_deg > 0) {
    // A nominal sensor: only angles matter for the footprint.
    const int w = 1000, h = std::max(1, static_cast<int>(std::lround(1000 / opt.footprint_aspect)));
    const double f = (w / 2.0) / std::tan(opt.footprint_hfov_deg * 3.14159265358979323846 / 360);
    cam = eval::PinholeIntrinsics{f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h};
  }
  std::vector<std::optional<eval::Polygon>> out;
  for (std::size_t i : images) {
    const auto& im = seq.images[i];
    if (!cam) {
      ++(*missing)["no camera (calibration.yaml with image size, or --footprint-hfov)"];
      out.emplace_back();
      continue;
    }
    eval::FootprintPose pose;
    pose.x_m = im.position->x_m;
    pose.y_m = im.position->y_m;
    if (im.altitude_m) {
      pose.altitude_m = *im.altitude_m;
    } else if (!im.depth_m && im.position->z_m && *im.position->z_m > 0) {
      pose.altitude_m = *im.position->z_m;  // a frame with the seafloor at z = 0
    } else {
      ++(*missing)["no altitude"];
      out.emplace_back();
      continue;
    }
    if (im.heading_rad) {
      pose.R_world_camera = eval::NadirCameraRotation(*im.heading_rad, im.pitch_rad.value_or(0.0),
                                                      im.roll_rad.value_or(0.0));
    } else if (im.orientation_xyzw) {
      const auto& q = *im.orientation_xyzw;  // x, y, z, w
      const Eigen::Quaterniond quat(q[3], q[0], q[1], q[2]);
      if (!(quat.norm() > 0)) {
        ++(*missing)["no heading"];
        out.emplace_back();
        continue;
      }
      const Eigen::Matrix3d R = quat.normalized().toRotationMatrix();
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) pose.R_world_camera[r * 3 + c] = R(r, c);
    } else {
      ++(*missing)["no heading"];
      out.emplace_back();
      continue;
    }
    auto fp = eval::GroundFootprint(pose, *cam);
    if (!fp) ++(*missing)["camera does not look down at the seafloor"];
    out.push_back(std::move(fp));
  }
  return out;
}

}  // namespace

BenchGroundTruth MakeBenchGroundTruth(const datasets::Sequence& db,
                                      const datasets::Sequence& queries,
                                      const std::vector<std::size_t>& db_image,
                                      const std::vector<std::size_t>& query_image,
                                      const BenchOptions& opt) {
  BenchGroundTruth b;
  b.db_image = db_image;
  b.query_image = query_image;
  b.radius = BuildGroundTruth(db, queries, db_image, query_image, opt, &b.notes, &b.distance);
  b.gt = b.radius;
  b.kind = "radius";
  std::map<std::string, int> missing_db, missing_q;
  b.db_footprints = Footprints(db, db_image, opt, &missing_db);
  b.query_footprints = Footprints(queries, query_image, opt, &missing_q);
  if (opt.ground_truth != "footprint") return b;
  auto count = [](const auto& v) {
    return std::count_if(v.begin(), v.end(), [](const auto& f) { return f.has_value(); });
  };
  for (const auto* m : {&missing_db, &missing_q})
    for (const auto& [why, n] : *m)
      b.notes.push_back("footprint: " + std::to_string(n) + " " +
                        (m == &missing_db ? "database" : "query") + " images without one: " + why);
  if (count(b.db_footprints) == 0 || count(b.query_footprints) == 0) {
    b.notes.push_back(
        "footprint ground truth impossible (see the notes above): radius ground truth used");
    return b;
  }
  const auto f =
      eval::BuildFootprintGroundTruth(b.db_footprints, b.query_footprints, opt.min_overlap);
  b.gt = f.gt;
  b.kind = "footprint";
  double overlap_sum = 0;
  for (const auto& pr : f.pairs) overlap_sum += pr.overlap.overlap;
  b.footprint_info = {
      {"min_overlap", opt.min_overlap},
      {"db_with_footprint", count(b.db_footprints)},
      {"queries_with_footprint", count(b.query_footprints)},
      {"positive_pairs", f.pairs.size()},
      {"mean_overlap_of_positives", f.pairs.empty() ? 0.0 : overlap_sum / f.pairs.size()},
      {"radius_positive_pairs", b.radius.NumPositivePairs()},
      {"radius_queries_with_positive", b.radius.NumQueriesWithPositive()}};
  return b;
}

void WriteGroundTruthCsv(const fs::path& path, const BenchGroundTruth& b,
                         const datasets::Sequence& db, const datasets::Sequence& queries) {
  std::ostringstream csv;
  csv.precision(6);
  csv << "query,db,query_name,db_name,distance_m,overlap,iou\n";
  for (std::size_t q = 0; q < b.gt.num_queries(); ++q) {
    const auto& qi = queries.images[b.query_image[q]];
    for (int d : b.gt.Positives(q)) {
      const auto& di = db.images[b.db_image[d]];
      const double dx = di.position->x_m - qi.position->x_m;
      const double dy = di.position->y_m - qi.position->y_m;
      csv << q << ',' << d << ',' << CsvEscape(qi.name) << ',' << CsvEscape(di.name) << ','
          << std::sqrt(dx * dx + dy * dy) << ',';
      if (b.query_footprints[q] && b.db_footprints[d]) {
        const auto ov = eval::Overlap(*b.query_footprints[q], *b.db_footprints[d]);
        csv << ov.overlap << ',' << ov.iou;
      } else {
        csv << ',';
      }
      csv << '\n';
    }
  }
  WriteFileAtomic(path, csv.str());
}

BenchOutcome RunBench(const datasets::Sequence& db, const datasets::Sequence& queries,
                      const fs::path& out, const BenchOptions& opt, const std::string& title) {
  opt.Check();
  BenchOutcome o;
  std::vector<std::size_t> db_src, q_src;
  const auto db_items = SequenceItems(db, true, &db_src);
  const auto q_items = SequenceItems(queries, true, &q_src);
  if (db_items.empty())
    throw Error("bench: no database image has a position (" + db.root.string() + ")");
  if (q_items.empty())
    throw Error("bench: no query image has a position (" + queries.root.string() + ")");

  // Methods that need pixels cannot run on positions-only sequences.
  std::vector<std::string> methods;
  for (const auto& m : opt.methods) {
    if (m != "random" && (db.positions_only || queries.positions_only)) {
      o.skipped.push_back(m);
      o.notes.push_back(m + " skipped: it needs images and " +
                        (db.positions_only ? db.name : queries.name) +
                        " is positions-only (import it with its images to run it)");
      continue;
    }
    methods.push_back(m);
  }
  const bool need_index =
      std::any_of(methods.begin(), methods.end(), [](const auto& m) { return m != "random"; });

  IndexOptions io = opt.index;
  io.quiet = opt.quiet;
  if (db.calibration && db.calibration->HasDistortion()) io.preprocess.calibration = db.calibration;
  std::optional<Index> index_holder;
  IndexSummary isum;
  if (need_index) {
    isum = BuildIndex(db_items, out / "index", io);
    index_holder.emplace(Index::Open(out / "index"));
    std::map<std::string, std::size_t> by_key;
    for (std::size_t i = 0; i < db_items.size(); ++i) by_key[db_items[i].key] = db_src[i];
    for (int i = 0; i < index_holder->size(); ++i)
      o.db_image.push_back(by_key.at(index_holder->key(i)));
  } else {
    o.db_image = db_src;
  }
  std::vector<eval::Point2> db_xy, q_xy;
  for (std::size_t i : o.db_image) db_xy.push_back(Xy(db.images[i]));
  for (std::size_t i = 0; i < q_items.size(); ++i) {
    o.query_image.push_back(q_src[i]);
    q_xy.push_back(Xy(queries.images[q_src[i]]));
  }
  BenchGroundTruth bgt = MakeBenchGroundTruth(db, queries, o.db_image, o.query_image, opt);
  o.ground_truth = bgt.gt;
  o.ground_truth_used = bgt.kind;
  o.notes.insert(o.notes.end(), bgt.notes.begin(), bgt.notes.end());
  const eval::GroundTruth& radius_gt = bgt.radius;
  const std::string& distance_used = bgt.distance;
  const nlohmann::json& footprint_info = bgt.footprint_info;
  fs::create_directories(out);
  WriteGroundTruthCsv(out / "ground_truth.csv", bgt, db, queries);

  QueryOptions qo = opt.query;
  qo.quiet = opt.quiet;
  qo.retrieve_k = std::max(qo.top_k, *std::max_element(opt.ks.begin(), opt.ks.end()));
  if (queries.calibration && queries.calibration->HasDistortion())
    qo.calibration = queries.calibration;  // queries undistorted with their own camera's
  const eval::EvalOptions eo = opt.Evaluation();
  const bool by_matches = qo.rerank_score == "matches";
  // Full-matrix score range of the rerank: pairs it did not match count as −1 (the authors'
  // matrices), the highest listed score over the queries with a positive.
  auto with_rerank_range = [&](eval::MethodRun run, int num_db) {
    double hi = -1.0;
    bool unlisted = num_db > qo.top_k;
    for (std::size_t q = 0; q < run.ranked.size(); ++q) {
      if (o.ground_truth.Positives(q).empty()) {
        unlisted = true;
        continue;
      }
      for (const auto& c : run.ranked[q]) hi = std::max(hi, c.confidence);
    }
    if (unlisted) run.score_min = -1.0;
    run.score_max = hi;
    return run;
  };
  std::vector<eval::MethodRun> runs;  // evaluated at the end, under each ground truth
  // The hierarchical methods of one global descriptor's run, in the order of the methods.
  auto evaluate_run = [&](const QueryRun& run, const std::string& suffix, int num_db) {
    for (const auto& m : methods) {
      const auto colon = m.find(':');
      const std::string base = m.substr(0, colon);
      const std::string g = colon == std::string::npos ? "" : m.substr(colon);
      if (g != suffix) continue;
      if (base == "global") runs.push_back(GlobalRun(run, m, opt.similarity));
      if (base == "rerank")
        runs.push_back(with_rerank_range(RerankRun(run, m, by_matches), num_db));
      if (base == "rerank_gate")
        runs.push_back(
            with_rerank_range(eval::GateByReprojectionError(
                                  RerankRun(run, "rerank" + g, by_matches), eo.chi_px, "_gate"),
                              num_db));
    }
  };
  if (need_index) {
    const Index& index = *index_holder;
    o.query_run = RunQueries(index, q_items, qo);
    WriteQueryOutputs(index, o.query_run, qo, out / "query");
    evaluate_run(o.query_run, "", index.size());
    // Methods of other global descriptors ("global:NAME"): one index and query run each.
    std::vector<std::string> other_globals;
    for (const auto& m : methods) {
      const auto colon = m.find(':');
      if (colon == std::string::npos) continue;
      const std::string g = m.substr(colon + 1);
      if (std::find(other_globals.begin(), other_globals.end(), g) == other_globals.end())
        other_globals.push_back(g);
    }
    for (const auto& g : other_globals) {
      if (g == io.global.type) {
        evaluate_run(o.query_run, ":" + g, index.size());  // the primary under its own name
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
      evaluate_run(grun, ":" + g, gindex.size());
    }
  }
  if (Has(methods, "bruteforce")) {
    const Index& index = *index_holder;
    const long long pairs = static_cast<long long>(q_items.size()) * index.size();
    if (pairs <= opt.max_pairs) {
      runs.push_back(BruteForceRun(index, q_items, qo, opt.quiet));
    } else {
      o.notes.push_back("bruteforce skipped: " + std::to_string(pairs) + " pairs > --max-pairs " +
                        std::to_string(opt.max_pairs));
    }
  }
  for (const auto& run : runs) {
    o.results.push_back(eval::EvaluateMethod(o.ground_truth, run, eo));
    if (o.ground_truth_used == "footprint")
      o.results_under_radius.push_back(eval::EvaluateMethod(radius_gt, run, eo));
  }
  if (Has(methods, "random")) {
    eval::RandomGuesserOptions ro;
    ro.trials = opt.trials;
    ro.seed = opt.seed;
    o.results.push_back(eval::EvaluateRandomGuesser(o.ground_truth, eo, ro));
    if (o.ground_truth_used == "footprint")
      o.results_under_radius.push_back(eval::EvaluateRandomGuesser(radius_gt, eo, ro));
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
  nlohmann::json extra = {
      {"underloc_version", Version()},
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
          {"positions_only", db.positions_only},
          {"indexed", index_holder ? index_holder->size() : 0}}},
        {"queries",
         {{"name", queries.name},
          {"root", queries.root.string()},
          {"format", queries.format},
          {"images", queries.images.size()},
          {"with_position", q_items.size()},
          {"positions_only", queries.positions_only},
          {"failed", failed_queries}}}}},
      {"protocol",
       {{"name", opt.protocol},
        {"distance", distance_used},
        {"radius_m", opt.radius_m},
        {"ks", opt.ks},
        {"recall_denominator", opt.recall_denominator},
        {"similarity", opt.similarity},
        {"pr_thresholds", opt.pr_thresholds},
        {"pr_num_thresholds", opt.pr_num_thresholds},
        {"pr_area", opt.pr_area},
        {"top1", opt.top1},
        {"rerank_score", qo.rerank_score},
        {"random_trials", opt.trials}}},
      {"ground_truth_kind", o.ground_truth_used},
      {"ground_truth_stats", GroundTruthStats(o.ground_truth, opt.ks)},
      {"footprint", footprint_info},
      {"recall_under_radius", RecallTable(o.results_under_radius)},
      {"configuration",
       {{"index_producer",
         index_holder ? index_holder->manifest().at("producer") : nlohmann::json(nullptr)},
        {"query", qo.ToJson()},
        {"methods", opt.methods},
        {"skipped_methods", o.skipped},
        {"max_pairs", opt.max_pairs},
        {"trials", opt.trials}}},
      {"index_summary", index_holder ? isum.ToJson() : nlohmann::json(nullptr)},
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
  in.map_method = Has(methods, "rerank") ? "rerank" : "";
  in.extra = extra;
  in.hardware = report::DescribeMachine() + ", CPU only";
  if (o.ground_truth_used == "footprint") {
    std::ostringstream label, alt;
    label << "footprint overlap >= " << opt.min_overlap << " of the smaller footprint";
    alt << "the radius ground truth (" << opt.radius_m << " m, " << distance_used << ")";
    in.ground_truth_label = label.str();
    in.results_alt = o.results_under_radius;
    in.alt_label = alt.str();
  }
  report::WriteBenchReport(out, in);
  return o;
}

std::vector<VisitPair> RunMultiVisitBench(const std::vector<datasets::Sequence>& visits,
                                          const fs::path& out, const BenchOptions& opt) {
  if (visits.size() < 2) throw OptionError("bench: --visits needs at least two sequences");
  opt.Check();
  std::vector<VisitPair> pairs;
  fs::create_directories(out);
  for (std::size_t j = 1; j < visits.size(); ++j) {
    for (std::size_t i = 0; i < j; ++i) {
      const fs::path dir = out / ("v" + std::to_string(i + 1) + "_vs_v" + std::to_string(j + 1));
      // One index per database visit: the pair's index folder points at it, so BuildIndex finds
      // the artefacts of the previous pair with the same database and skips every stage.
      const fs::path shared = out / ("index-v" + std::to_string(i + 1));
      fs::create_directories(shared);
      fs::create_directories(dir);
      std::error_code ec;
      if (!fs::is_symlink(dir / "index")) {
        fs::remove_all(dir / "index", ec);
        fs::create_directory_symlink(fs::absolute(shared), dir / "index");
      }
      VisitPair p;
      p.db = static_cast<int>(i);
      p.query = static_cast<int>(j);
      p.outcome =
          RunBench(visits[i], visits[j], dir, opt, visits[i].name + " (DB) vs " + visits[j].name);
      pairs.push_back(std::move(p));
    }
  }
  // Matrices: method -> K -> [query visit][db visit].
  nlohmann::json j = {{"visits", nlohmann::json::array()}, {"pairs", nlohmann::json::array()}};
  for (const auto& v : visits) j["visits"].push_back({{"name", v.name}, {"root", v.root.string()}});
  std::vector<std::string> methods;
  for (const auto& p : pairs) {
    nlohmann::json pj = {{"db", p.db}, {"query", p.query}, {"recall", nlohmann::json::object()}};
    for (const auto& r : p.outcome.results) {
      if (std::find(methods.begin(), methods.end(), r.name) == methods.end())
        methods.push_back(r.name);
      for (std::size_t k = 0; k < r.ks.size(); ++k)
        pj["recall"][r.name][std::to_string(r.ks[k])] = r.headline_recall()[k];
    }
    j["pairs"].push_back(pj);
  }
  std::ostringstream md;
  md << "# Every later visit against every earlier one\n\n";
  for (std::size_t v = 0; v < visits.size(); ++v)
    md << "- v" << v + 1 << ": " << visits[v].name << " (" << visits[v].images.size()
       << " images)\n";
  md << "\nRecall@K (" << opt.recall_denominator << " queries in the denominator, ground truth "
     << opt.ground_truth
     << "); rows: query visit, columns: database visit. Each pair's full report "
     << "is in `v<db>_vs_v<query>/report.md`.\n";
  char buf[32];
  for (const auto& m : methods) {
    for (int k : opt.ks) {
      md << "\n### " << m << ", R@" << k << "\n\n| query \\ db |";
      for (std::size_t c = 0; c + 1 < visits.size(); ++c) md << " v" << c + 1 << " |";
      md << "\n|---|";
      for (std::size_t c = 0; c + 1 < visits.size(); ++c) md << "---:|";
      md << "\n";
      for (std::size_t r = 1; r < visits.size(); ++r) {
        md << "| v" << r + 1 << " |";
        for (std::size_t c = 0; c + 1 < visits.size(); ++c) {
          std::string cell = " ";
          for (const auto& pj : j["pairs"])
            if (pj["db"] == c && pj["query"] == r && pj["recall"].contains(m)) {
              std::snprintf(buf, sizeof buf, "%.1f",
                            100 * pj["recall"][m][std::to_string(k)].get<double>());
              cell = buf;
            }
          md << ' ' << cell << " |";
        }
        md << "\n";
      }
    }
  }
  WriteJsonAtomic(out / "visits.json", j);
  WriteFileAtomic(out / "visits.md", md.str());
  return pairs;
}

}  // namespace underloc::workflows
