#include "underloc/geometry/photometric.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <vector>

namespace underloc {
namespace {

cv::Matx33d ScaleMatrix(double sx, double sy) {
  return {sx, 0, 0.5 * sx - 0.5, 0, sy, 0.5 * sy - 0.5, 0, 0, 1};
}

cv::Matx33d Normalised(cv::Matx33d H) {
  if (std::abs(H(2, 2)) > 1e-12) H *= 1.0 / H(2, 2);
  return H;
}

// Pixels of `first` (its size) that H maps inside `second`, shrunk by `margin` px.
cv::Mat OverlapMask(cv::Size first, cv::Size second, const cv::Matx33d& H, int margin) {
  const cv::Mat ones(second, CV_8U, cv::Scalar(255));
  cv::Mat mask;
  cv::warpPerspective(ones, mask, cv::Mat(H), first, cv::INTER_NEAREST | cv::WARP_INVERSE_MAP,
                      cv::BORDER_CONSTANT, 0);
  if (margin > 0)
    cv::erode(mask, mask,
              cv::getStructuringElement(cv::MORPH_RECT, {2 * margin + 1, 2 * margin + 1}));
  return mask;
}

// `m` as float minus its Gaussian blur of `sigma` px (none when sigma <= 0).
cv::Mat HighPass(const cv::Mat& m, double sigma) {
  cv::Mat f, blur;
  m.convertTo(f, CV_32F);
  if (sigma <= 0) return f;
  // A wide blur is as well made on a copy shrunk to sigma 2 px and enlarged again (cheaper).
  const double shrink = std::min(1.0, 2.0 / sigma);
  if (shrink < 1 && std::min(f.cols, f.rows) * shrink >= 16) {
    cv::Mat small;
    cv::resize(f, small, cv::Size(), shrink, shrink, cv::INTER_AREA);
    cv::GaussianBlur(small, small, cv::Size(0, 0), sigma * shrink, sigma * shrink,
                     cv::BORDER_REFLECT);
    cv::resize(small, blur, f.size(), 0, 0, cv::INTER_LINEAR);
  } else {
    cv::GaussianBlur(f, blur, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
  }
  return f - blur;
}

cv::Mat Resized(const cv::Mat& m, double s) {
  if (s == 1.0) return m;
  cv::Mat out;
  const cv::Size size(std::max(1, static_cast<int>(std::lround(m.cols * s))),
                      std::max(1, static_cast<int>(std::lround(m.rows * s))));
  cv::resize(m, out, size, 0, 0, cv::INTER_AREA);
  return out;
}

}  // namespace

cv::Matx33d ScaleHomography(const cv::Matx33d& H, double s1x, double s1y, double s2x, double s2y) {
  return Normalised(ScaleMatrix(s2x, s2y) * H * ScaleMatrix(s1x, s1y).inv());
}

double OverlapNcc(const cv::Mat& first, const cv::Mat& second, const cv::Matx33d& H) {
  const cv::Mat mask = OverlapMask(first.size(), second.size(), H, 2);
  if (cv::countNonZero(mask) < 16) return 0;
  cv::Mat warped;
  cv::warpPerspective(second, warped, cv::Mat(H), first.size(),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);
  cv::Mat a, b;
  first.convertTo(a, CV_32F);
  warped.convertTo(b, CV_32F);
  const cv::Scalar ma = cv::mean(a, mask), mb = cv::mean(b, mask);
  cv::subtract(a, ma, a, mask);
  cv::subtract(b, mb, b, mask);
  a.setTo(0, ~mask);
  b.setTo(0, ~mask);
  const double den = cv::norm(a) * cv::norm(b);
  return den > 0 ? a.dot(b) / den : 0;
}

EccResult RefineHomographyEcc(const cv::Mat& first, const cv::Mat& second, const cv::Matx33d& H0,
                              const EccOptions& o) {
  EccResult r;
  if (first.empty() || second.empty() || first.type() != CV_8U || second.type() != CV_8U) {
    r.failure = "ECC needs two non-empty 8-bit grey images";
    return r;
  }
  // The finest level fits max_long_side; each level halves the one below.
  const double fine1 =
      std::min(1.0, static_cast<double>(o.max_long_side) / std::max(first.cols, first.rows));
  const double fine2 =
      std::min(1.0, static_cast<double>(o.max_long_side) / std::max(second.cols, second.rows));
  cv::Matx33d H = Normalised(H0);
  for (int level = o.levels - 1; level >= 0; --level) {
    const double k = std::ldexp(1.0, -level);
    const double s1 = fine1 * k, s2 = fine2 * k;
    const double sigma = o.highpass_sigma > 0 ? std::max(1.0, o.highpass_sigma * k) : 0;
    const cv::Mat f = HighPass(Resized(first, s1), sigma);
    const cv::Mat s = HighPass(Resized(second, s2), sigma);
    if (std::min({f.cols, f.rows, s.cols, s.rows}) < 32) continue;  // too small to align
    // Per-axis factors as cv::resize made them.
    const double f1x = static_cast<double>(f.cols) / first.cols,
                 f1y = static_cast<double>(f.rows) / first.rows;
    const double f2x = static_cast<double>(s.cols) / second.cols,
                 f2y = static_cast<double>(s.rows) / second.rows;
    const cv::Matx33d Hl = ScaleHomography(H, f1x, f1y, f2x, f2y);
    if (cv::countNonZero(OverlapMask(f.size(), s.size(), Hl, 2)) < 0.05 * f.total()) {
      r.failure = "overlap too small for photometric alignment";
      return r;
    }
    if (level == 0) r.ncc_before = OverlapNcc(f, s, ScaleHomography(H0, f1x, f1y, f2x, f2y));
    // findTransformECC's mask marks the valid pixels of its INPUT image (`second`); it warps
    // the mask with the current estimate, so the overlap follows the warp. A 2-px border is left
    // out (interpolation there reads outside the image).
    cv::Mat valid(s.size(), CV_8U, cv::Scalar(0));
    valid(cv::Rect(2, 2, s.cols - 4, s.rows - 4)).setTo(255);
    cv::Mat warp(Hl);
    warp.convertTo(warp, CV_32F);
    try {
      cv::findTransformECC(f, s, warp, cv::MOTION_HOMOGRAPHY,
                           cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS,
                                            o.iterations, o.epsilon),
                           valid, 5);
    } catch (const cv::Exception& e) {
      r.failure = std::string("ECC did not converge: ") + e.what();
      return r;
    }
    cv::Matx33d Hn;
    warp.convertTo(cv::Mat(3, 3, CV_64F, Hn.val), CV_64F);
    for (double v : Hn.val)
      if (!std::isfinite(v)) {
        r.failure = "ECC gave a non-finite warp";
        return r;
      }
    H = ScaleHomography(Hn, 1 / f1x, 1 / f1y, 1 / f2x, 1 / f2y);
    if (level == 0) r.ncc_after = OverlapNcc(f, s, Hn);
  }
  r.H = H;
  r.success = true;
  return r;
}

}  // namespace underloc
