#pragma once
// Dense photometric refinement of a homography (convention of geometry/homography.h: H maps a
// pixel of the FIRST image to the SECOND, pixel centres at integer coordinates).
#include <opencv2/core.hpp>
#include <string>

namespace underloc {

struct EccOptions {
  // Pyramid levels, each half the size of the next, >= 1. One: a feature estimate to start from
  // is already within a pixel, and coarse levels of partially overlapping pairs can drift.
  int levels = 1;
  int iterations = 30;       // at most, per level
  double epsilon = 1e-3;     // stop when the correlation coefficient gains less (0: never)
  int max_long_side = 1024;  // the finest level is shrunk to fit this long side
  // Both images are high-passed first (minus their Gaussian blur of this sigma, finest-level
  // pixels, scaled with the level): illumination that moves with the camera (vignetting, a
  // vehicle's lights) would otherwise pull the alignment towards the camera frame. A fine one
  // (1 px) keeps the texture's edges, which pin the geometry best, and drops the shading and
  // colour casts that differ between visits. 0 = off.
  double highpass_sigma = 1.0;
  // The high-passed images are then divided by their local RMS (over a Gaussian window of this
  // sigma, finest-level pixels, scaled with the level; regularised by a quarter of the image's
  // mean square added to the local one): light
  // that falls off across the view (lamps, attenuation with range, caustics) changes the
  // texture's contrast from one region to another and differently in each visit, which one
  // global gain cannot follow; normalised, every textured region weighs alike. 0 = off, and
  // ignored without the high-pass.
  double contrast_sigma_px = 8.0;
  // Robust second pass, at the finest level: once the alignment stops (converged or at the
  // iteration limit), the pixels whose neighbourhood does not correlate with the other image
  // (local NCC over a Gaussian window of σ robust_sigma_px finest-level pixels below
  // robust_ncc_ratio x the overlap's NCC) are left out and the alignment is run again from there
  // (up to `iterations` more). Seafloor that changed between the visits (a
  // colony grown or gone, moved sediment) has strong gradients that do not correlate, and they pull
  // the least-squares optimum off the truth. The second pass is kept only when it converges and
  // leaves at least a quarter of the overlap. It does not run after a first pass that reached
  // the iteration limit with the overlap's NCC at or below the start's: that one was diverging,
  // and the pixels that agree with where it ended would hold the second pass there.
  bool robust = true;
  double robust_sigma_px = 4.0;   // in [1, 50]
  double robust_ncc_ratio = 0.5;  // in [0, 1)
  // Empty when every field is in its range, else which is not ("levels must be in [1, 8]"):
  // levels in [1, 8], iterations in [1, 1000], epsilon finite and >= 0, max_long_side in [64,
  // 16384], highpass_sigma in [0, 1000], contrast_sigma_px in [0, 1000], robust_sigma_px in [1,
  // 50], robust_ncc_ratio in [0, 1).
  std::string Problem() const;
  bool operator==(const EccOptions&) const = default;
};

struct EccResult {
  bool success = false;
  std::string failure;  // why not, when !success
  cv::Matx33d H = cv::Matx33d::eye();
  // Overlap NCC (OverlapNcc) of the finest level, high-passed and contrast-normalised as the
  // ECC sees it, with the initial H (0 on failure).
  double ncc_before = 0;
  double ncc_after = 0;  // the same with the refined H
  int iterations = 0;    // made at the finest level (both passes when the second was kept)
  // The finest level stopped because the correlation gained less than epsilon, not at the
  // iteration limit: the robust pass's when it was kept (it is kept only so), else the first's.
  // A first pass at its limit may so be followed by a converged robust one.
  bool converged = false;
  // The robust pass's result was kept: the two NCCs are then over the pixels it kept, and
  // robust_excluded is the share of the finest level's overlap it left out (else 0).
  bool robust_kept = false;
  double robust_excluded = 0;
  // The finest level's first pass reached the iteration limit with the overlap's NCC at or below
  // where it started: it was diverging, and no robust pass ran after it.
  bool diverged = false;
};

// Maximises the enhanced correlation coefficient between `first` and `second` warped by H,
// starting from H0, on the pixels of `first` that H maps inside `second`, coarse to fine: the
// algorithm of cv::findTransformECC with MOTION_HOMOGRAPHY (Evangelidis and Psarakis, 2008: the
// same smoothing, mask, update and stopping rule), each iteration made in one pass over the
// overlap's pixels with exact bilinear sampling. Both images are 8-bit single channel. Never
// throws for data problems (no overlap, no convergence): success = false with a reason.
// Deterministic whatever the number of OpenCV threads. Options out of range (EccOptions::Problem)
// give success = false with the problem as the reason.
EccResult RefineHomographyEcc(const cv::Mat& first, const cv::Mat& second, const cv::Matx33d& H0,
                              const EccOptions& options = {});

// Zero-mean normalised cross-correlation of `first` and `second` warped into it by H (bilinear),
// over the pixels of `first` whose image lies inside `second` with a margin of 2 px (and, when
// `mask_first` is given, that are non-zero in it: 8-bit, the size of `first`); 0 with fewer
// than 16 such pixels.
// Images of one type, 8-bit or 32-bit float, single channel.
double OverlapNcc(const cv::Mat& first, const cv::Mat& second, const cv::Matx33d& H,
                  const cv::Mat& mask_first = {});

// H for images resized by (s1x, s1y) (first) and (s2x, s2y) (second) in the pixel-centre
// convention of io/image.h (u' = (u + 0.5) s - 0.5).
cv::Matx33d ScaleHomography(const cv::Matx33d& H, double s1x, double s1y, double s2x, double s2y);

}  // namespace underloc
