#include "underloc/simulate/survey.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "underloc/core/error.h"
#include "underloc/simulate/distortion.h"

namespace underloc::simulate {
namespace {

constexpr double kPi = 3.14159265358979323846;
double Rad(double deg) { return deg * kPi / 180.0; }
double Deg(double rad) { return rad * 180.0 / kPi; }

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

// Smooth zero-mean noise: AR(1) with correlation rho between consecutive samples and stationary
// standard deviation sigma.
std::vector<double> Ar1(std::mt19937_64& rng, int n, double sigma, double rho) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> out(n);
  double x = sigma * g(rng);
  const double k = std::sqrt(1 - rho * rho) * sigma;
  for (int i = 0; i < n; ++i) {
    out[i] = x;
    x = rho * x + k * g(rng);
  }
  return out;
}

double FootprintWidth(const CameraModel& camera, double altitude_m) {
  return altitude_m * camera.width_px / camera.K(0, 0);
}

// Clip the line p + s*d (|d| = 1) to the rectangle; returns false when it misses.
bool ClipLine(cv::Point2d p, cv::Point2d d, const cv::Rect2d& r, double& s0, double& s1) {
  s0 = -std::numeric_limits<double>::infinity();
  s1 = std::numeric_limits<double>::infinity();
  const double lo[2] = {r.x, r.y}, hi[2] = {r.x + r.width, r.y + r.height};
  const double pp[2] = {p.x, p.y}, dd[2] = {d.x, d.y};
  for (int a = 0; a < 2; ++a) {
    if (std::abs(dd[a]) < 1e-12) {
      if (pp[a] < lo[a] || pp[a] > hi[a]) return false;
      continue;
    }
    double t0 = (lo[a] - pp[a]) / dd[a], t1 = (hi[a] - pp[a]) / dd[a];
    if (t0 > t1) std::swap(t0, t1);
    s0 = std::max(s0, t0);
    s1 = std::min(s1, t1);
  }
  return s1 > s0;
}

}  // namespace

cv::Matx33d MapGeometry::MetresToMap() const {
  const double k = 1.0 / metres_per_px;
  return {k, 0, -x0_m * k, 0, -k, y0_m * k, 0, 0, 1};
}

cv::Point2d MapGeometry::ToMap(cv::Point2d p) const {
  return {(p.x - x0_m) / metres_per_px, (y0_m - p.y) / metres_per_px};
}

cv::Point2d MapGeometry::ToMetres(cv::Point2d uv) const {
  return {x0_m + uv.x * metres_per_px, y0_m - uv.y * metres_per_px};
}

MapGeometry MakeMapGeometry(const SimulatorOptions& o) {
  const CameraModel cam = MakeCamera(o.camera);
  const auto& u = o.survey;
  const double alt_max = u.altitude_m + u.revisit_altitude_change_m + 4 * u.altitude_noise_m;
  const double tx = (cam.width_px / 2.0) / cam.K(0, 0), ty = (cam.height_px / 2.0) / cam.K(1, 1);
  double half_diag = std::atan(std::sqrt(tx * tx + ty * ty));
  // Barrel distortion shows more of the seafloor than the ideal view.
  if (cam.HasDistortion()) half_diag = std::max(half_diag, std::atan(UndistortedHalfDiagonal(cam)));
  const double tilt = Rad(3.0 * std::sqrt(2.0) * u.attitude_jitter_deg);
  const double reach = alt_max * std::tan(std::min(half_diag + tilt, Rad(75)));
  const double margin = reach + u.revisit_offset_m + 0.1;
  const double extent = o.site.size_m + 2 * margin;
  MapGeometry g;
  g.metres_per_px = o.map.resolution_mm / 1000.0;
  const double max_px = o.map.max_megapixels * 1e6;
  if ((extent / g.metres_per_px) * (extent / g.metres_per_px) > max_px)
    g.metres_per_px = extent / std::sqrt(max_px);
  g.width_px = g.height_px = static_cast<int>(std::ceil(extent / g.metres_per_px)) + 1;
  g.x0_m = -margin;
  g.y0_m = o.site.size_m + margin;
  return g;
}

CameraModel MakeCamera(const CameraOptions& o) {
  CameraModel c;
  c.width_px = o.width_px;
  c.height_px = o.height_px;
  const double f = (o.width_px / 2.0) / std::tan(Rad(o.hfov_deg) / 2.0);
  c.K = {f, 0, (o.width_px - 1) / 2.0, 0, f, (o.height_px - 1) / 2.0, 0, 0, 1};
  c.distortion = {o.k1, o.k2, o.p1, o.p2, o.k3};
  return c;
}

