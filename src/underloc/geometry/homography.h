#pragma once
// Homography estimation and verification.
//
// CONVENTION (project-wide, written here once):
//   A homography H maps a pixel (x, y, 1) of the FIRST image to the SECOND image:
//     [x', y', w']^T = H [x, y, 1]^T,   (x'/w', y'/w') is the pixel in the second image.
//   Pixel centres are at integer coordinates: the centre of the top-left pixel is (0, 0), the image
//   spans [-0.5, W-0.5] x [-0.5, H-0.5]. In a query run, "first" is the query and "second" the
//   database image, so H maps query pixels into the database image (the direction the warping and
//   change stages use). H is normalised so that H(2,2) = 1 when possible.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace underloc {

struct HomographyOptions {
  std::string method = "magsac";  // magsac (cv::USAC_MAGSAC, MAGSAC++) | ransac (cv::RANSAC)
  double threshold_px = 3.0;      // inlier threshold in working-image pixels (> 0)
  double confidence = 0.999;      // in (0, 1)
  int max_iterations = 10000;     // >= 10
  int min_inliers = 15;           // fewer inliers -> the pair is rejected (>= 4)
  // magsac: independent MAGSAC++ runs with seeds 0..restarts-1; the model with the lowest
  // truncated squared transfer error at threshold_px / 3 is kept. On strongly slanted planes a
  // single run lands in a loose mode about half the time (graf1->graf3: 1-3.5 px corner error);
  // the tight score prefers the precise one. 1 = a single run (fastest). In [1, 64].
  int restarts = 4;
  // magsac: the restarts run on up to this many threads (OpenMP; none when called from inside a
  // parallel region). Any value gives the same result. In [1, 1024].
  int threads = 1;

  void Check() const;
  nlohmann::json ToJson() const;  // every field
  // Inverse of ToJson, FromJson(o.ToJson()) == o: missing keys keep the in-class defaults, a key
  // of the wrong type throws Error naming "homography.<key>", unknown keys are ignored;
  // OptionError when Check() refuses the values.
  static HomographyOptions FromJson(const nlohmann::json& j);
  bool operator==(const HomographyOptions&) const = default;
};

struct HomographyReport {
  bool success = false;
  std::string failure;                     // why not, when !success
  cv::Matx33d H = cv::Matx33d::eye();      // first -> second
  std::vector<unsigned char> inlier_mask;  // one per correspondence
  int num_inliers = 0;
};

// Robust estimate from correspondences p1[i] <-> p2[i]. Never throws for data problems (too few
// points, degenerate configuration): returns success=false with a reason. Throws Error when the
// two vectors differ in size. Deterministic (OpenCV's estimators use a fixed seed).
HomographyReport EstimateHomography(const std::vector<cv::Point2d>& p1,
                                    const std::vector<cv::Point2d>& p2,
                                    const HomographyOptions& options);

// Applies H with projective division.
cv::Point2d ApplyHomography(const cv::Matx33d& H, const cv::Point2d& p);

struct ReprojectionError {
  double forward_rmse_px = 0;        // sqrt(mean ||H p1 - p2||^2)
  double backward_rmse_px = 0;       // sqrt(mean ||H^-1 p2 - p1||^2)
  double bidirectional_px = 0;       // the paper's e_r = (forward + backward) / 2
  double forward_mean_px = 0;        // mean ||H p1 - p2|| (the authors' code averages distances)
  double backward_mean_px = 0;       // mean ||H^-1 p2 - p1||
  double mean_bidirectional_px = 0;  // (forward_mean + backward_mean) / 2
  int count = 0;                     // correspondences used
};
// The paper's bidirectional reprojection error (paper §IV-C, Eq. 4) over the correspondences whose
// mask entry is non-zero (all when `mask` is empty). Infinite when H is not invertible or a point
// maps to infinity; zero correspondences give count = 0 and NaN-free zeros.
ReprojectionError BidirectionalReprojectionError(const cv::Matx33d& H,
                                                 const std::vector<cv::Point2d>& p1,
                                                 const std::vector<cv::Point2d>& p2,
                                                 const std::vector<unsigned char>& mask = {});

// Checks that H is usable for an image of size width x height: finite, invertible, the image
// corners map to a convex, correctly oriented quadrilateral in front of the camera (w' > 0), with
// an area ratio within [1/max_scale^2, max_scale^2]. Returns an empty string when fine, else why.
std::string HomographyDegeneracy(const cv::Matx33d& H, int width, int height,
                                 double max_scale = 8.0);

// Mean distance between the four image corners mapped by H_est and by H_true (pixels of the
// second image): the usual registration accuracy measure (e.g. for the Oxford graf pairs).
double MeanCornerError(const cv::Matx33d& H_est, const cv::Matx33d& H_true, int width, int height);

// The mean corner error (MeanCornerError against the truth) that H is expected to have when it is
// the least-squares fit of the correspondences whose mask entry is non-zero (all when `mask` is
// empty; a robust estimator's final fit over its inliers is close to that) and their points in
// the second image carry independent, isotropic noise: first-order
// error propagation, with the noise's variance estimated from the forward residuals (sum of
// squares / (2n - 8)), the 8 parameters' covariance sigma^2 (J^T J)^-1, and each corner's
// expected displacement 0.886 sqrt(trace of its 2x2 covariance) (exact for isotropic Gaussian
// displacements). It says how well the correspondences pin the corners down: few or clustered
// correspondences extrapolate to uncertain corners. NaN with fewer than 5 correspondences, or
// when they leave a direction of H unconstrained (collinear, coincident). Pixels of the second
// image, as the correspondences.
double PredictedCornerError(const cv::Matx33d& H, const std::vector<cv::Point2d>& p1,
                            const std::vector<cv::Point2d>& p2,
                            const std::vector<unsigned char>& mask, int width, int height);

// Throws Error ("<what>: homography ...") unless H is finite and invertible
// (|det H| > 1e-12 ||H||_inf^3).
void CheckHomography(const cv::Matx33d& H, const std::string& what);

// Reads one homography from a file, in every form the project reads or writes:
//   plain text: 9 numbers, row-major, separated by white space, commas or semicolons (the
//       Oxford H1toNp files, e.g. graf's H1to3p);
//   JSON {"H": [9 numbers, row-major]} or {"H": [[3], [3], [3]]} (`underloc register --out`);
//   JSON {"pairs": [{"H": ...}]} with exactly one pair (`underloc query`'s homographies.json).
// The matrix must be finite and invertible (CheckHomography). Throws Error naming the file.
cv::Matx33d ReadHomographyFile(const std::filesystem::path& path);
nlohmann::json HomographyToJson(const cv::Matx33d& H);  // 9 numbers, row-major

}  // namespace underloc
