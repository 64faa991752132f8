#include "underloc/simulate/distortion.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "underloc/core/error.h"

namespace underloc::simulate {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Jacobian of DistortNormalised at (x, y): [a b; b d] (the model's Jacobian is symmetric).
void Jacobian(const cv::Vec<double, 5>& k, cv::Point2d p, double& a, double& b, double& d) {
  const double x = p.x, y = p.y, r2 = x * x + y * y;
  const double radial = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
  const double g = k[0] + r2 * (2 * k[1] + 3 * r2 * k[4]);  // d radial / d r2
  a = radial + 2 * x * x * g + 2 * k[2] * y + 6 * k[3] * x;
  b = 2 * x * y * g + 2 * k[2] * x + 2 * k[3] * y;
  d = radial + 2 * y * y * g + 6 * k[2] * y + 2 * k[3] * x;
}

// Normalised coordinates of pixel (x, y).
cv::Point2d Normalised(const cv::Matx33d& K, double x, double y) {
  return {(x - K(0, 2)) / K(0, 0), (y - K(1, 2)) / K(1, 1)};
}

// Largest normalised distance from the principal point to a corner pixel centre, + 2 px, which
// holds the one-pixel ring around the image too.
double ImageRadius(const CameraModel& c) {
  double r = 0;
  for (const double x : {0.0, c.width_px - 1.0})
    for (const double y : {0.0, c.height_px - 1.0})
      r = std::max(r, cv::norm(Normalised(c.K, x, y)));
  return r + 2.0 / std::min(c.K(0, 0), c.K(1, 1));
}

}  // namespace

cv::Point2d DistortNormalised(const cv::Vec<double, 5>& k, cv::Point2d p) {
  const double x = p.x, y = p.y, r2 = x * x + y * y;
  const double radial = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
  return {x * radial + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x),
          y * radial + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y};
}

cv::Point2d UndistortNormalised(const cv::Vec<double, 5>& k, cv::Point2d target) {
  constexpr double kTolerance = 1e-12;
  cv::Point2d u = target;
  cv::Point2d e = DistortNormalised(k, u) - target;
  double err = cv::norm(e);
  for (int it = 0; it < 100 && err >= kTolerance; ++it) {
    double a, b, d;
    Jacobian(k, u, a, b, d);
    const double det = a * d - b * b;
    if (!(std::abs(det) > 1e-300)) break;
    const cv::Point2d step(-(d * e.x - b * e.y) / det, -(a * e.y - b * e.x) / det);
    // Newton step, halved until the residual drops (keeps it on the monotonic branch).
    double s = 1;
    cv::Point2d next = u + step;
    cv::Point2d next_e = DistortNormalised(k, next) - target;
    for (int h = 0; h < 40 && !(cv::norm(next_e) < err); ++h) {
      s *= 0.5;
      next = u + s * step;
      next_e = DistortNormalised(k, next) - target;
    }
    if (!(cv::norm(next_e) < err)) break;
    u = next;
    e = next_e;
    err = cv::norm(e);
  }
  if (!(err < kTolerance)) {
    std::ostringstream ss;
    ss << "lens distortion cannot be inverted at normalised point (" << target.x << ", " << target.y
       << ") (residual " << err << ")";
    throw Error(ss.str());
  }
  return u;
}

DistortionCoverage CheckDistortionCoverage(const CameraModel& c) {
  DistortionCoverage out;
  const double f = std::min(c.K(0, 0), c.K(1, 1));
  const double R = ImageRadius(c);
  out.image_radius_px = R * f;
  if (!c.HasDistortion()) return out;
  // Rings of undistorted points, outwards from the principal point: the Jacobian must stay
  // positive until a whole ring maps outside the image radius.
  constexpr int kAngles = 96;
  constexpr int kRingsPerRadius = 500;
  const double dr = R / kRingsPerRadius;
  for (int i = 1; i <= 10 * kRingsPerRadius; ++i) {
    const double r = i * dr;
    double min_rd = std::numeric_limits<double>::infinity();
    for (int j = 0; j < kAngles; ++j) {
      const double t = 2 * kPi * j / kAngles;
      const cv::Point2d p(r * std::cos(t), r * std::sin(t));
      double a, b, d;
      Jacobian(c.distortion, p, a, b, d);
      const double rd = cv::norm(DistortNormalised(c.distortion, p));
      if (!(a * d - b * b > 0)) {
        out.ok = false;
        out.fold_radius_px = rd * f;
        std::ostringstream ss;
        ss << "it folds back " << std::lround(rd * f)
           << " px from the principal point, inside the image (corners at "
           << std::lround(out.image_radius_px) << " px): not monotonic";
        out.problem = ss.str();
        return out;
      }
      min_rd = std::min(min_rd, rd);
    }
    if (min_rd >= R) return out;
  }
  out.ok = false;
  out.problem = "it never reaches the image corners (" + std::to_string(out.image_radius_px) +
                " px) within 10 times the ideal field of view";
  return out;
}