cv::Matx33d CameraRotation(double heading_deg, double pitch_deg, double roll_deg) {
  const double h = Rad(heading_deg);
  // Columns: camera x (image right), y (image down), z (optical axis, pointing down).
  const cv::Matx33d Rh(std::cos(h), -std::sin(h), 0,   //
                       -std::sin(h), -std::cos(h), 0,  //
                       0, 0, -1);
  const double p = Rad(pitch_deg), r = Rad(roll_deg);
  const cv::Matx33d Rx(1, 0, 0, 0, std::cos(p), -std::sin(p), 0, std::sin(p), std::cos(p));
  const cv::Matx33d Ry(std::cos(r), 0, std::sin(r), 0, 1, 0, -std::sin(r), 0, std::cos(r));
  return Rh * Rx * Ry;
}

cv::Matx33d WorldToImageHomography(const CameraModel& camera, const CameraPose& pose) {
  const cv::Matx33d Rcw = pose.R_world_camera.t();
  const cv::Vec3d t = -(Rcw * pose.centre_m);
  const cv::Vec3d axis = pose.R_world_camera * cv::Vec3d(0, 0, 1);
  if (pose.centre_m[2] <= 0 || axis[2] >= 0)
    throw Error("camera pose does not look down at the seafloor (altitude " +
                std::to_string(pose.centre_m[2]) + " m)");
  const cv::Matx33d M(Rcw(0, 0), Rcw(0, 1), t[0], Rcw(1, 0), Rcw(1, 1), t[1], Rcw(2, 0), Rcw(2, 1),
                      t[2]);
  return camera.K * M;
}

cv::Vec4d RotationToQuaternion(const cv::Matx33d& R) {
  double qw, qx, qy, qz;
  const double tr = R(0, 0) + R(1, 1) + R(2, 2);
  if (tr > 0) {
    const double s = std::sqrt(tr + 1.0) * 2;
    qw = 0.25 * s;
    qx = (R(2, 1) - R(1, 2)) / s;
    qy = (R(0, 2) - R(2, 0)) / s;
    qz = (R(1, 0) - R(0, 1)) / s;
  } else if (R(0, 0) > R(1, 1) && R(0, 0) > R(2, 2)) {
    const double s = std::sqrt(1.0 + R(0, 0) - R(1, 1) - R(2, 2)) * 2;
    qw = (R(2, 1) - R(1, 2)) / s;
    qx = 0.25 * s;
    qy = (R(0, 1) + R(1, 0)) / s;
    qz = (R(0, 2) + R(2, 0)) / s;
  } else if (R(1, 1) > R(2, 2)) {
    const double s = std::sqrt(1.0 + R(1, 1) - R(0, 0) - R(2, 2)) * 2;
    qw = (R(0, 2) - R(2, 0)) / s;
    qx = (R(0, 1) + R(1, 0)) / s;
    qy = 0.25 * s;
    qz = (R(1, 2) + R(2, 1)) / s;
  } else {
    const double s = std::sqrt(1.0 + R(2, 2) - R(0, 0) - R(1, 1)) * 2;
    qw = (R(1, 0) - R(0, 1)) / s;
    qx = (R(0, 2) + R(2, 0)) / s;
    qy = (R(1, 2) + R(2, 1)) / s;
    qz = 0.25 * s;
  }
  cv::Vec4d q(qx, qy, qz, qw);
  q /= cv::norm(q);
  if (q[3] < 0) q = -q;
  return q;
}

VisitPlan PlanVisit(const SimulatorOptions& o, const CameraModel& camera, int visit,
                    double visit1_heading_deg, std::mt19937_64& rng) {
  const auto& u = o.survey;
  const double S = o.site.size_m;
  VisitPlan p;
  p.visit = visit;
  p.pattern = u.pattern;
  if (visit == 1) {
    p.heading_deg = u.heading_deg;
    p.altitude_m = u.altitude_m;
  } else {
    p.heading_deg = visit1_heading_deg +
                    Uniform(rng, -u.revisit_heading_change_deg, u.revisit_heading_change_deg);
    p.altitude_m =
        u.altitude_m + Uniform(rng, -u.revisit_altitude_change_m, u.revisit_altitude_change_m);
    p.offset_m = {Uniform(rng, -u.revisit_offset_m, u.revisit_offset_m),
                  Uniform(rng, -u.revisit_offset_m, u.revisit_offset_m)};
  }
  p.region_m = {0, 0, S, S};
  if (u.overlap == Overlap::kPartial) {
    const double w = (1 + u.overlap_fraction) / 2 * S;
    p.region_m = visit % 2 == 1 ? cv::Rect2d(0, 0, w, S) : cv::Rect2d(S - w, 0, w, S);
  } else if (u.overlap == Overlap::kCrossing && visit > 1) {
    p.pattern = Pattern::kTransect;
  }
  p.line_spacing_m = std::max(0.05, FootprintWidth(camera, p.altitude_m) * (1 - u.sidelap));
  // Visits a year apart, starting at a random time of day.
  const std::int64_t day_ns = 86400LL * 1000000000LL;
  p.start_ns = 1500000000LL * 1000000000LL + (visit - 1) * 365 * day_ns +
               static_cast<std::int64_t>(Uniform(rng, 0, 0.5) * day_ns);
  return p;
}

