#pragma once
// Pairwise registration: match local features, estimate the homography, gate it with the paper's
// bidirectional reprojection error (paper §IV-B/C). H follows geometry/homography.h: it maps a
// pixel of the FIRST image (the query) to the SECOND (the database image).
#include <functional>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "underloc/features/features.h"
#include "underloc/geometry/homography.h"
#include "underloc/geometry/photometric.h"
#include "underloc/matching/matcher.h"

namespace underloc {

// The final registration of a pair, after the working-resolution one (RefineRegistration; the
// rerank's candidate passes do not use it): the fallback for rejected or weak pairs, then, for
// accepted ones, full resolution and photometric refinement. Each step is kept only when its own
// checks pass.
struct RefineOptions {
  // Re-register from features extracted at the images' original resolution (after undistortion)
  // when a working image is smaller than its original; classical extractors only. The keypoints
  // are mapped to working pixels, so every threshold and error stays in working pixels.
  bool full_resolution = true;
  int full_resolution_keypoints = 4096;  // strongest kept per image at full resolution, >= 16
  // Dense photometric alignment of the two grey images on their overlap: "ecc"
  // (geometry/photometric.h: cv::findTransformECC's algorithm, MOTION_HOMOGRAPHY, coarse to fine)
  // or "none".
  std::string photometric = "ecc";
  // The ECC settings (geometry/photometric.h, with their reasons and ranges, EccOptions::Problem);
  // in JSON as ecc_<field> (ecc_levels, ecc_iterations, ...); epsilon > 0 here, since only a
  // converged ECC is kept. A stored configuration without ecc_robust or ecc_contrast_sigma_px
  // reads back today's defaults (on; 8 px), which may not be what it ran with.
  EccOptions ecc;
  // The photometric result is kept only when the ECC converged, the normalised
  // cross-correlation of the overlap (less what the robust pass left out) increases, the image
  // corners move at most max_corner_shift_px from the feature estimate and the bidirectional
  // reprojection error over the inliers grows by at most max_error_increase_px +
  // max_error_increase_ratio x its value before (working pixels; the first two > 0, the ratio >=
  // 0). The relative part: keypoints on a slanted or blurred surface are displaced by about their
  // own residual, in a direction that does not average out, so a photometric optimum may move the
  // inlier error by a fraction of it (docs/accuracy.md). The corner bound is wide: a homography
  // fitted to keypoints of one part of a blurred, turbid image fits them well and may still be
  // pixels off at the corners, which the photometric optimum over the whole overlap corrects; the
  // inlier-error bound is what refuses an optimum the features contradict.
  double max_corner_shift_px = 16.0;
  double max_error_increase_px = 0.05;
  double max_error_increase_ratio = 0.3;
  // Fallback when the working registration is rejected or weak (fewer than
  // fallback_below_inliers inliers): "asift" (affine-covariant RootSIFT, cv::AffineFeature around
  // SIFT, at working resolution; kept when it is accepted with more inliers) or "none".
  std::string fallback = "none";
  int fallback_below_inliers = 40;    // >= 0 (0: only rejected pairs)
  int fallback_max_keypoints = 8192;  // strongest affine-covariant keypoints per image, >= 16