DistortionRemap MakeDistortionRemap(const CameraModel& c, int pad_px) {
  const int w = c.width_px, h = c.height_px;
  const double fx = c.K(0, 0), fy = c.K(1, 1), cx = c.K(0, 2), cy = c.K(1, 2);
  cv::Mat map(h, w, CV_64FC2);
  // Exceptions must not leave the parallel region: the first message is rethrown after it.
  std::string error;
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y) {
    auto* row = map.ptr<cv::Vec2d>(y);
    try {
      for (int x = 0; x < w; ++x) {
        const cv::Point2d u = UndistortNormalised(c.distortion, Normalised(c.K, x, y));
        row[x] = {fx * u.x + cx, fy * u.y + cy};
      }
    } catch (const std::exception& e) {
#pragma omp critical(underloc_distortion_remap)
      if (error.empty()) error = e.what();
    }
  }
  if (!error.empty()) throw Error(error);
  double lo[2] = {0, 0}, hi[2] = {w - 1.0, h - 1.0};
  for (int y = 0; y < h; ++y) {
    const auto* row = map.ptr<cv::Vec2d>(y);
    for (int x = 0; x < w; ++x)
      for (int a = 0; a < 2; ++a) {
        lo[a] = std::min(lo[a], row[x][a]);
        hi[a] = std::max(hi[a], row[x][a]);
      }
  }
  // One extra pixel so that every bilinear sample has both neighbours inside the view.
  const int pad = std::max(0, pad_px) + 1;
  DistortionRemap r;
  r.left = static_cast<int>(std::ceil(-lo[0])) + pad;
  r.top = static_cast<int>(std::ceil(-lo[1])) + pad;
  const int right = static_cast<int>(std::ceil(hi[0] - (w - 1))) + pad;
  const int bottom = static_cast<int>(std::ceil(hi[1] - (h - 1))) + pad;
  r.view.width_px = w + r.left + right;
  r.view.height_px = h + r.top + bottom;
  r.view.K = c.K;
  r.view.K(0, 2) += r.left;
  r.view.K(1, 2) += r.top;
  map += cv::Scalar(r.left, r.top);
  r.map = map;
  return r;
}

namespace {

template <class Pixel>
void Sample(const cv::Mat& src, const cv::Mat& map, cv::Mat& dst) {
  const int xmax = src.cols - 2, ymax = src.rows - 2;
#pragma omp parallel for schedule(static)
  for (int y = 0; y < map.rows; ++y) {
    const auto* m = map.ptr<cv::Vec2d>(y);
    auto* out = dst.ptr<Pixel>(y);
    for (int x = 0; x < map.cols; ++x) {
      const int x0 = std::clamp(static_cast<int>(std::floor(m[x][0])), 0, xmax);
      const int y0 = std::clamp(static_cast<int>(std::floor(m[x][1])), 0, ymax);
      const double ax = std::clamp(m[x][0] - x0, 0.0, 1.0);
      const double ay = std::clamp(m[x][1] - y0, 0.0, 1.0);
      const Pixel* r0 = src.ptr<Pixel>(y0) + x0;
      const Pixel* r1 = src.ptr<Pixel>(y0 + 1) + x0;
      for (int ch = 0; ch < 3; ++ch) {
        const double v = (r0[0][ch] * (1 - ax) + r0[1][ch] * ax) * (1 - ay) +
                         (r1[0][ch] * (1 - ax) + r1[1][ch] * ax) * ay;
        out[x][ch] = cv::saturate_cast<typename Pixel::value_type>(v);
      }
    }
  }
}

}  // namespace

cv::Mat ApplyDistortion(const cv::Mat& ideal, const DistortionRemap& remap) {
  if (ideal.size() != cv::Size(remap.view.width_px, remap.view.height_px))
    throw Error("ApplyDistortion: the ideal image is not the size of the remap's view");
  cv::Mat out(remap.map.size(), ideal.type());
  if (ideal.type() == CV_8UC3)
    Sample<cv::Vec3b>(ideal, remap.map, out);
  else if (ideal.type() == CV_32FC3)
    Sample<cv::Vec3f>(ideal, remap.map, out);
  else
    throw Error("ApplyDistortion: expected a CV_8UC3 or CV_32FC3 image");
  return out;
}

double UndistortedHalfDiagonal(const CameraModel& c) {
  const int w = c.width_px, h = c.height_px;
  double r = 0;
  auto at = [&](double x, double y) {
    r = std::max(r, cv::norm(UndistortNormalised(c.distortion, Normalised(c.K, x, y))));
  };
  for (int x = -1; x <= w; ++x) {
    at(x, -1);
    at(x, h);
  }
  for (int y = -1; y <= h; ++y) {
    at(-1, y);
    at(w, y);
  }
  return r;
}

}  // namespace underloc::simulate
