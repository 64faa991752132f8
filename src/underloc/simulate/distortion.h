#pragma once
// Lens distortion of the simulated camera: OpenCV's radial-tangential model (k1 k2 p1 p2 k3), in
// original pixels with the camera's K. For a normalised undistorted point (x, y) = K^-1 pixel,
// r^2 = x^2 + y^2:
//   x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
//   y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
// and the distorted pixel is K (x_d, y_d, 1). A distorted image shows at pixel p what the ideal
// pinhole image shows at its undistorted location, so cv::undistort(image, K, D, K) gives back the
// ideal image, the frame every truth (homographies, masks, labels) is in.
#include <opencv2/core.hpp>
#include <string>

#include "underloc/simulate/survey.h"

namespace underloc::simulate {

// Normalised undistorted point -> normalised distorted point.
cv::Point2d DistortNormalised(const cv::Vec<double, 5>& k1k2p1p2k3, cv::Point2d xy);

// Inverse of DistortNormalised by Newton's method, converged to |residual| < 1e-12 (normalised
// units, far below 1e-6 px for any focal length the options allow). Throws underloc::Error when it
// does not converge, which Check()ed options rule out.
cv::Point2d UndistortNormalised(const cv::Vec<double, 5>& k1k2p1p2k3, cv::Point2d xy_distorted);

// Whether the distortion of `camera` maps the ideal image plane one-to-one onto its whole image:
// the Jacobian of DistortNormalised stays positive (no fold) on a disk of undistorted points whose
// image covers every pixel of the distorted image (out to one pixel beyond its corners).
struct DistortionCoverage {
  bool ok = true;
  double image_radius_px = 0;  // distance from the principal point to the farthest corner, + 1 px
  double fold_radius_px = 0;   // !ok: distorted radius where the mapping stops being monotonic
  std::string problem;         // !ok: what went wrong, in words
};
DistortionCoverage CheckDistortionCoverage(const CameraModel& camera);

// For every pixel of the distorted image of `camera`, the pixel of a larger ideal pinhole view
// (`view`: same focal lengths, principal point shifted by (left, top)) that it shows. The view
// holds every undistorted location with more than `pad_px` pixels to spare on each side.
struct DistortionRemap {
  CameraModel view;  // ideal pinhole camera to render (no distortion)
  int left = 0, top = 0;
  cv::Mat map;  // CV_32FC2, camera size: (x, y) in `view` pixels for each distorted pixel
};
DistortionRemap MakeDistortionRemap(const CameraModel& camera, int pad_px);

// The image of `camera` from an ideal render of remap.view: bilinear samples at remap.map (double
// precision weights). `ideal` is CV_8UC3 or CV_32FC3; the result has the same type.
cv::Mat ApplyDistortion(const cv::Mat& ideal, const DistortionRemap& remap);

// Largest undistorted normalised radius of the ring of pixels just outside the distorted image,
// which bounds what any of its pixels sees (the ideal corner radius, + 1 px, without distortion).
double UndistortedHalfDiagonal(const CameraModel& camera);

}  // namespace underloc::simulate
