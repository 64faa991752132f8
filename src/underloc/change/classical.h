#pragma once
// Classical, model-free segmentation of "benthic structure" vs background, the offline default
// mask source. Method:
//   1. SLIC superpixels (OpenCV contrib ximgproc, SLICO variant) on a Gaussian-smoothed CIE Lab
//      image;
//   2. per superpixel: mean L, a, b and texture (mean Sobel gradient magnitude of L);
//   3. the background model is the area-weighted median of those features over the image (the
//      dominant sand / bare substrate, assumed to cover at least half of the image), the spread
//      is the area-weighted median absolute deviation (floored per feature);
//   4. a superpixel is structure when its robust distance to the background exceeds
//      `distance_thresh`;
//   5. morphological opening, then components smaller than min_region_px are dropped and holes
//      smaller than it filled. Connected components of the result are the instances.
// Good for: scenes of distinct colonies, rocks or objects on a fairly uniform substrate (sand,
// rubble, bare rock), as in many AUV surveys; it gives the demo and the tests masks with no model.
// Not good for: scenes where structure covers most of the frame (the "background" is then the
// structure), strong illumination gradients (vignetting, strobes) not removed beforehand,
// camouflaged organisms of substrate colour, or telling classes apart (it has two: background and
// structure). It is not a substitute for SAM2 or a trained segmenter.
#include <opencv2/core.hpp>
#include <string>

#include "underloc/change/masks.h"

namespace underloc::change {

struct ClassicalOptions {
  int region_size_px = 20;          // SLIC superpixel side, 4..200 px
  float ruler = 10.0f;              // SLIC compactness (used by SLIC/MSLIC; SLICO adapts), > 0
  int iterations = 10;              // SLIC iterations, 1..100
  double blur_sigma_px = 1.0;       // Gaussian smoothing before SLIC, 0 = none, 0..10
  double flatten_sigma_frac = 0.0;  // illumination flattening: L minus its Gaussian blur of
                                    // sigma = this x the long image side (mean kept); 0 = off,
                                    // 0..1
  double distance_thresh = 3.0;     // robust distance (in MAD units) above which a superpixel is
                                    // structure, > 0
  double texture_weight = 1.0;      // weight of the texture feature in the distance, >= 0
  double min_spread = 2.0;          // floor of the per-feature spread (Lab units / gradient), > 0
  int open_radius_px = 2;           // opening radius of the structure mask, 0..20
  int min_region_px = 100;          // smaller structure components / holes are removed, >= 0

  void Check() const;
};

// Segments one BGR (8-bit, 3-channel) image. Returns merged (structure = 255), instances
// (connected components of structure) and a two-class label map (0 background, 1 structure)
// with ClassTable {0 background, 1 structure}. Deterministic.
ImageMasks SegmentClassical(const cv::Mat& bgr, const ClassicalOptions& options);

// The two-class table SegmentClassical uses.
ClassTable ClassicalClassTable();

}  // namespace underloc::change