  void Check() const;
  nlohmann::json ToJson() const;
  static RefineOptions FromJson(const nlohmann::json& j);
  bool operator==(const RefineOptions&) const = default;
};

// What RefineRegistration did; every error in working pixels, over the final inliers.
struct RefinementReport {
  bool fallback_tried = false;
  bool fallback_applied = false;  // the registration comes from the affine-covariant features
  int fallback_inliers = 0;       // of the fallback registration (0 when none)
  bool full_resolution = false;   // the registration comes from full-resolution features
  int full_resolution_inliers = 0;
  // The second image's full-resolution features came from the index (RefineImage::
  // full_resolution_features) instead of being extracted.
  bool full_resolution_stored = false;
  bool refined = false;                  // the photometric result was kept
  std::string refine_method;             // "ecc" when refined
  std::string note;                      // why a step was skipped or refused (empty: none)
  double ncc_before = 0, ncc_after = 0;  // overlap NCC with the feature / photometric H
  double error_before_px = 0, error_after_px = 0;  // bidirectional error before / after ECC
  double corner_shift_px = 0;   // mean corner displacement of the photometric H (working px)
  int ecc_iterations_made = 0;  // ECC iterations at the finest level
  // ECC stopped by its epsilon, not at the iteration limit (EccResult::converged).
  bool ecc_converged = false;
  bool ecc_robust_kept = false;    // the robust pass's result was kept (EccResult::robust_kept)
  double ecc_robust_excluded = 0;  // share of the overlap it left out (0 when not kept)
  // The ECC's first pass was diverging; no robust pass ran after it (EccResult::diverged).
  bool ecc_diverged = false;
  double ms = 0;                  // time spent in RefineRegistration
  nlohmann::json ToJson() const;  // every field but the time (outputs compare across runs)
};

struct RegistrationOptions {
  HomographyOptions homography;
  double max_reprojection_error_px = 10.0;  // the paper's chi, in working-image pixels (> 0)
  // Which correspondences the reprojection error averages over: "inliers" (the robust estimator's
  // inliers; default) or "matches" (every match the matcher kept, the paper's literal reading).
  // Over all matches, correct pairs fail chi whenever the matcher keeps outliers: graf1->graf3
  // gives 60.1 px with the classical matcher and 12.4 px with XFeat + LighterGlue.
  std::string reprojection_over = "inliers";
  // How each direction's point errors are averaged: "rmse" (root mean square, the paper's Eq. 4)
  // or "mean" (mean Euclidean distance, the authors' code).
  std::string reprojection_average = "rmse";
  // No homography is estimated from fewer matches than this (0 = no such gate; the authors' code
  // uses 10); the pair keeps its match count.
  int min_matches = 0;
  // Reject pairs whose inliers are fewer than this share of the matches, in [0, 1). Measured:
  // correct pairs 0.49-0.90 (graf2-4, SIFT and XFeat+LighterGlue), wrong pairs that XFeat +
  // LighterGlue returns on the simulator ~0.03 (20-30 MAGSAC++ inliers among 700-1000 matches,
  // which pass chi at ~2 px over inliers).
  double min_inlier_ratio = 0.1;
  RefineOptions refine;  // the final registration (RefineRegistration)
  void Check() const;
  nlohmann::json ToJson() const;
  // Inverse of ToJson; missing keys keep defaults, wrong types throw Error naming the field.
  static RegistrationOptions FromJson(const nlohmann::json& j);
};

struct RegistrationResult {
  int num_matches = 0;  // correspondences from the matcher
  int num_inliers = 0;  // of those, inliers of the robust homography (0 when it failed)
  bool has_homography = false;
  cv::Matx33d H_working = cv::Matx33d::eye();  // working-image pixels, first -> second
  cv::Matx33d H = cv::Matx33d::eye();          // ORIGINAL-image pixels, first -> second
  // Over `reprojection_over`, working pixels; bidirectional_px is averaged as
  // `reprojection_average` says (the other average stays in its own fields).
  ReprojectionError error;
  std::string error_over;           // "inliers" or "matches"
  double error_all_matches_px = 0;  // over every match, working pixels
  // What the feature estimate's mean corner error is expected to be (geometry/homography.h
  // PredictedCornerError over the inliers; working pixels; NaN without a homography or with
  // fewer than 5 inliers). Of the features' H: a photometric refinement kept after it is not
  // predicted (docs/accuracy.md compares both with the truth).
  double predicted_corner_error_px = std::numeric_limits<double>::quiet_NaN();
  bool accepted = false;
  std::string reason;           // why not accepted
  RefinementReport refinement;  // all false / zero unless RefineRegistration ran
  // The matched points (working pixels) and which are inliers of H; what the errors are over.
  std::vector<cv::Point2d> points_first, points_second;
  std::vector<unsigned char> inlier_mask;
  void DropPoints();  // frees the points (results kept for many pairs need no more than counts)
  nlohmann::json ToJson() const;
};

// Registers two images' features (any extractor; both must be of one type).
RegistrationResult RegisterFeatures(const LocalFeatures& first, const LocalFeatures& second,
                                    const Matcher& matcher, const RegistrationOptions& options);

// One image of a pair for RefineRegistration: as loaded (8-bit BGR, original pixels), how its
// working image was made, and the working-resolution features it gave.
struct RefineImage {
  const cv::Mat& bgr;
  const PreprocessOptions& preprocess;
  const LocalFeatures& features;
  // Reads its stored full-resolution features (an index built with --keep-full-res-features:
  // FullResolutionFeatures with options.refine.full_resolution_keypoints), called only when the
  // full-resolution pass runs; empty, or returning null: they are extracted.
  std::function<std::shared_ptr<const LocalFeatures>()> stored_full_resolution = {};
};

// The image the final registration works on: `p`'s preprocessing (undistortion, contrast) at the
// image's original resolution, without resizing or view normalisation.
PreparedImage FullResolutionImage(const cv::Mat& bgr, PreprocessOptions p);
// Whether the full-resolution re-registration is made for this extractor type (the classical
// ones: sift, rootsift, orb, akaze).
bool FullResolutionSupported(const std::string& feature_type);
// The full-resolution features of the final registration: `features` on `full`
// (FullResolutionImage) with at most `keypoints`, strongest first, in full-resolution pixels,
// the descriptors as a feature file holds them (RoundTripDescriptors).
LocalFeatures FullResolutionFeatures(const PreparedImage& full, const FeatureOptions& features,
                                     int keypoints);

// The final registration of a pair already registered into `r` from the working features:
// the affine-covariant fallback when `r` is rejected or weak, the full-resolution re-registration
// and the photometric refinement, as options.refine says; `r` keeps H in the convention of
// geometry/homography.h and r->refinement says what was done. `features` made the working
// features; `matcher` matches the full-resolution ones.
void RefineRegistration(const RefineImage& first, const RefineImage& second,
                        const FeatureOptions& features, const Matcher& matcher,
                        const RegistrationOptions& options, RegistrationResult* r);

// Everything RegisterImages needs: how both images are prepared, described and matched.
struct RegisterOptions {
  PreprocessOptions preprocess;
  FeatureOptions features;
  MatcherOptions matcher;  // model_dir empty: features.model_dir
  RegistrationOptions registration;
  int threads = 2;  // matching and the MAGSAC++ restarts (>= 1); the result does not depend on it
  void Check() const;
  nlohmann::json ToJson() const;
  static RegisterOptions FromJson(const nlohmann::json& j);
};

// The registration of two images (convention: geometry/homography.h, H maps a pixel of the
// FIRST image to the SECOND, original pixels, pixel centres at integer coordinates).
struct Registration {
  cv::Matx33d H = cv::Matx33d::eye();  // identity when no homography was found
  bool accepted = false;
  int num_inliers = 0;
  int num_matches = 0;
  double reprojection_error_px = 0;  // working pixels; NaN when no homography
  std::string reason;                // why not accepted
  RegistrationResult detail;         // everything (H_working, both error averages, ...)
  int num_keypoints_first = 0, num_keypoints_second = 0;
  std::string features, matcher;  // names of the extractor and matcher used
  double extract_ms = 0, match_ms = 0;
  double refine_ms = 0;  // RefineRegistration (fallback, full resolution, photometric)
};

// Registers two 8-bit BGR images. Throws Error for an empty image or bad options. Thread
// settings are applied for the call and restored.
Registration RegisterImages(const cv::Mat& first, const cv::Mat& second,
                            const RegisterOptions& options = {});

}  // namespace underloc
