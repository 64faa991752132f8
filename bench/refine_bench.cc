// Final-registration accuracy and cost on a simulated two-visit survey, against the exact
// homographies: the same index queried with the refinement steps switched on one at a time.
//
//   build/bench/bench_refine [preset] [seed] [images_per_visit] [size_m] [threads] [out_dir]
//                            [ecc_epsilon] [ecc_iterations] [ecc_levels]
//   build/bench/bench_refine preset seed images_per_visit size_m threads out_dir
//   '{"ecc_highpass_sigma": 2}' ['{"contrast": "auto"}']
//
// The second form takes RefineOptions fields as JSON (RefineOptions::FromJson over the defaults)
// instead of the three ECC numbers, and compares two rows: features only, and those options. A
// second JSON argument after it sets PreprocessOptions fields of the index (and so of the queries),
// e.g. '{}' '{"contrast": "auto"}', and a third one simulator options over the preset's
// (simulate::ApplyYaml), e.g. '{}' '{}' '{"optics": {"enabled": false}}'.
//
// Prints one row per configuration: queries accepted, how many of those are correct (corner error
// < 10 px), corner error median / p90 of all accepted, how many were refined / used the fallback,
// and the mean time per query of the final registration (verify stage) and of the refinement;
// then, for every configuration after the first, the pairs (the same query and database image
// accepted by both) it left with a larger corner error than the first did, and the largest
// increase: what "the refinement never makes a registration worse" is checked against; and the
// median of the first row's corner error over its predicted one (RegistrationResult::
// predicted_corner_error_px), on those pairs and on all: below 1, the features were luckier than
// their inliers let one expect. The compared pairs are written to OUT/pairs.csv, one row per pair
// and configuration after the first (corner errors of both rows, the first row's predicted corner
// error, and the refinement's NCC and inlier errors before and after), for bench/refine_worse.py.
// The simulator's images are at the working size (640 x 480), so the corner errors (original
// pixels) and the predictions (working pixels) are in the same pixels.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "underloc/core/fs.h"
#include "underloc/geometry/homography.h"
#include "underloc/pipeline/query.h"
#include "underloc/simulate/simulator.h"
#include "underloc/simulate/truth.h"

namespace fs = std::filesystem;
using namespace underloc;

namespace {
// `s` as one CSV field: in double quotes, its own double quotes doubled (a JSON configuration).
std::string CsvQuoted(const std::string& s) {
  std::string out = "\"";
  for (char ch : s) out += ch == '"' ? std::string("\"\"") : std::string(1, ch);
  return out + '"';
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5))];
}
}  // namespace

