#pragma once
// Image-based change detection of a registered pair without any mask or model: the designated
// default change detector of the stage ("default" in ScoreChangeMethods and the demo's summary).
//
//   const DetectResult d = DetectChange(db_bgr, query_warped_bgr, overlap, DetectOptions{});
//   d.changed;  // CV_8U 0/255 in database-image pixels, inside `overlap` only
//
// Steps (all inside the overlap, in database-image pixels):
//  1. Radiometric normalisation: per BGR channel the warped query is mapped to the database image
//     by q' = a(x, y) q + b(x, y), with a and b smooth polynomials of the pixel position (degree
//     `norm_degree`: the lamp, vignetting, backscatter and white balance of the two visits differ
//     smoothly over the frame). Fitted by iteratively reweighted least squares on a pixel grid;
//     pixels whose residual exceeds `norm_reject_sigma` robust standard deviations get no weight,
//     so the changed regions themselves do not bend the fit. The regressor is the image of higher
//     fine contrast (`norm_fit` kAuto): least squares attenuates the gain by the regressor's noise
//     relative to its contrast, so a turbid query fitted as the regressor keeps too little of the
//     database image's contrast and every textured colony looks changed. What the polynomial leaves
//     is removed by a local correction: the per-channel median of the signed difference over
//     windows of `local_window_px` (a median ignores changed regions smaller than half a window),
//     at most `local_max_correction` grey levels, so that a change larger than the window is not
//     taken for lighting and subtracted.
//  2. Per-pixel change score, a z-score under a noise model estimated from the data (median and
//     1.4826 MAD of the raw score over the overlap, most of which is unchanged):
//     - colour: both images low-passed (Gaussian `colour_sigma_px`), then the distance of the
//       colour with the intensity divided out (chromaticity, in grey levels at the pair's mean
//       intensity) plus `luminance_weight` times the intensity difference: shading and rim
//       darkening that the normalisation left count less than a change of colour; the minimum
//       over shifts up to `tolerance_px` tolerates registration error;
//     - structure (`scales` > 0, off by default: on the simulator it added more false alarms than
//       it found change, docs/change.md): 1 - the contrast-structure term of SSIM (Wang et al.
//       2004, (2 cov + C2) / (var_a + var_b + C2)) on the grey images at `scales` dyadic pyramid
//       levels from `first_scale` (Gaussian window `ssim_sigma_px` at each level), averaged and
//       upsampled; its z-score times `structure_weight` competes with the colour z-score (max).
//  3. Threshold chosen from the data: hysteresis, regions of score > `z_low` that contain a pixel
//     of score > the high threshold. `threshold = kNoise`: high = `z_high` robust sigmas of the
//     noise model; `kOtsu` (default): Otsu's threshold of the score histogram (scores clipped to
//     [0, 4 z_high]), never below `z_high`.
//  4. Clean-up: opening of radius `open_radius_px`, closing of radius `close_radius_px`, holes up
//     to `max_hole_px` filled, regions smaller than the minimum area removed. The minimum area is
//     `min_region_m2` when the database image's scale is known (scale_m_per_px > 0), else
//     `min_region_px`.
//  5. Refit (`refit_passes` times): steps 1-4 again with the normalisation fitted only where the
//     pass before found no change (its detection widened by `refit_margin_px`), and, with
//     `noise_from_unchanged`, the noise model estimated there too: a large change (a bleached
//     colony, a spreading algae patch) neither bends the normalisation towards itself nor widens
//     the noise model that its own score is measured against. A refit that would keep less than
//     a quarter of the overlap is not made (the pass before stands).
// Deterministic (no randomness).
#include <cstdint>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>

