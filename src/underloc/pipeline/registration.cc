#include "underloc/pipeline/registration.h"

#include <cmath>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"
#include "underloc/core/progress.h"
#include "underloc/core/thread_scope.h"

namespace underloc {

void RegistrationOptions::Check() const {
  homography.Check();
  if (!(max_reprojection_error_px > 0))
    throw OptionError("registration.max_reprojection_error_px must be > 0");
  if (!(min_inlier_ratio >= 0 && min_inlier_ratio < 1))
    throw OptionError("registration.min_inlier_ratio must be in [0, 1)");
  if (reprojection_over != "inliers" && reprojection_over != "matches")
    throw OptionError("registration.reprojection_over must be inliers or matches, got '" +
                      reprojection_over + "'");
  if (reprojection_average != "rmse" && reprojection_average != "mean")
    throw OptionError("registration.reprojection_average must be rmse or mean, got '" +
                      reprojection_average + "'");
  if (min_matches < 0) throw OptionError("registration.min_matches must be >= 0");
}

nlohmann::json RegistrationOptions::ToJson() const {
  return {{"homography", homography.ToJson()},
          {"max_reprojection_error_px", max_reprojection_error_px},
          {"reprojection_over", reprojection_over},
          {"reprojection_average", reprojection_average},
          {"min_matches", min_matches},
          {"min_inlier_ratio", min_inlier_ratio}};
}

RegistrationOptions RegistrationOptions::FromJson(const nlohmann::json& j) {
  RegistrationOptions o;
  const JsonFields f(j, "registration");
  if (const auto* v = f.Find("homography")) o.homography = HomographyOptions::FromJson(*v);
  f.Get("max_reprojection_error_px", o.max_reprojection_error_px);
  f.Get("reprojection_over", o.reprojection_over);
  f.Get("reprojection_average", o.reprojection_average);
  f.Get("min_matches", o.min_matches);
  f.Get("min_inlier_ratio", o.min_inlier_ratio);
  o.Check();
  return o;
}

void RegisterOptions::Check() const {
  preprocess.Check();
  features.Check();
  matcher.Check();
  registration.Check();
  if (threads < 1 || threads > 1024) throw OptionError("register.threads must be in [1, 1024]");
}

nlohmann::json RegisterOptions::ToJson() const {
  return {{"preprocess", preprocess.ToJson()},
          {"features", features.ToJson()},
          {"matcher", matcher.ToJson()},
          {"registration", registration.ToJson()},
          {"threads", threads}};
}

RegisterOptions RegisterOptions::FromJson(const nlohmann::json& j) {
  RegisterOptions o;
  const JsonFields f(j, "register");
  if (const auto* v = f.Find("preprocess")) o.preprocess = PreprocessOptions::FromJson(*v);
  if (const auto* v = f.Find("features")) o.features = FeatureOptions::FromJson(*v);
  if (const auto* v = f.Find("matcher")) o.matcher = MatcherOptions::FromJson(*v);
  if (const auto* v = f.Find("registration")) o.registration = RegistrationOptions::FromJson(*v);
  f.Get("threads", o.threads);
  o.Check();
  return o;
}

Registration RegisterImages(const cv::Mat& first, const cv::Mat& second,
                            const RegisterOptions& options) {
  options.Check();
  if (first.empty() || second.empty())
    throw Error(std::string("RegisterImages: the ") + (first.empty() ? "first" : "second") +
                " image is empty");
  const ThreadScope threads(options.threads, options.threads);
  auto extractor = CreateFeatureExtractor(options.features);
  MatcherOptions mo = options.matcher;
  if (mo.model_dir.empty()) mo.model_dir = options.features.model_dir;
  mo.threads = options.threads;
  RegistrationOptions ro = options.registration;
  ro.homography.threads = options.threads;
  const auto matcher = CreateMatcher(mo);
  Registration out;
  Stopwatch sw;
  const auto a = extractor->Extract(Preprocess(first, options.preprocess));
  const auto b = extractor->Extract(Preprocess(second, options.preprocess));
  out.extract_ms = sw.ElapsedMs();
  sw.Reset();
  out.detail = RegisterFeatures(a, b, *matcher, ro);
  out.match_ms = sw.ElapsedMs();
  const auto& d = out.detail;
  out.H = d.has_homography ? d.H : cv::Matx33d::eye();
  out.accepted = d.accepted;
  out.num_inliers = d.num_inliers;
  out.num_matches = d.num_matches;
  out.reprojection_error_px =
      d.has_homography && d.error.count > 0 ? d.error.bidirectional_px : std::nan("");
  out.reason = d.accepted ? "" : d.reason;
  out.num_keypoints_first = a.size();
  out.num_keypoints_second = b.size();
  out.features = extractor->Name();
  out.matcher = matcher->Name();
  return out;
}

namespace {
nlohmann::json Num(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}
}  // namespace

nlohmann::json RegistrationResult::ToJson() const {
  nlohmann::json j = {
      {"num_matches", num_matches},
      {"num_inliers", num_inliers},
      {"has_homography", has_homography},
      {"reprojection_error_px", error.count ? Num(error.bidirectional_px) : nullptr},
      {"reprojection_error_forward_px", error.count ? Num(error.forward_rmse_px) : nullptr},
      {"reprojection_error_backward_px", error.count ? Num(error.backward_rmse_px) : nullptr},
      {"reprojection_error_all_matches_px", has_homography ? Num(error_all_matches_px) : nullptr},
      {"accepted", accepted}};
  j["H"] = has_homography ? HomographyToJson(H) : nlohmann::json(nullptr);
  j["H_working"] = has_homography ? HomographyToJson(H_working) : nlohmann::json(nullptr);
  if (!accepted) j["reason"] = reason;
  return j;
}

RegistrationResult RegisterFeatures(const LocalFeatures& a, const LocalFeatures& b,
                                    const Matcher& matcher, const RegistrationOptions& opt) {
  RegistrationResult r;
  if (a.size() == 0 || b.size() == 0) {
    r.reason = "no keypoints in " + std::string(a.size() == 0 ? "first" : "second") +
               " image (textureless?)";
    return r;
  }
  const auto matches = matcher.Match(a, b);
  r.num_matches = static_cast<int>(matches.size());
  std::vector<cv::Point2d> p1, p2;
  p1.reserve(matches.size());
  p2.reserve(matches.size());
  for (const auto& m : matches) {
    p1.emplace_back(a.keypoints[m.i0]);
    p2.emplace_back(b.keypoints[m.i1]);
  }
  if (r.num_matches < opt.min_matches) {
    r.reason = std::to_string(r.num_matches) + " matches < min_matches " +
               std::to_string(opt.min_matches) + ": no homography estimated";
    return r;
  }
  const auto h = EstimateHomography(p1, p2, opt.homography);
  r.num_inliers = h.success ? h.num_inliers : 0;
  if (!h.success) {
    r.reason = h.failure;
    return r;
  }
  const std::string degenerate = HomographyDegeneracy(h.H, a.frame.work_width, a.frame.work_height);
  if (!degenerate.empty()) {
    r.reason = degenerate;
    r.num_inliers = 0;
    return r;
  }
  r.has_homography = true;
  r.H_working = h.H;
  r.H = b.frame.WorkingToOriginal() * h.H * a.frame.OriginalToWorking();
  if (std::abs(r.H(2, 2)) > 1e-12) r.H *= 1.0 / r.H(2, 2);
  auto averaged = [&](ReprojectionError e) {
    if (opt.reprojection_average == "mean") e.bidirectional_px = e.mean_bidirectional_px;
    return e;
  };
  const auto all = averaged(BidirectionalReprojectionError(h.H, p1, p2));
  r.error_all_matches_px = all.bidirectional_px;
  r.error_over = opt.reprojection_over;
  r.error = r.error_over == "matches"
                ? all
                : averaged(BidirectionalReprojectionError(h.H, p1, p2, h.inlier_mask));
  if (!(r.error.bidirectional_px <= opt.max_reprojection_error_px)) {
    r.reason = "reprojection error " + std::to_string(r.error.bidirectional_px) + " px > chi " +
               std::to_string(opt.max_reprojection_error_px) + " px";
    return r;
  }
  const double ratio = static_cast<double>(r.num_inliers) / std::max(1, r.num_matches);
  if (ratio < opt.min_inlier_ratio) {
    r.reason = "inlier ratio " + std::to_string(ratio) + " < " +
               std::to_string(opt.min_inlier_ratio) + " (" + std::to_string(r.num_inliers) +
               " of " + std::to_string(r.num_matches) + " matches: likely a wrong pair)";
    return r;
  }
  r.accepted = true;
  return r;
}

}  // namespace underloc