int main(int argc, char** argv) {
  const std::string preset = argc > 1 ? argv[1] : "default";
  const int seed = argc > 2 ? std::atoi(argv[2]) : 1;
  const int per_visit = argc > 3 ? std::atoi(argv[3]) : 40;
  const double size_m = argc > 4 ? std::atof(argv[4]) : 8;
  const int threads = argc > 5 ? std::atoi(argv[5]) : 2;
  const fs::path out = argc > 6 ? fs::path(argv[6]) : fs::path("refine-bench");
  RefineOptions refine;  // the defaults, but for the settings given
  const bool given = argc > 7 && argv[7][0] == '{';
  if (given) {
    refine = RefineOptions::FromJson(nlohmann::json::parse(argv[7]));  // missing keys: defaults
  } else {
    if (argc > 7) refine.ecc.epsilon = std::atof(argv[7]);
    if (argc > 8) refine.ecc.iterations = std::atoi(argv[8]);
    if (argc > 9) refine.ecc.levels = std::atoi(argv[9]);
  }
  refine.Check();
  IndexOptions io;
  if (given && argc > 8)
    io.preprocess = PreprocessOptions::FromJson(nlohmann::json::parse(argv[8]));
  simulate::SimulatorOptions so = simulate::PresetOptions(preset);
  if (given && argc > 9) simulate::ApplyYaml(so, argv[9], "the third JSON argument");
  so.seed = seed;
  so.site.size_m = size_m;
  so.site.images_per_visit = per_visit;
  const fs::path survey = out / "survey";
  fs::remove_all(out);
  simulate::Simulate(so, survey);
  const auto truth = simulate::LoadSurveyTruth(survey);
  io.quiet = true;
  io.threads = threads;
  BuildIndex(ImageItemsFromFolder(survey / "visit_1" / "rgb_0"), out / "index", io);
  const Index index = Index::Open(out / "index");
  const auto queries = ImageItemsFromFolder(survey / "visit_2" / "rgb_0");

  struct Config {
    const char* name;
    bool full;
    const char* photometric;
    const char* fallback;
  };
  std::vector<Config> configs = {{"features only", false, "none", "none"},
                                 {"+ full resolution", true, "none", "none"},
                                 {"+ ECC", true, "ecc", "none"},
                                 {"+ ECC + asift fallback", true, "ecc", "asift"}};
  if (given)
    configs = {
        configs[0],
        {argv[7], refine.full_resolution, refine.photometric.c_str(), refine.fallback.c_str()}};
  std::printf(
      "| %s seed %d, %zu queries | accepted | correct | corner median / p90 px | refined | "
      "fallback used | final registration ms/query | refinement ms/query |\n",
      preset.c_str(), seed, queries.size());
  std::printf("|---|---|---|---|---|---|---|---|\n");
  // Query -> the first row's database image, corner error and its predicted corner error.
  struct First {
    int db;
    double error, predicted;
  };
  std::map<std::string, First> first;
  std::ostringstream pairs;
  pairs << std::setprecision(10);
  pairs
      << "config,query,db,error_first_px,predicted_first_px,error_px,refined,ncc_before,ncc_after,"
         "inlier_error_before_px,inlier_error_after_px,corner_shift_px,ecc_iterations_made,ecc_"
         "converged,ecc_robust_kept,ecc_robust_excluded\n";
  for (std::size_t ci = 0; ci < configs.size(); ++ci) {
    const Config& c = configs[ci];
    int worse = 0, same_pairs = 0;
    double worst = 0, worst_before = 0;
    // The first row's corner error over its prediction, of the pairs made worse and of all.
    std::vector<double> luck_worse, luck_all;
    QueryOptions qo;
    qo.quiet = true;
    qo.threads = threads;
    qo.parallel = "within";  // latency: one query at a time on all threads
    qo.registration.refine = refine;
    qo.registration.refine.full_resolution = c.full;
    qo.registration.refine.photometric = c.photometric;
    qo.registration.refine.fallback = c.fallback;
    const QueryRun run = RunQueries(index, queries, qo);
    std::vector<double> err;
    int accepted = 0, correct = 0, refined = 0, fallback = 0;
    std::map<std::string, int> reasons;
    double verify_ms = 0, refine_ms = 0;
    for (const auto& r : run.results) {
      verify_ms += r.times.verify_ms;
      if (!r.ok || r.best < 0) continue;
      const auto& reg = r.candidates[r.best].registration;
      refine_ms += reg.refinement.ms;
      if (!r.accepted()) continue;
      ++accepted;
      refined += reg.refinement.refined;
      fallback += reg.refinement.fallback_applied;
      // Why the photometric step was refused or failed, without the numbers: a tally per reason.
      if (!reg.refinement.refined && !reg.refinement.note.empty()) {
        std::string why = reg.refinement.note;
        why = why.substr(0, why.find_first_of("0123456789"));
        ++reasons[why];
      }
      const cv::Matx33d Ht = simulate::TrueHomography(truth, r.query.path.string(),
                                                      index.path(r.candidates[r.best].db));
      const double e = MeanCornerError(reg.H, Ht, truth.image_size.width, truth.image_size.height);
      correct += e < 10;
      err.push_back(e);
      const std::string key = r.query.path.string();
      if (ci == 0) {
        first[key] = {r.candidates[r.best].db, e, reg.predicted_corner_error_px};
      } else if (auto it = first.find(key);
                 it != first.end() && it->second.db == r.candidates[r.best].db) {
        ++same_pairs;
        const auto& rf = reg.refinement;
        pairs << CsvQuoted(c.name) << ',' << key << ',' << index.path(r.candidates[r.best].db)
              << ',' << it->second.error << ',' << it->second.predicted << ',' << e << ','
              << rf.refined << ',' << rf.ncc_before << ',' << rf.ncc_after << ','
              << rf.error_before_px << ',' << rf.error_after_px << ',' << rf.corner_shift_px << ','
              << rf.ecc_iterations_made << ',' << rf.ecc_converged << ',' << rf.ecc_robust_kept
              << ',' << rf.ecc_robust_excluded << '\n';
        const double luck = it->second.error / it->second.predicted;
        if (std::isfinite(luck)) luck_all.push_back(luck);
        // Increases below 0.001 px are rounding, not a worse registration.
        if (e > it->second.error + 1e-3) {
          ++worse;
          if (std::isfinite(luck)) luck_worse.push_back(luck);
          if (e - it->second.error > worst) {
            worst = e - it->second.error;
            worst_before = it->second.error;
          }
        }
      }
    }
    const double n = std::max<std::size_t>(1, run.results.size());
    std::printf("| %s | %d | %d | %.3f / %.3f | %d | %d | %.1f | %.1f |\n", c.name, accepted,
                correct, Quantile(err, 0.5), Quantile(err, 0.9), refined, fallback, verify_ms / n,
                refine_ms / n);
    for (const auto& [why, count] : reasons)
      std::printf("    not refined (%d): %s\n", count, why.c_str());
    if (ci > 0) {
      std::printf("    worse than \"%s\" on %d of %d pairs", configs[0].name, worse, same_pairs);
      if (worse > 0) std::printf(", most by %f px (from %f px)", worst, worst_before);
      std::printf("\n");
      // How lucky the first row was on the pairs made worse: its corner error over the one its
      // inliers predict (PredictedCornerError), median, against all compared pairs.
      std::printf("    \"%s\" corner error / predicted, median: ", configs[0].name);
      if (!luck_worse.empty())
        std::printf("%.3f on the pairs made worse, ", Quantile(luck_worse, 0.5));
      std::printf("%.3f on all\n", Quantile(luck_all, 0.5));
    }
    std::fflush(stdout);
  }
  WriteFileAtomic(out / "pairs.csv", pairs.str());
  return 0;
}
