#pragma once
// Pairwise registration: match local features, estimate the homography, gate it with the paper's
// bidirectional reprojection error (paper §IV-B/C). H follows geometry/homography.h: it maps a
// pixel of the FIRST image (the query) to the SECOND (the database image).
#include <nlohmann/json.hpp>
#include <string>

#include "underloc/features/features.h"
#include "underloc/geometry/homography.h"
#include "underloc/matching/matcher.h"

namespace underloc {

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
  bool accepted = false;
  std::string reason;  // why not accepted
  nlohmann::json ToJson() const;
};

// Registers two images' features (any extractor; both must be of one type).
RegistrationResult RegisterFeatures(const LocalFeatures& first, const LocalFeatures& second,
                                    const Matcher& matcher, const RegistrationOptions& options);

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
};

// Registers two 8-bit BGR images. Throws Error for an empty image or bad options. Thread
// settings are applied for the call and restored.
Registration RegisterImages(const cv::Mat& first, const cv::Mat& second,
                            const RegisterOptions& options = {});

}  // namespace underloc
