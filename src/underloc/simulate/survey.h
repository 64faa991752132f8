#pragma once
// Camera, map geometry and survey trajectories of the simulator.
//
// Frames: world x east, y north, z up [m]; seafloor plane z = 0. Camera frame: x right in the
// image, y down in the image, z along the optical axis (OpenCV). A nadir camera with heading psi
// (compass, deg) has its image "up" pointing along psi. The map is an image of the seafloor plane:
// map pixel (u, v) (centres at integers) is world (x0_m + u * metres_per_px, y0_m - v *
// metres_per_px), so the map is north-up.
#include <algorithm>
#include <cstdint>
#include <iterator>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "underloc/simulate/options.h"

namespace underloc::simulate {

struct MapGeometry {
  double metres_per_px = 0.004;  // size of one map pixel [m]
  double x0_m = 0;               // world x of the centre of map column 0 [m]
  double y0_m = 0;               // world y of the centre of map row 0 (the northern edge) [m]
  int width_px = 0;
  int height_px = 0;
  // 3x3 transform world metres (x, y, 1) -> map pixel (u, v, 1).
  cv::Matx33d MetresToMap() const;
  cv::Point2d ToMap(cv::Point2d xy_m) const;
  cv::Point2d ToMetres(cv::Point2d uv_px) const;
};

// Map covering the site plus a margin wide enough for every camera footprint. The pixel size is the
// requested map.resolution_mm, enlarged when the map would exceed map.max_megapixels.
MapGeometry MakeMapGeometry(const SimulatorOptions& options);

struct CameraModel {
  cv::Matx33d K;  // intrinsics; principal point at ((w-1)/2, (h-1)/2) with integer pixel centres
  int width_px = 0;
  int height_px = 0;
  // Lens distortion, OpenCV order k1 k2 p1 p2 k3 (distortion.h); all 0 = ideal pinhole.
  cv::Vec<double, 5> distortion;
  bool HasDistortion() const {
    return std::any_of(std::begin(distortion.val), std::end(distortion.val),
                       [](double k) { return k != 0.0; });
  }
};
// K from the image size and hfov, distortion from camera.k1 .. k3.
CameraModel MakeCamera(const CameraOptions& options);

struct CameraPose {
  cv::Vec3d centre_m;          // camera centre; z = altitude above the seafloor
  cv::Matx33d R_world_camera;  // rotation camera frame -> world frame
  double heading_deg = 0;      // yaw (compass) of the image "up" direction
  double pitch_deg = 0;        // rotation about the camera x axis
  double roll_deg = 0;         // rotation about the camera y axis
  std::int64_t ts_ns = 0;      // timestamp [ns]
};

// Rotation of a downward camera with image-up along `heading_deg`, then pitch about camera x and
// roll about camera y.
cv::Matx33d CameraRotation(double heading_deg, double pitch_deg, double roll_deg);

// Homography world plane metres (x, y, 1) -> image pixel. Throws when the plane is behind the
// camera.
cv::Matx33d WorldToImageHomography(const CameraModel& camera, const CameraPose& pose);

// Quaternion (qx, qy, qz, qw) of a rotation matrix, qw >= 0.
cv::Vec4d RotationToQuaternion(const cv::Matx33d& R);

// Per-visit survey plan (sampled from the options and the visit's RNG).
struct VisitPlan {
  int visit = 1;
  Pattern pattern = Pattern::kLawnmower;
  double heading_deg = 0;     // direction of the survey lines
  double altitude_m = 2;      // mean altitude
  cv::Rect2d region_m;        // area the pattern covers (before the offset)
  cv::Point2d offset_m;       // shift of the whole pattern
  double line_spacing_m = 1;  // lawnmower/transect line spacing, spiral turn spacing
  std::int64_t start_ns = 0;  // timestamp of the visit's first image
};

VisitPlan PlanVisit(const SimulatorOptions& options, const CameraModel& camera, int visit,
                    double visit1_heading_deg, std::mt19937_64& rng);

// Camera poses of one visit: images_per_visit samples equally spaced by arc length along the
// pattern, yaw following the track plus jitter, smooth altitude/attitude noise.
std::vector<CameraPose> SampleTrajectory(const SimulatorOptions& options, const VisitPlan& plan,
                                         std::mt19937_64& rng);

// The path of a plan as a polyline (metres), before sampling. Exposed for tests.
std::vector<cv::Point2d> PlanPath(const VisitPlan& plan, int transect_lines);

}  // namespace underloc::simulate