std::vector<cv::Point2d> PlanPath(const VisitPlan& p, int transect_lines) {
  const cv::Rect2d& r = p.region_m;
  const cv::Point2d c(r.x + r.width / 2, r.y + r.height / 2);
  const double h = Rad(p.heading_deg);
  const cv::Point2d f(std::sin(h), std::cos(h)), n(std::cos(h), -std::sin(h));
  std::vector<cv::Point2d> path;
  if (p.pattern == Pattern::kSpiral) {
    const double rmax = std::min(r.width, r.height) / 2;
    const double b = p.line_spacing_m / (2 * kPi);
    const double theta_max = rmax / b;
    for (double th = 0; th <= theta_max;) {
      const double rad = b * th;
      const double a = h + th;
      path.push_back(c + cv::Point2d(std::sin(a), std::cos(a)) * rad);
      th += std::min(0.2, 0.01 / std::max(rad, 0.01));
    }
  } else {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const cv::Point2d q :
         {r.tl(), r.br(), cv::Point2d(r.x + r.width, r.y), cv::Point2d(r.x, r.y + r.height)}) {
      const double o = (q - c).dot(n);
      lo = std::min(lo, o);
      hi = std::max(hi, o);
    }
    int count = p.pattern == Pattern::kTransect
                    ? transect_lines
                    : std::max(1, static_cast<int>(std::ceil((hi - lo) / p.line_spacing_m)));
    bool forward = true;
    for (int k = 0; k < count; ++k) {
      const double o = (k - (count - 1) / 2.0) * p.line_spacing_m;
      double s0, s1;
      if (!ClipLine(c + n * o, f, r, s0, s1)) continue;
      const cv::Point2d a = c + n * o + f * s0, b = c + n * o + f * s1;
      if (forward) {
        path.push_back(a);
        path.push_back(b);
      } else {
        path.push_back(b);
        path.push_back(a);
      }
      forward = !forward;
    }
  }
  if (path.empty()) path.push_back(c);
  for (auto& q : path) q += p.offset_m;
  return path;
}

std::vector<CameraPose> SampleTrajectory(const SimulatorOptions& o, const VisitPlan& plan,
                                         std::mt19937_64& rng) {
  const auto& u = o.survey;
  const int n = o.site.images_per_visit;
  const std::vector<cv::Point2d> path = PlanPath(plan, u.transect_lines);
  std::vector<double> cum(path.size(), 0.0);
  for (size_t i = 1; i < path.size(); ++i) cum[i] = cum[i - 1] + cv::norm(path[i] - path[i - 1]);
  const double length = cum.back();
  const std::vector<double> dz = Ar1(rng, n, u.altitude_noise_m, 0.95);
  const std::vector<double> pitch = Ar1(rng, n, u.attitude_jitter_deg, 0.7);
  const std::vector<double> roll = Ar1(rng, n, u.attitude_jitter_deg, 0.7);
  const std::vector<double> yaw = Ar1(rng, n, u.yaw_jitter_deg, 0.8);
  std::vector<CameraPose> poses(n);
  size_t seg = 1;
  for (int i = 0; i < n; ++i) {
    const double s = length * (i + 0.5) / n;
    cv::Point2d pos = path[0],
                dir(std::sin(Rad(plan.heading_deg)), std::cos(Rad(plan.heading_deg)));
    if (path.size() > 1) {
      while (seg + 1 < path.size() && cum[seg] < s) ++seg;
      const double len = cum[seg] - cum[seg - 1];
      const double t = len > 0 ? (s - cum[seg - 1]) / len : 0;
      pos = path[seg - 1] + (path[seg] - path[seg - 1]) * t;
      // Use the direction of the nearest non-degenerate segment.
      size_t k = seg;
      while (k + 1 < path.size() && cv::norm(path[k] - path[k - 1]) < 1e-9) ++k;
      if (cv::norm(path[k] - path[k - 1]) > 1e-9) dir = path[k] - path[k - 1];
    }
    CameraPose& pose = poses[i];
    pose.heading_deg = Deg(std::atan2(dir.x, dir.y)) + yaw[i];
    pose.pitch_deg = pitch[i];
    pose.roll_deg = roll[i];
    pose.centre_m = {pos.x, pos.y, std::max(0.2, plan.altitude_m + dz[i])};
    pose.R_world_camera = CameraRotation(pose.heading_deg, pose.pitch_deg, pose.roll_deg);
    pose.ts_ns = plan.start_ns + static_cast<std::int64_t>(std::llround(s / u.speed_m_s * 1e9));
  }
  return poses;
}

}  // namespace underloc::simulate
