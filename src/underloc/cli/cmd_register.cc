// `underloc register A B`: register two images, print the result.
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
  RegisterOptions options;
};

int Run(RegisterArgs& a) {
  const auto reg = RegisterImages(LoadImageBgr(a.first), LoadImageBgr(a.second), a.options);
  const auto& r = reg.detail;
  nlohmann::json j = r.ToJson();
  j["first"] = a.first;
  j["second"] = a.second;
  j["features"] = reg.features;
  j["matcher"] = reg.matcher;
  j["num_keypoints"] = {reg.num_keypoints_first, reg.num_keypoints_second};
  j["reprojection_error_over"] = a.options.registration.reprojection_over;
  j["chi_px"] = a.options.registration.max_reprojection_error_px;
  j["convention"] =
      "H maps a pixel (x, y, 1) of the first image to the second, original pixels, pixel centres "
      "at integer coordinates; errors in working-resolution pixels";
  j["timing_ms"] = {{"extract_both", reg.extract_ms},
                    {"match_and_verify", reg.match_ms},
                    {"refine", reg.refine_ms}};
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
                       app.add_option("--threads", a->options.threads,
                                      "Threads for matching and the MAGSAC++ restarts (the "
                                      "result does not depend on it)")
                           ->default_val(a->options.threads)
                           ->check(CLI::Range(1, 1024));
                       AddPreprocessFlags(app, a->options.preprocess);
                       AddFeatureFlags(app, a->options.features);
                       AddMatcherFlags(app, a->options.matcher);
                       AddRegistrationFlags(app, a->options.registration);
                       return [a]() { return Run(*a); };
                     });

}  // namespace
}  // namespace underloc::cli
