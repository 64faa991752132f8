#pragma once
// Image formation: the map warped into the camera by the exact homography, then water optics.
//
// Geometry: image pixel x shows map point H_map_to_image^-1 x (bilinear sampling; with supersample
// N the image is rendered at N x N samples per pixel, sample (i, j) at pixel
// ((i - (N-1)/2) / N, ...), and box-averaged, which is centred on the pixel and moves nothing).
// Photometry (per pixel, linear RGB, channel c, range d from camera to seafloor along the ray):
//   I_c = vig * [ J_c * E_c * exp(-beta^D_c d) + B_c (1 - exp(-beta^B_c d)) ]
//   E_c = lamp_c cos^n(off lamp axis) cos(incidence) exp(-beta^D_c d_lamp) / d_lamp^2
//         + ambient_c (1 + caustics)
// then exposure/white balance (fixed per image from the centre pixel of a grey seafloor), motion
// blur along the track (symmetric kernel), shot + read noise, sRGB encoding. None of it moves
// pixels. Lens distortion (camera.k1 .. k3), when set, moves pixels after the blur and before the
// noise (see RenderImage).
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <random>

#include "underloc/simulate/distortion.h"
#include "underloc/simulate/options.h"
#include "underloc/simulate/survey.h"

namespace underloc::simulate {

// Water and light of one visit, drawn from OpticsOptions.
struct VisitOptics {
  std::array<double, 3> beta_d{};       // direct attenuation per m (R, G, B)
  std::array<double, 3> beta_b{};       // backscatter coefficient per m (R, G, B)
  std::array<double, 3> veiling{};      // B_inf (R, G, B), linear
  std::array<double, 3> lamp_rgb{};     // lamp irradiance at 1 m (R, G, B)
  std::array<double, 3> ambient_rgb{};  // daylight (R, G, B)
  double turbidity = 1;
  double caustics_phase = 0;
};

VisitOptics SampleVisitOptics(const OpticsOptions& options, std::mt19937_64& rng);

// Geometric part only: the map seen through H_map_to_image (8-bit BGR, camera size).
cv::Mat WarpMap(const cv::Mat& map_bgr, const cv::Matx33d& H_map_to_image, cv::Size image_size,
                int supersample);

// The full image: WarpMap, then (if options.enabled) the water optics above with noise drawn from
// `noise_seed`. `time_s` animates caustics. A camera with lens distortion shows the ideal render
// (water, light and blur included) distorted by its model, then gets the sensor noise: the ideal
// view of remap->view is rendered and sampled at remap->map (distortion.h). `remap` must be
// MakeDistortionRemap(camera, DistortionPadPx(options)); nullptr computes it here (once per camera
// is enough, it does not depend on the pose).
cv::Mat RenderImage(const cv::Mat& map_bgr, const MapGeometry& geom, const CameraModel& camera,
                    const CameraPose& pose, const VisitOptics& visit_optics,
                    const OpticsOptions& options, int supersample, std::uint64_t noise_seed,
                    double time_s, const DistortionRemap* remap = nullptr);

// Pixels the ideal view of a distorted camera extends beyond the undistorted locations, so that
// motion blur does not reach the view's border.
int DistortionPadPx(const OpticsOptions& options);

// Map pixel -> image pixel homography of a pose (= WorldToImageHomography * MetresToMap^-1). Its
// third coordinate is the point's depth along the optical axis (positive in front of the camera).
cv::Matx33d MapToImageHomography(const MapGeometry& geom, const CameraModel& camera,
                                 const CameraPose& pose);

}  // namespace underloc::simulate
