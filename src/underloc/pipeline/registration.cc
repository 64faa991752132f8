#include "underloc/pipeline/registration.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"
#include "underloc/core/progress.h"
#include "underloc/core/thread_scope.h"
#include "underloc/geometry/photometric.h"

namespace underloc {

void RefineOptions::Check() const {
  if (full_resolution_keypoints < 16 || full_resolution_keypoints > 100000)
    throw OptionError("registration.refine.full_resolution_keypoints must be in [16, 100000]");
  if (photometric != "ecc" && photometric != "none")
    throw OptionError("registration.refine.photometric must be ecc or none, got '" + photometric +
                      "'");
  // Only a converged ECC is kept, and with epsilon 0 it never is.
  if (!(ecc.epsilon > 0)) throw OptionError("registration.refine.ecc_epsilon must be > 0");
  if (const std::string problem = ecc.Problem(); !problem.empty())
    throw OptionError("registration.refine.ecc_" + problem);
  if (!(max_corner_shift_px > 0))
    throw OptionError("registration.refine.max_corner_shift_px must be > 0");
  if (!(max_error_increase_px > 0))
    throw OptionError("registration.refine.max_error_increase_px must be > 0");
  if (!(max_error_increase_ratio >= 0 && max_error_increase_ratio <= 10))
    throw OptionError("registration.refine.max_error_increase_ratio must be in [0, 10]");
  if (fallback != "asift" && fallback != "none")
    throw OptionError("registration.refine.fallback must be asift or none, got '" + fallback + "'");
  if (fallback_below_inliers < 0)
    throw OptionError("registration.refine.fallback_below_inliers must be >= 0");
  if (fallback_max_keypoints < 16 || fallback_max_keypoints > 100000)
    throw OptionError("registration.refine.fallback_max_keypoints must be in [16, 100000]");
}

nlohmann::json RefineOptions::ToJson() const {
  return {{"full_resolution", full_resolution},
          {"full_resolution_keypoints", full_resolution_keypoints},
          {"photometric", photometric},
          {"ecc_levels", ecc.levels},
          {"ecc_iterations", ecc.iterations},
          {"ecc_epsilon", ecc.epsilon},
          {"ecc_max_long_side", ecc.max_long_side},
          {"ecc_highpass_sigma", ecc.highpass_sigma},
          {"ecc_contrast_sigma_px", ecc.contrast_sigma_px},
          {"ecc_robust", ecc.robust},
          {"ecc_robust_sigma_px", ecc.robust_sigma_px},
          {"ecc_robust_ncc_ratio", ecc.robust_ncc_ratio},
          {"max_corner_shift_px", max_corner_shift_px},
          {"max_error_increase_px", max_error_increase_px},
          {"max_error_increase_ratio", max_error_increase_ratio},
          {"fallback", fallback},
          {"fallback_below_inliers", fallback_below_inliers},
          {"fallback_max_keypoints", fallback_max_keypoints}};
}

RefineOptions RefineOptions::FromJson(const nlohmann::json& j) {
  RefineOptions o;
  const JsonFields f(j, "registration.refine");
  f.Get("full_resolution", o.full_resolution);
  f.Get("full_resolution_keypoints", o.full_resolution_keypoints);
  f.Get("photometric", o.photometric);
  f.Get("ecc_levels", o.ecc.levels);
  f.Get("ecc_iterations", o.ecc.iterations);
  f.Get("ecc_epsilon", o.ecc.epsilon);
  f.Get("ecc_max_long_side", o.ecc.max_long_side);
  f.Get("ecc_highpass_sigma", o.ecc.highpass_sigma);
  f.Get("ecc_contrast_sigma_px", o.ecc.contrast_sigma_px);
  f.Get("ecc_robust", o.ecc.robust);
  f.Get("ecc_robust_sigma_px", o.ecc.robust_sigma_px);
  f.Get("ecc_robust_ncc_ratio", o.ecc.robust_ncc_ratio);
  f.Get("max_corner_shift_px", o.max_corner_shift_px);
  f.Get("max_error_increase_px", o.max_error_increase_px);
  f.Get("max_error_increase_ratio", o.max_error_increase_ratio);
  f.Get("fallback", o.fallback);
  f.Get("fallback_below_inliers", o.fallback_below_inliers);
  f.Get("fallback_max_keypoints", o.fallback_max_keypoints);
  o.Check();
  return o;
}

void RegistrationOptions::Check() const {
  homography.Check();
  refine.Check();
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
          {"min_inlier_ratio", min_inlier_ratio},
          {"refine", refine.ToJson()}};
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
  if (const auto* v = f.Find("refine")) o.refine = RefineOptions::FromJson(*v);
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
  sw.Reset();
  RefineRegistration({first, options.preprocess, a}, {second, options.preprocess, b},
                     options.features, *matcher, ro, &out.detail);
  out.detail.DropPoints();
  out.refine_ms = sw.ElapsedMs();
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

nlohmann::json RefinementReport::ToJson() const {
  return {{"fallback_tried", fallback_tried},
          {"fallback_applied", fallback_applied},
          {"fallback_inliers", fallback_inliers},
          {"full_resolution", full_resolution},
          {"full_resolution_inliers", full_resolution_inliers},
          {"full_resolution_stored", full_resolution_stored},
          {"refined", refined},
          {"refine_method", refine_method},
          {"note", note},
          {"ncc_before", Num(ncc_before)},
          {"ncc_after", Num(ncc_after)},
          {"error_before_px", Num(error_before_px)},
          {"error_after_px", Num(error_after_px)},
          {"corner_shift_px", Num(corner_shift_px)},
          {"ecc_iterations_made", ecc_iterations_made},
          {"ecc_converged", ecc_converged},
          {"ecc_robust_kept", ecc_robust_kept},
          {"ecc_robust_excluded", Num(ecc_robust_excluded)},
          {"ecc_diverged", ecc_diverged}};
}

void RegistrationResult::DropPoints() {
  std::vector<cv::Point2d>().swap(points_first);
  std::vector<cv::Point2d>().swap(points_second);
  std::vector<unsigned char>().swap(inlier_mask);
}

nlohmann::json RegistrationResult::ToJson() const {
  nlohmann::json j = {
      {"num_matches", num_matches},
      {"num_inliers", num_inliers},
      {"has_homography", has_homography},
      {"reprojection_error_px", error.count ? Num(error.bidirectional_px) : nullptr},
      {"reprojection_error_forward_px", error.count ? Num(error.forward_rmse_px) : nullptr},
      {"reprojection_error_backward_px", error.count ? Num(error.backward_rmse_px) : nullptr},
      {"reprojection_error_all_matches_px", has_homography ? Num(error_all_matches_px) : nullptr},
      {"predicted_corner_error_px", Num(predicted_corner_error_px)},
      {"accepted", accepted}};
  j["H"] = has_homography ? HomographyToJson(H) : nlohmann::json(nullptr);
  j["H_working"] = has_homography ? HomographyToJson(H_working) : nlohmann::json(nullptr);
  if (!accepted) j["reason"] = reason;
  j["refined"] = refinement.refined;
  j["refinement"] = refinement.ToJson();
  return j;
}

namespace {
ReprojectionError Averaged(ReprojectionError e, const RegistrationOptions& opt) {
  if (opt.reprojection_average == "mean") e.bidirectional_px = e.mean_bidirectional_px;
  return e;
}

// Sets r's H (working and original pixels) and its errors over r's points.
void SetHomography(const cv::Matx33d& H_working, const ImageFrame& fa, const ImageFrame& fb,
                   const RegistrationOptions& opt, RegistrationResult* r) {
  r->H_working = H_working;
  r->H = fb.WorkingToOriginal() * H_working * fa.OriginalToWorking();
  if (std::abs(r->H(2, 2)) > 1e-12) r->H *= 1.0 / r->H(2, 2);
  const auto all =
      Averaged(BidirectionalReprojectionError(H_working, r->points_first, r->points_second), opt);
  r->error_all_matches_px = all.bidirectional_px;
  r->error_over = opt.reprojection_over;
  r->error = r->error_over == "matches"
                 ? all
                 : Averaged(BidirectionalReprojectionError(H_working, r->points_first,
                                                           r->points_second, r->inlier_mask),
                            opt);
}
}  // namespace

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
  r.points_first = std::move(p1);
  r.points_second = std::move(p2);
  r.inlier_mask = h.inlier_mask;
  SetHomography(h.H, a.frame, b.frame, opt, &r);
  r.predicted_corner_error_px =
      PredictedCornerError(r.H_working, r.points_first, r.points_second, r.inlier_mask,
                           a.frame.work_width, a.frame.work_height);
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

namespace {
void AddNote(RefinementReport* rep, const std::string& note) {
  if (!rep->note.empty()) rep->note.append("; ");
  rep->note.append(note);
}

bool IsIdentity(const ImageFrame& f) { return f.sx == 1.0 && f.sy == 1.0; }

// Features of the full-resolution image `full`, keypoints mapped to the working pixels of `work`.
LocalFeatures InWorkingPixels(LocalFeatures f, const ImageFrame& work) {
  for (auto& k : f.keypoints) {
    const cv::Point2d w = work.ToWorking(cv::Point2d(k));
    k = cv::Point2f(static_cast<float>(w.x), static_cast<float>(w.y));
  }
  f.frame = work;
  return f;
}

}  // namespace

PreparedImage FullResolutionImage(const cv::Mat& bgr, PreprocessOptions p) {
  p.max_long_side = 16384;
  p.max_short_side = 16384;
  p.allow_upscale = false;
  p.resize = "fit";
  return Preprocess(bgr, p);
}

bool FullResolutionSupported(const std::string& type) {
  return type == "sift" || type == "rootsift" || type == "orb" || type == "akaze";
}

LocalFeatures FullResolutionFeatures(const PreparedImage& full, const FeatureOptions& features,
                                     int keypoints) {
  FeatureOptions fo = features;
  fo.max_keypoints = keypoints;
  LocalFeatures f = CreateFeatureExtractor(fo)->Extract(full);
  SortByScore(&f);
  // As an index stores them: stored or extracted, the final registration is the same.
  RoundTripDescriptors(&f);
  return f;
}

void RefineRegistration(const RefineImage& first, const RefineImage& second,
                        const FeatureOptions& features, const Matcher& matcher,
                        const RegistrationOptions& opt, RegistrationResult* r) {
  const Stopwatch sw;
  const RefineOptions& ro = opt.refine;
  RefinementReport rep;
  const ImageFrame& wa = first.features.frame;
  const ImageFrame& wb = second.features.frame;
  if (ro.fallback == "asift" && (!r->accepted || r->num_inliers < ro.fallback_below_inliers)) {
    rep.fallback_tried = true;
    try {
      FeatureOptions fo = features;
      fo.type = "asift";
      fo.max_keypoints = ro.fallback_max_keypoints;
      const auto ex = CreateFeatureExtractor(fo);
      const LocalFeatures fa = ex->Extract(Preprocess(first.bgr, first.preprocess));
      const LocalFeatures fb = ex->Extract(Preprocess(second.bgr, second.preprocess));
      RegistrationResult fr = RegisterFeatures(fa, fb, matcher, opt);
      rep.fallback_inliers = fr.num_inliers;
      if (fr.accepted && (!r->accepted || fr.num_inliers > r->num_inliers)) {
        *r = std::move(fr);
        rep.fallback_applied = true;
      }
    } catch (const Error& e) {
      AddNote(&rep, std::string("fallback failed: ") + e.what());
    }
  }
  if (!r->accepted || !r->has_homography) {
    rep.ms = sw.ElapsedMs();
    r->refinement = rep;
    return;
  }
  const bool full_needed = !IsIdentity(wa) || !IsIdentity(wb);
  const bool want_full = ro.full_resolution && full_needed;
  if (!want_full && ro.photometric == "none") {
    rep.ms = sw.ElapsedMs();
    r->refinement = rep;
    return;
  }
  const PreparedImage fa = FullResolutionImage(first.bgr, first.preprocess);
  const PreparedImage fb = FullResolutionImage(second.bgr, second.preprocess);
  if (want_full && rep.fallback_applied) {
    AddNote(&rep, "full resolution skipped: the fallback's features registered the pair");
  } else if (want_full && !FullResolutionSupported(features.type)) {
    AddNote(&rep, "full resolution skipped: only for the classical extractors");
  } else if (want_full) {
    const auto full_features = [&](const RefineImage& im, const PreparedImage& full, bool* stored) {
      if (im.stored_full_resolution)
        if (const auto f = im.stored_full_resolution()) {
          if (stored) *stored = true;
          return *f;
        }
      return FullResolutionFeatures(full, features, ro.full_resolution_keypoints);
    };
    LocalFeatures ka = full_features(first, fa, nullptr);
    LocalFeatures kb = full_features(second, fb, &rep.full_resolution_stored);
    RegistrationResult fr = RegisterFeatures(InWorkingPixels(std::move(ka), wa),
                                             InWorkingPixels(std::move(kb), wb), matcher, opt);
    rep.full_resolution_inliers = fr.num_inliers;
    const double shift = fr.has_homography ? MeanCornerError(fr.H_working, r->H_working,
                                                             wa.work_width, wa.work_height)
                                           : 0;
    if (!fr.accepted) {
      AddNote(&rep, "full resolution not accepted: " + fr.reason);
    } else if (!(shift <= opt.max_reprojection_error_px)) {
      AddNote(&rep, "full resolution refused: corners " + std::to_string(shift) +
                        " px from the working estimate");
    } else {
      *r = std::move(fr);
      rep.full_resolution = true;
    }
  }
  if (ro.photometric == "ecc") {
    const EccResult e = RefineHomographyEcc(fa.gray, fb.gray, r->H, ro.ecc);
    rep.ncc_before = e.ncc_before;
    rep.ncc_after = e.ncc_after;
    rep.ecc_iterations_made = e.iterations;
    rep.ecc_converged = e.converged;
    rep.ecc_robust_kept = e.robust_kept;
    rep.ecc_robust_excluded = e.robust_excluded;
    rep.ecc_diverged = e.diverged;
    if (!e.success) {
      AddNote(&rep, e.failure);
    } else {
      cv::Matx33d Hw = wb.OriginalToWorking() * e.H * wa.WorkingToOriginal();
      if (std::abs(Hw(2, 2)) > 1e-12) Hw *= 1.0 / Hw(2, 2);
      const auto& p1 = r->points_first;
      const auto& p2 = r->points_second;
      rep.error_before_px =
          Averaged(BidirectionalReprojectionError(r->H_working, p1, p2, r->inlier_mask), opt)
              .bidirectional_px;
      rep.error_after_px = Averaged(BidirectionalReprojectionError(Hw, p1, p2, r->inlier_mask), opt)
                               .bidirectional_px;
      rep.corner_shift_px = MeanCornerError(Hw, r->H_working, wa.work_width, wa.work_height);
      // The guard: a photometric optimum that disagrees with the feature inliers or moves far
      // from their estimate (changed seafloor, repeated texture, shading) is not kept.
      std::string refused;
      if (!e.converged) {
        refused = "ECC still moving after " + std::to_string(e.iterations) + " iterations";
      } else if (!(e.ncc_after > e.ncc_before)) {
        refused = "NCC did not increase";
      } else if (!(rep.corner_shift_px <= ro.max_corner_shift_px)) {
        refused = "corners moved " + std::to_string(rep.corner_shift_px) + " px";
      } else if (!(rep.error_after_px <= rep.error_before_px * (1 + ro.max_error_increase_ratio) +
                                             ro.max_error_increase_px)) {
        refused = "inlier error grew from " + std::to_string(rep.error_before_px) + " to " +
                  std::to_string(rep.error_after_px) + " px";
      } else if (!HomographyDegeneracy(Hw, wa.work_width, wa.work_height).empty()) {
        refused = "degenerate";
      }
      if (refused.empty()) {
        RegistrationResult refined = *r;
        SetHomography(Hw, wa, wb, opt, &refined);
        if (refined.error.bidirectional_px <= opt.max_reprojection_error_px) {
          *r = std::move(refined);
          rep.refined = true;
          rep.refine_method = "ecc";
        } else {
          refused = "reprojection error above chi";
        }
      }
      if (!refused.empty()) AddNote(&rep, "photometric refinement refused: " + refused);
    }
  }
  rep.ms = sw.ElapsedMs();
  r->refinement = rep;
}

}  // namespace underloc