namespace underloc::change {

enum class ThresholdMethod {
  kNoise,  // hysteresis at z_high / z_low robust standard deviations of the noise model
  kOtsu,   // high threshold from Otsu's method on the score histogram, low = z_low
};
ThresholdMethod ParseThresholdMethod(const std::string& name);  // "noise" | "otsu"
std::string ThresholdMethodName(ThresholdMethod m);

// Which way the radiometric normalisation is fitted. Least squares attenuates the fitted gain by
// the regressor's noise relative to its contrast, so the regressor should be the image of higher
// contrast (a turbid visit flattens fine structure and makes the other the better regressor).
enum class NormFit {
  kAuto,             // kQueryOnDatabase when the query's fine contrast is below the database's
  kDatabaseOnQuery,  // d = a q + b fitted, q' = a q + b
  kQueryOnDatabase,  // q = a d + b fitted, q' = (q - b) / a; a pass whose gain falls to 0.05
                     // anywhere in the overlap (not invertible) uses kDatabaseOnQuery instead
};
// "auto" | "database_on_query" | "query_on_database"
NormFit ParseNormFit(const std::string& name);
std::string NormFitName(NormFit f);

struct DetectOptions {
  int norm_degree = 2;              // degree of the gain/offset polynomials, 0..3
  int norm_iterations = 4;          // IRLS iterations of the normalisation, 1..20
  double norm_reject_sigma = 2.5;   // residual (robust sigmas) above which a pixel gets no weight
  int norm_grid_px = 4;             // the fit samples every n-th pixel in x and y, 1..64
  int local_window_px = 96;         // window of the local median correction, px, 0..4096 (0 = off)
  double local_max_correction = 5;  // its largest value, grey levels, 0..255 (0 = unbounded)
  double colour_sigma_px = 1.0;     // Gaussian low-pass of both images before the colour score,
                                    // 0..20 (0 = none)
  double luminance_weight = 0.5;    // weight of the intensity difference against chromaticity, 0..1
  double tolerance_px = 1.0;        // registration error tolerated by the colour score, 0..5
  int scales = 0;                   // pyramid levels of the structural score, 0..5 (0 = off)
  int first_scale = 1;              // finest pyramid level of the structural score, 0..4
  double structure_weight = 0.5;    // factor on the structural z-score, 0..1
  double ssim_sigma_px = 1.5;       // SSIM Gaussian window sigma at each level, 0.5..10
  double ssim_c2 = 58.5225;         // SSIM's C2 = (0.03 * 255)^2, > 0
  ThresholdMethod threshold = ThresholdMethod::kOtsu;  // how the high threshold is chosen
  double z_high = 4.0;           // seed threshold (floor of Otsu's), robust sigmas, > 0
  double z_low = 4.0;            // region-growing threshold, 0 < z_low <= z_high
  int open_radius_px = 1;        // opening radius of the clean-up, 0..20
  int close_radius_px = 2;       // closing radius of the clean-up, 0..20
  int64_t min_region_px = 200;   // smallest region kept, pixels, >= 0
  double min_region_m2 = 0.004;  // the same in square metres, used when the scale is known, >= 0
  int64_t max_hole_px = 30;      // holes up to this area are filled, pixels, >= 0
  int refit_passes = 1;          // passes refitted without the change found before, 0..3
  int refit_margin_px = 6;       // that change is widened by this much first, px, 0..50
  bool noise_from_unchanged = true;   // refit passes estimate the noise model without it too
  NormFit norm_fit = NormFit::kAuto;  // direction of the normalisation's fit (NormFit)

  void Check() const;
  nlohmann::json ToJson() const;
  // Inverse of ToJson: missing keys keep the defaults, wrong types throw naming the field; the
  // result is checked.
  static DetectOptions FromJson(const nlohmann::json& j);
};

struct DetectResult {
  cv::Mat changed;           // CV_8U 0/255 in the database image, inside the overlap
  int64_t changed_px = 0;    // nonzero pixels of `changed`
  cv::Mat score;             // CV_32F per-pixel score (robust sigmas), 0 outside the overlap
  cv::Mat query_normalised;  // CV_8UC3 the radiometrically normalised warped query (0 outside)
  double noise_colour_median = 0, noise_colour_sigma = 0;  // noise model of the colour score
  double noise_struct_median = 0, noise_struct_sigma = 0;  // same for the structural score
  double threshold_high = 0, threshold_low = 0;            // thresholds used, robust sigmas
  int64_t min_region_px = 0;                               // minimum area used, pixels
  double norm_inlier_fraction = 1.0;  // overlap fraction the normalisation's last fit kept
  int regions = 0;                    // connected regions of `changed`
  // The normalisation's fit direction used by the last pass (kDatabaseOnQuery or
  // kQueryOnDatabase; kDatabaseOnQuery when nothing was fitted, an empty overlap), and the
  // query's fine contrast over the database image's that chose it (measured under kAuto only;
  // 0 = not measured).
  NormFit norm_fit = NormFit::kDatabaseOnQuery;
  double contrast_ratio = 0.0;
};

// db_bgr and query_warped_bgr: CV_8UC3 of the same size (the query already warped into the
// database image, e.g. ChangeResult::query_bgr_warped); overlap: CV_8U, nonzero = both images see
// the pixel. scale_m_per_px: the database image's ground sampling (0 = unknown). Throws
// underloc::Error on mismatched inputs; an empty overlap gives an empty result.
DetectResult DetectChange(const cv::Mat& db_bgr, const cv::Mat& query_warped_bgr,
                          const cv::Mat& overlap, const DetectOptions& options,
                          double scale_m_per_px = 0.0);

}  // namespace underloc::change
