// `underloc register A B`: register two images, print the result.
#include <omp.h>
#include <spdlog/spdlog.h>

#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/cli/flags.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"

namespace underloc::cli {
namespace {

struct RegisterArgs {
  std::string first, second, out;
  bool json = false;
  int threads = 2;
  PreprocessOptions preprocess;
  FeatureOptions features;
  MatcherOptions matcher;
  RegistrationOptions registration;
};

int Run(RegisterArgs& a) {
  a.preprocess.Check();
  a.registration.Check();
  auto extractor = CreateFeatureExtractor(a.features);
  MatcherOptions mo = a.matcher;
  if (mo.model_dir.empty()) mo.model_dir = a.features.model_dir;
  mo.threads = a.threads;  // matching and MAGSAC++ restarts; results do not depend on it
  a.registration.homography.threads = a.threads;
  omp_set_num_threads(a.threads);  // and OpenBLAS's team outside those loops
  auto matcher = CreateMatcher(mo);
  Stopwatch sw;
  const auto f1 = extractor->Extract(Preprocess(LoadImageBgr(a.first), a.preprocess));
  const auto f2 = extractor->Extract(Preprocess(LoadImageBgr(a.second), a.preprocess));
  const double extract_ms = sw.ElapsedMs();
  sw.Reset();
  const auto r = RegisterFeatures(f1, f2, *matcher, a.registration);
  nlohmann::json j = r.ToJson();
  j["first"] = a.first;
  j["second"] = a.second;
  j["features"] = extractor->Name();
  j["matcher"] = matcher->Name();
  j["num_keypoints"] = {f1.size(), f2.size()};
  j["reprojection_error_over"] = a.registration.reprojection_over;
  j["chi_px"] = a.registration.max_reprojection_error_px;
  j["convention"] =
      "H maps a pixel (x, y, 1) of the first image to the second, original pixels, pixel centres "
      "at "
      "integer coordinates; errors in working-resolution pixels";
  j["timing_ms"] = {{"extract_both", extract_ms}, {"match_and_verify", sw.ElapsedMs()}};
  if (!a.out.empty()) WriteJsonAtomic(a.out, j);
  if (a.json) {
    std::cout << j.dump(2) << "\n";
  } else {
    std::cout << (r.accepted ? "accepted" : "rejected") << ": " << r.num_inliers << " inliers of "
              << r.num_matches << " matches";
    if (r.has_homography) std::cout << ", reprojection error " << r.error.bidirectional_px << " px";
    if (!r.accepted) std::cout << " (" << r.reason << ")";
    std::cout << "\n";
  }
  return 0;
}

CommandRegistrar reg("register", "Register two images: homography from the first to the second",
                     [](CLI::App& app) {
                       auto a = std::make_shared<RegisterArgs>();
                       app.add_option("first", a->first, "First image (H maps its pixels...)")
                           ->required()
                           ->check(CLI::ExistingFile);
                       app.add_option("second", a->second, "...to this second image")
                           ->required()
                           ->check(CLI::ExistingFile);
                       app.add_flag("--json", a->json, "Print one JSON object");
                       app.add_option("--out", a->out, "Also write the JSON to this file");
                       app.add_option("--threads", a->threads,
                                      "Threads for matching and the MAGSAC++ restarts (the "
                                      "result does not depend on it)")
                           ->default_val(2)
                           ->check(CLI::Range(1, 1024));
                       AddPreprocessFlags(app, a->preprocess);
                       AddFeatureFlags(app, a->features);
                       AddMatcherFlags(app, a->matcher);
                       AddRegistrationFlags(app, a->registration);
                       return [a]() { return Run(*a); };
                     });

}  // namespace
}  // namespace underloc::cli
