#include "underloc/change/detect.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"

namespace underloc::change {

ThresholdMethod ParseThresholdMethod(const std::string& name) {
  if (name == "noise") return ThresholdMethod::kNoise;
  if (name == "otsu") return ThresholdMethod::kOtsu;
  throw OptionError("change threshold method '" + name + "' unknown; allowed: noise, otsu");
}

std::string ThresholdMethodName(ThresholdMethod m) {
  return m == ThresholdMethod::kOtsu ? "otsu" : "noise";
}

NormFit ParseNormFit(const std::string& name) {
  if (name == "auto") return NormFit::kAuto;
  if (name == "database_on_query") return NormFit::kDatabaseOnQuery;
  if (name == "query_on_database") return NormFit::kQueryOnDatabase;
  throw OptionError("norm_fit '" + name +
                    "' unknown; allowed: auto, database_on_query, query_on_database");
}

std::string NormFitName(NormFit f) {
  switch (f) {
    case NormFit::kDatabaseOnQuery:
      return "database_on_query";
    case NormFit::kQueryOnDatabase:
      return "query_on_database";
    case NormFit::kAuto:
      return "auto";
  }
  return "auto";
}

void DetectOptions::Check() const {
  auto fail = [](const std::string& m) { throw OptionError("DetectOptions." + m); };
  if (norm_degree < 0 || norm_degree > 3) fail("norm_degree must be in 0..3");
  if (norm_iterations < 1 || norm_iterations > 20) fail("norm_iterations must be in 1..20");
  if (!(norm_reject_sigma > 0.0)) fail("norm_reject_sigma must be > 0");
  if (norm_grid_px < 1 || norm_grid_px > 64) fail("norm_grid_px must be in 1..64");
  if (!(tolerance_px >= 0.0 && tolerance_px <= 5.0)) fail("tolerance_px must be in [0, 5]");
  if (!(colour_sigma_px >= 0.0 && colour_sigma_px <= 20.0))
    fail("colour_sigma_px must be in [0, 20]");
  if (scales < 0 || scales > 5) fail("scales must be in 0..5");
  if (first_scale < 0 || first_scale > 4) fail("first_scale must be in 0..4");
  if (!(ssim_sigma_px >= 0.5 && ssim_sigma_px <= 10.0)) fail("ssim_sigma_px must be in [0.5, 10]");
  if (!(ssim_c2 > 0.0)) fail("ssim_c2 must be > 0");
  if (!(z_high > 0.0) || !std::isfinite(z_high)) fail("z_high must be > 0");
  if (!(z_low > 0.0 && z_low <= z_high)) fail("z_low must be in (0, z_high]");
  if (open_radius_px < 0 || open_radius_px > 20) fail("open_radius_px must be in 0..20");
  if (close_radius_px < 0 || close_radius_px > 20) fail("close_radius_px must be in 0..20");
  if (min_region_px < 0) fail("min_region_px must be >= 0");
  if (!(min_region_m2 >= 0.0) || !std::isfinite(min_region_m2)) fail("min_region_m2 must be >= 0");
  if (max_hole_px < 0) fail("max_hole_px must be >= 0");
  if (!(local_max_correction >= 0.0 && local_max_correction <= 255.0))
    fail("local_max_correction must be in [0, 255]");
  if (refit_passes < 0 || refit_passes > 3) fail("refit_passes must be in 0..3");
  if (refit_margin_px < 0 || refit_margin_px > 50) fail("refit_margin_px must be in 0..50");
  if (local_window_px < 0 || local_window_px > 4096) fail("local_window_px must be in 0..4096");
  if (!(luminance_weight >= 0.0 && luminance_weight <= 1.0))
    fail("luminance_weight must be in [0, 1]");
  if (!(structure_weight >= 0.0 && structure_weight <= 1.0))
    fail("structure_weight must be in [0, 1]");
}

nlohmann::json DetectOptions::ToJson() const {
  return {{"norm_degree", norm_degree},
          {"norm_iterations", norm_iterations},
          {"norm_reject_sigma", norm_reject_sigma},
          {"norm_grid_px", norm_grid_px},
          {"tolerance_px", tolerance_px},
          {"colour_sigma_px", colour_sigma_px},
          {"scales", scales},
          {"ssim_sigma_px", ssim_sigma_px},
          {"ssim_c2", ssim_c2},
          {"threshold", ThresholdMethodName(threshold)},
          {"z_high", z_high},
          {"z_low", z_low},
          {"open_radius_px", open_radius_px},
          {"close_radius_px", close_radius_px},
          {"min_region_px", min_region_px},
          {"min_region_m2", min_region_m2},
          {"max_hole_px", max_hole_px},
          {"local_window_px", local_window_px},
          {"luminance_weight", luminance_weight},
          {"first_scale", first_scale},
          {"structure_weight", structure_weight},
          {"local_max_correction", local_max_correction},
          {"refit_passes", refit_passes},
          {"refit_margin_px", refit_margin_px},
          {"noise_from_unchanged", noise_from_unchanged},
          {"norm_fit", NormFitName(norm_fit)}};
}

DetectOptions DetectOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "change_detect");
  DetectOptions o;
  f.Get("norm_degree", o.norm_degree);
  f.Get("norm_iterations", o.norm_iterations);
  f.Get("norm_reject_sigma", o.norm_reject_sigma);
  f.Get("norm_grid_px", o.norm_grid_px);
  f.Get("tolerance_px", o.tolerance_px);
  f.Get("colour_sigma_px", o.colour_sigma_px);
  f.Get("scales", o.scales);
  f.Get("ssim_sigma_px", o.ssim_sigma_px);
  f.Get("ssim_c2", o.ssim_c2);
  f.GetEnum("threshold", o.threshold, ParseThresholdMethod);
  f.Get("z_high", o.z_high);
  f.Get("z_low", o.z_low);
  f.Get("open_radius_px", o.open_radius_px);
  f.Get("close_radius_px", o.close_radius_px);
  f.Get("min_region_px", o.min_region_px);
  f.Get("min_region_m2", o.min_region_m2);
  f.Get("max_hole_px", o.max_hole_px);
  f.Get("local_window_px", o.local_window_px);
  f.Get("luminance_weight", o.luminance_weight);
  f.Get("first_scale", o.first_scale);
  f.Get("structure_weight", o.structure_weight);
  f.Get("local_max_correction", o.local_max_correction);
  f.Get("refit_passes", o.refit_passes);
  f.Get("refit_margin_px", o.refit_margin_px);
  f.Get("noise_from_unchanged", o.noise_from_unchanged);
  f.GetEnum("norm_fit", o.norm_fit, ParseNormFit);
  o.Check();
  return o;
}

namespace {

// Monomials x^i y^j (i + j <= degree) of coordinates scaled to [-1, 1].
void Basis(double x, double y, int degree, std::vector<double>& out) {
  const double px[4] = {1, x, x * x, x * x * x}, py[4] = {1, y, y * y, y * y * y};  // degree <= 3
  out.clear();
  for (int d = 0; d <= degree; ++d)
    for (int i = d; i >= 0; --i) out.push_back(px[i] * py[d - i]);
}

double Median(std::vector<float> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Values of a CV_32F image at the nonzero pixels of `mask`, every `step`-th pixel.
std::vector<float> Values(const cv::Mat& img, const cv::Mat& mask, int step = 1) {
  std::vector<float> v;
  for (int y = 0; y < img.rows; y += step) {
    const float* p = img.ptr<float>(y);
    const uchar* m = mask.ptr<uchar>(y);
    for (int x = 0; x < img.cols; x += step)
      if (m[x]) v.push_back(p[x]);
  }
  return v;
}

// Robust location and scale (median, 1.4826 MAD, floored) of a score over a mask.
void NoiseModel(const cv::Mat& score, const cv::Mat& mask, double floor, double& median,
                double& sigma) {
  std::vector<float> v = Values(score, mask, 2);
  median = Median(v);
  for (float& x : v) x = static_cast<float>(std::abs(x - median));
  sigma = std::max(floor, 1.4826 * Median(std::move(v)));
}

// Smallest gain the inverse mapping divides by (a 20-fold amplification of the query); an inverse
// fit whose gain reaches it anywhere in the overlap is replaced by the forward fit.
constexpr double kMinGain = 0.05;

struct NormSample {
  cv::Vec3f q, d;
  std::vector<double> phi;
};

// Per channel the polynomial coefficients of the gain a, then of the offset b (CV_64F column).
using ChannelCoef = std::array<cv::Mat, 3>;

double PolyAt(const cv::Mat& coef, int offset, const std::vector<double>& phi) {
  double v = 0;
  for (std::size_t k = 0; k < phi.size(); ++k) v += coef.at<double>(offset + int(k)) * phi[k];
  return v;
}

// Fits t = a(x, y) v + b(x, y) per channel by IRLS, with v the query's values and t the database
// image's (or the reverse when `inverse`), rejecting samples whose residual over the channels
// exceeds norm_reject_sigma robust sigmas; `keep` is the last fit's sample mask. Returns the kept
// fraction.
double FitGainOffset(const std::vector<NormSample>& samples, int nb, const DetectOptions& o,
                     bool inverse, ChannelCoef& coef, std::vector<char>& keep) {
  for (int c = 0; c < 3; ++c) {
    coef[c] = cv::Mat::zeros(2 * nb, 1, CV_64F);
    coef[c].at<double>(0) = 1.0;  // identity: a = 1, b = 0
  }
  keep.assign(samples.size(), 1);
  if (samples.size() < static_cast<std::size_t>(4 * nb)) return 1.0;
  double kept_fraction = 1.0;
  std::vector<float> res(samples.size());
  std::vector<double> row(2 * nb);
  for (int it = 0; it < o.norm_iterations; ++it) {
    for (int c = 0; c < 3; ++c) {
      cv::Mat A = cv::Mat::zeros(2 * nb, 2 * nb, CV_64F), rhs = cv::Mat::zeros(2 * nb, 1, CV_64F);
      for (std::size_t s = 0; s < samples.size(); ++s) {
        if (!keep[s]) continue;
        const double v = inverse ? samples[s].d[c] : samples[s].q[c];
        const double t = inverse ? samples[s].q[c] : samples[s].d[c];
        for (int k = 0; k < nb; ++k) {
          row[k] = samples[s].phi[k] * v;
          row[nb + k] = samples[s].phi[k];
        }
        for (int i = 0; i < 2 * nb; ++i) {
          double* Ai = A.ptr<double>(i);
          for (int j = i; j < 2 * nb; ++j) Ai[j] += row[i] * row[j];
          rhs.at<double>(i) += row[i] * t;
        }
      }
      for (int i = 0; i < 2 * nb; ++i)
        for (int j = 0; j < i; ++j) A.at<double>(i, j) = A.at<double>(j, i);
      // A small ridge towards the identity keeps an ill-conditioned fit (flat, dark or tiny
      // overlap) from producing wild gains.
      const double ridge = 1e-6 * cv::trace(A)[0] / (2 * nb) + 1e-9;
      cv::Mat prior = cv::Mat::zeros(2 * nb, 1, CV_64F);
      prior.at<double>(0) = 1.0;
      A += cv::Mat::eye(2 * nb, 2 * nb, CV_64F) * ridge;
      rhs += prior * ridge;
      cv::Mat sol;
      if (cv::solve(A, rhs, sol, cv::DECOMP_CHOLESKY)) coef[c] = sol;
    }
    for (std::size_t s = 0; s < samples.size(); ++s) {
      double r2 = 0;
      for (int c = 0; c < 3; ++c) {
        const double v = inverse ? samples[s].d[c] : samples[s].q[c];
        const double t = inverse ? samples[s].q[c] : samples[s].d[c];
        const double e =
            PolyAt(coef[c], 0, samples[s].phi) * v + PolyAt(coef[c], nb, samples[s].phi) - t;
        r2 += e * e;
      }
      res[s] = static_cast<float>(std::sqrt(r2));
    }
    const double sigma = std::max(1.0, 1.4826 * Median(res));
    std::size_t n = 0;
    for (std::size_t s = 0; s < samples.size(); ++s) {
      keep[s] = res[s] <= o.norm_reject_sigma * sigma;
      n += keep[s];
    }
    kept_fraction = static_cast<double>(n) / samples.size();
    if (n < static_cast<std::size_t>(4 * nb)) std::fill(keep.begin(), keep.end(), 1);
  }
  return kept_fraction;
}

// Maps the query to the database image, q' = a(x, y) q + b(x, y) per channel (polynomial a, b),
// fitted on the pixels of `fit` in the direction `want` (kDatabaseOnQuery or kQueryOnDatabase;
// the latter falls back to the former when its gain is not invertible over `inside`, where the
// mapping is applied); writes the normalised query (CV_32FC3) and the direction used, and returns
// the fraction of samples kept by the last fit.
double NormaliseRadiometry(const cv::Mat& q, const cv::Mat& d, const cv::Mat& fit,
                           const cv::Mat& inside, const DetectOptions& o, NormFit want,
                           NormFit& used, cv::Mat& q_norm) {
  const int w = q.cols, h = q.rows;
  const double sx = 2.0 / std::max(1, w - 1), sy = 2.0 / std::max(1, h - 1);
  std::vector<NormSample> samples;
  std::vector<double> phi;
  for (int y = o.norm_grid_px / 2; y < h; y += o.norm_grid_px) {
    const uchar* m = fit.ptr<uchar>(y);
    const cv::Vec3f* pq = q.ptr<cv::Vec3f>(y);
    const cv::Vec3f* pd = d.ptr<cv::Vec3f>(y);
    for (int x = o.norm_grid_px / 2; x < w; x += o.norm_grid_px) {
      if (!m[x]) continue;
      Basis(x * sx - 1.0, y * sy - 1.0, o.norm_degree, phi);
      samples.push_back({pq[x], pd[x], phi});
    }
  }
  const int nb = (o.norm_degree + 1) * (o.norm_degree + 2) / 2;
  ChannelCoef fwd;
  std::vector<char> keep;
  used = want == NormFit::kQueryOnDatabase ? NormFit::kQueryOnDatabase : NormFit::kDatabaseOnQuery;
  double kept_fraction =
      FitGainOffset(samples, nb, o, used == NormFit::kQueryOnDatabase, fwd, keep);
  if (used == NormFit::kQueryOnDatabase) {
    // The inverse mapping divides by the fitted gain. Where the query barely correlates with the
    // database image that gain nears zero and the division amplifies the query's noise many
    // times; so the gain is checked on the sample grid over all of `inside` (changed regions and
    // the pixels a refit leaves out included), and the forward fit is used if it falls to
    // kMinGain anywhere.
    double lowest = std::numeric_limits<double>::infinity();
    for (int y = o.norm_grid_px / 2; y < h; y += o.norm_grid_px) {
      const uchar* m = inside.ptr<uchar>(y);
      for (int x = o.norm_grid_px / 2; x < w; x += o.norm_grid_px) {
        if (!m[x]) continue;
        Basis(x * sx - 1.0, y * sy - 1.0, o.norm_degree, phi);
        for (int c = 0; c < 3; ++c) lowest = std::min(lowest, PolyAt(fwd[c], 0, phi));
      }
    }
    if (!(lowest > kMinGain)) {
      used = NormFit::kDatabaseOnQuery;
      kept_fraction = FitGainOffset(samples, nb, o, false, fwd, keep);
    }
  }
  q_norm.create(q.size(), CV_32FC3);
  for (int y = 0; y < h; ++y) {
    const cv::Vec3f* pq = q.ptr<cv::Vec3f>(y);
    cv::Vec3f* out = q_norm.ptr<cv::Vec3f>(y);
    for (int x = 0; x < w; ++x) {
      Basis(x * sx - 1.0, y * sy - 1.0, o.norm_degree, phi);
      for (int c = 0; c < 3; ++c) {
        const double a = PolyAt(fwd[c], 0, phi), b = PolyAt(fwd[c], nb, phi);
        out[x][c] = static_cast<float>(used == NormFit::kQueryOnDatabase
                                           ? (pq[x][c] - b) / std::max(a, kMinGain)
                                           : a * pq[x][c] + b);
      }
    }
  }
  return kept_fraction;
}

// Colour distance of two BGR CV_32FC3 images split into a chromaticity part (the colour with the
// intensity divided out, in grey levels at the pair's mean intensity) and an intensity part
// weighted by `luminance_weight`: a change of brightness alone (shading, a rim darkening, light
// fall-off the normalisation left) counts less than a change of colour. The minimum over shifts
// of b up to `t` pixels tolerates registration error.
cv::Mat ColourDistance(const cv::Mat& a, const cv::Mat& b, int t, double luminance_weight) {
  cv::Mat out(a.size(), CV_32F, cv::Scalar(std::numeric_limits<float>::max()));
  const float wl2 = static_cast<float>(luminance_weight * luminance_weight);
  const float inv_sqrt3 = 1.0f / std::sqrt(3.0f);
  for (int dy = -t; dy <= t; ++dy)
    for (int dx = -t; dx <= t; ++dx)
      for (int y = 0; y < a.rows; ++y) {
        const int yb = std::clamp(y + dy, 0, a.rows - 1);
        const cv::Vec3f* pa = a.ptr<cv::Vec3f>(y);
        const cv::Vec3f* pb = b.ptr<cv::Vec3f>(yb);
        float* po = out.ptr<float>(y);
        for (int x = 0; x < a.cols; ++x) {
          const cv::Vec3f& u = pa[x];
          const cv::Vec3f& v = pb[std::clamp(x + dx, 0, a.cols - 1)];
          const float su = u[0] + u[1] + u[2] + 10.0f, sv = v[0] + v[1] + v[2] + 10.0f;
          const float m = 0.5f * (su + sv);
          float d2 = 0;
          for (int c = 0; c < 3; ++c) {
            const float e = (u[c] / su - v[c] / sv) * m;
            d2 += e * e;
          }
          const float dl = (su - sv) * inv_sqrt3;
          d2 += wl2 * dl * dl;
          po[x] = std::min(po[x], d2);
        }
      }
  cv::sqrt(out, out);
  return out;
}

// 1 - SSIM's contrast-structure term of two grey CV_32F images, Gaussian window of sigma s.
cv::Mat StructureDissimilarity(const cv::Mat& a, const cv::Mat& b, double sigma, double c2) {
  auto blur = [&](const cv::Mat& src) {
    cv::Mat dst;
    cv::GaussianBlur(src, dst, cv::Size(), sigma, sigma, cv::BORDER_REFLECT);
    return dst;
  };
  const cv::Mat ma = blur(a), mb = blur(b);
  cv::Mat va = blur(a.mul(a)) - ma.mul(ma);
  cv::Mat vb = blur(b.mul(b)) - mb.mul(mb);
  cv::Mat cov = blur(a.mul(b)) - ma.mul(mb);
  va = cv::max(va, 0.0);
  vb = cv::max(vb, 0.0);
  const float fc2 = static_cast<float>(c2);
  cv::Mat num = 2 * cov + fc2, den = va + vb + fc2;
  cv::Mat cs;
  cv::divide(num, den, cs);
  return 1.0 - cs;
}

// Regions of `mask` (CV_8U 0/255) smaller than min_px removed, and holes smaller than min_px
// (components of the complement not touching the image border) filled.
void RemoveSmall(cv::Mat& mask, int64_t min_px, int64_t max_hole_px) {
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(mask == 0, labels, stats, centroids, 4, CV_32S);
  std::vector<char> fill(n, 0);
  for (int i = 1; i < n; ++i) {
    const int x = stats.at<int>(i, cv::CC_STAT_LEFT), y = stats.at<int>(i, cv::CC_STAT_TOP);
    const int w = stats.at<int>(i, cv::CC_STAT_WIDTH), h = stats.at<int>(i, cv::CC_STAT_HEIGHT);
    const bool border = x == 0 || y == 0 || x + w == mask.cols || y + h == mask.rows;
    fill[i] = !border && stats.at<int>(i, cv::CC_STAT_AREA) <= max_hole_px;
  }
  for (int y = 0; y < mask.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uchar* m = mask.ptr<uchar>(y);
    for (int x = 0; x < mask.cols; ++x)
      if (fill[l[x]]) m[x] = 255;
  }
  const int k = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
  std::vector<char> drop(k, 0);
  for (int i = 1; i < k; ++i) drop[i] = stats.at<int>(i, cv::CC_STAT_AREA) < min_px;
  for (int y = 0; y < mask.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uchar* m = mask.ptr<uchar>(y);
    for (int x = 0; x < mask.cols; ++x)
      if (drop[l[x]]) m[x] = 0;
  }
}

cv::Mat Disk(int radius) {
  return cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * radius + 1, 2 * radius + 1));
}

// Otsu's threshold of the values of `score` (clipped to [0, hi]) over `mask`.
double OtsuThreshold(const cv::Mat& score, const cv::Mat& mask, double hi) {
  constexpr int kBins = 256;
  std::vector<double> hist(kBins, 0.0);
  double n = 0;
  for (int y = 0; y < score.rows; ++y) {
    const float* p = score.ptr<float>(y);
    const uchar* m = mask.ptr<uchar>(y);
    for (int x = 0; x < score.cols; ++x) {
      if (!m[x]) continue;
      const double v = std::clamp(static_cast<double>(p[x]), 0.0, hi);
      ++hist[std::min(kBins - 1, static_cast<int>(v / hi * kBins))];
      ++n;
    }
  }
  if (n == 0) return hi;
  double total = 0;
  for (int i = 0; i < kBins; ++i) total += i * hist[i];
  double w0 = 0, sum0 = 0, best = -1, best_t = hi;
  for (int i = 0; i < kBins - 1; ++i) {
    w0 += hist[i];
    sum0 += i * hist[i];
    if (w0 == 0 || w0 == n) continue;
    const double m0 = sum0 / w0, m1 = (total - sum0) / (n - w0);
    const double between = w0 * (n - w0) * (m0 - m1) * (m0 - m1);
    if (between > best) {
      best = between;
      best_t = (i + 1) * hi / kBins;
    }
  }
  return best_t;
}

// Local correction of what the smooth polynomial normalisation left: the per-channel median of the
// signed difference q - d over windows of about `window_px` (computed on cells of `cell` pixels,
// pixels of `inside` only), clipped to +-max_correction (0 = unclipped), bilinearly upsampled and
// subtracted from q. A median ignores changed regions smaller than half a window.
void SubtractLocalResidual(cv::Mat& q, const cv::Mat& d, const cv::Mat& inside, int window_px,
                           double max_correction) {
  const int cell = 8;
  const cv::Size small((q.cols + cell - 1) / cell, (q.rows + cell - 1) / cell);
  cv::Mat diff = q - d;
  cv::Mat cells(small, CV_32FC3, cv::Scalar::all(0)), valid(small, CV_8U, cv::Scalar(0));
  for (int cy = 0; cy < small.height; ++cy)
    for (int cx = 0; cx < small.width; ++cx) {
      cv::Vec3d sum(0, 0, 0);
      int n = 0;
      for (int y = cy * cell; y < std::min(q.rows, (cy + 1) * cell); ++y)
        for (int x = cx * cell; x < std::min(q.cols, (cx + 1) * cell); ++x)
          if (inside.at<uchar>(y, x)) {
            sum += cv::Vec3d(diff.at<cv::Vec3f>(y, x));
            ++n;
          }
      if (n * 4 >= cell * cell) {
        cells.at<cv::Vec3f>(cy, cx) = cv::Vec3f(sum * (1.0 / n));
        valid.at<uchar>(cy, cx) = 1;
      }
    }
  const int r = std::max(1, window_px / (2 * cell));
  cv::Mat field(small, CV_32FC3, cv::Scalar::all(0));
  std::vector<float> v[3];
  for (int cy = 0; cy < small.height; ++cy)
    for (int cx = 0; cx < small.width; ++cx) {
      // Where too few cells around are valid (inside a large region left out of the fit), the
      // window widens until enough are.
      for (int rr = r; rr <= 4 * r; rr *= 2) {
        for (auto& c : v) c.clear();
        for (int y = std::max(0, cy - rr); y <= std::min(small.height - 1, cy + rr); ++y)
          for (int x = std::max(0, cx - rr); x <= std::min(small.width - 1, cx + rr); ++x)
            if (valid.at<uchar>(y, x))
              for (int c = 0; c < 3; ++c) v[c].push_back(cells.at<cv::Vec3f>(y, x)[c]);
        if (v[0].size() >= 4) break;
      }
      if (v[0].size() < 4) continue;
      for (int c = 0; c < 3; ++c) field.at<cv::Vec3f>(cy, cx)[c] = static_cast<float>(Median(v[c]));
    }
  if (max_correction > 0) {
    const float m = static_cast<float>(max_correction);
    field = cv::max(cv::min(field, cv::Scalar::all(m)), cv::Scalar::all(-m));
  }
  cv::Mat up;
  cv::resize(field, up, cv::Size(small.width * cell, small.height * cell), 0, 0, cv::INTER_LINEAR);
  q -= up(cv::Rect(0, 0, q.cols, q.rows));
}

// Robust contrast of an image's fine structure: 1.4826 MAD of the grey image minus its Gaussian
// low-pass (sigma 6 px), over the pixels of `mask`. Lighting, which varies slowly, is not counted.
double FineContrast(const cv::Mat& bgr, const cv::Mat& mask) {
  cv::Mat grey, low;
  cv::transform(bgr, grey, cv::Matx13f(0.114f, 0.587f, 0.299f));
  cv::GaussianBlur(grey, low, cv::Size(), 6.0, 6.0, cv::BORDER_REFLECT);
  double median = 0, sigma = 0;
  NoiseModel(grey - low, mask, 0.0, median, sigma);
  return sigma;
}

// The direction of the normalisation's fit (DetectOptions::norm_fit): least squares biases the
// fitted gain towards zero by the regressor's noise relative to its contrast (errors in
// variables), so under kAuto the lower-contrast image is regressed on the higher-contrast one.
// Their fine contrast (texture and noise together) is compared over the overlap eroded by 2
// sigma of the low-pass; with the same sensor noise in both visits the one of lower fine
// contrast has the larger relative noise. A visit much noisier than the other breaks that.
NormFit ChooseNormFit(const cv::Mat& qf, const cv::Mat& df, const cv::Mat& inside,
                      const DetectOptions& o, DetectResult& r) {
  if (o.norm_fit != NormFit::kAuto) return o.norm_fit;
  cv::Mat core;
  cv::erode(inside, core, cv::Mat(), cv::Point(-1, -1), 12);
  if (cv::countNonZero(core) > 0) {
    const double cq = FineContrast(qf, core), cd = FineContrast(df, core);
    r.contrast_ratio = cd > 0 ? cq / cd : 0.0;
  }
  return r.contrast_ratio > 0 && r.contrast_ratio < 1.0 ? NormFit::kQueryOnDatabase
                                                        : NormFit::kDatabaseOnQuery;
}

}  // namespace

namespace {

// Steps 1 and 2: the query normalised to the database image by fits on the pixels of `fit`, the
// colour (and structure) z-scores under noise models estimated on the pixels of `noise`.
void ScorePass(const cv::Mat& qf, const cv::Mat& df, const cv::Mat& inside, const cv::Mat& fit,
               const cv::Mat& noise, const DetectOptions& o, NormFit want, DetectResult& r) {
  cv::Mat qn;
  r.norm_inlier_fraction = NormaliseRadiometry(qf, df, fit, inside, o, want, r.norm_fit, qn);
  if (o.local_window_px > 0)
    SubtractLocalResidual(qn, df, fit, o.local_window_px, o.local_max_correction);
  // Outside the overlap the query takes the database image's values: no difference there, so
  // filters reaching over the overlap border see no spurious change.
  df.copyTo(qn, inside == 0);
  qn.convertTo(r.query_normalised, CV_8UC3);
  r.query_normalised.setTo(cv::Scalar::all(0), inside == 0);

  // Both images are low-passed first: texture aliasing (resampling, blur and noise that differ
  // between the visits) averages out, region-level colour changes stay.
  const int t = static_cast<int>(std::lround(o.tolerance_px));
  cv::Mat ql = qn, dl = df;
  if (o.colour_sigma_px > 0) {
    cv::GaussianBlur(qn, ql, cv::Size(), o.colour_sigma_px, o.colour_sigma_px, cv::BORDER_REFLECT);
    cv::GaussianBlur(df, dl, cv::Size(), o.colour_sigma_px, o.colour_sigma_px, cv::BORDER_REFLECT);
  }
  const cv::Mat colour = ColourDistance(dl, ql, t, o.luminance_weight);
  NoiseModel(colour, noise, 1.0, r.noise_colour_median, r.noise_colour_sigma);
  cv::Mat z = (colour - r.noise_colour_median) / r.noise_colour_sigma;

  if (o.scales > 0) {
    cv::Mat gq, gd;
    cv::transform(qn, gq, cv::Matx13f(0.114f, 0.587f, 0.299f));
    cv::transform(df, gd, cv::Matx13f(0.114f, 0.587f, 0.299f));
    cv::Mat structure = cv::Mat::zeros(df.size(), CV_32F);
    for (int s = 0; s < o.first_scale + o.scales; ++s) {
      if (s > 0) {
        cv::pyrDown(gq, gq);
        cv::pyrDown(gd, gd);
      }
      if (s < o.first_scale) continue;
      cv::Mat ds = StructureDissimilarity(gq, gd, o.ssim_sigma_px, o.ssim_c2);
      if (s > 0) cv::resize(ds, ds, df.size(), 0, 0, cv::INTER_LINEAR);
      structure += ds;
    }
    structure /= o.scales;
    NoiseModel(structure, noise, 0.01, r.noise_struct_median, r.noise_struct_sigma);
    z = cv::max(z,
                (structure - r.noise_struct_median) * (o.structure_weight / r.noise_struct_sigma));
  }
  z.setTo(0.0f, inside == 0);
  r.score = z;
}

// Steps 3 and 4: thresholds of r.score, hysteresis and clean-up into r.changed.
void Segment(const cv::Mat& inside, const DetectOptions& o, DetectResult& r) {
  const cv::Mat& z = r.score;
  r.threshold_low = o.z_low;
  r.threshold_high = o.threshold == ThresholdMethod::kOtsu
                         ? std::max(o.z_high, OtsuThreshold(z, inside, 4.0 * o.z_high))
                         : o.z_high;
  // Hysteresis: connected regions above the low threshold that hold a seed above the high one.
  const cv::Mat low = (z > r.threshold_low) & inside, high = (z > r.threshold_high) & inside;
  cv::Mat labels;
  const int n = cv::connectedComponents(low, labels, 8, CV_32S);
  std::vector<char> seeded(n, 0);
  for (int y = 0; y < labels.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    const uchar* hp = high.ptr<uchar>(y);
    for (int x = 0; x < labels.cols; ++x)
      if (hp[x]) seeded[l[x]] = 1;
  }
  cv::Mat mask = cv::Mat::zeros(z.size(), CV_8U);
  for (int y = 0; y < labels.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uchar* m = mask.ptr<uchar>(y);
    for (int x = 0; x < labels.cols; ++x)
      if (l[x] > 0 && seeded[l[x]]) m[x] = 255;
  }
  if (o.open_radius_px > 0) cv::morphologyEx(mask, mask, cv::MORPH_OPEN, Disk(o.open_radius_px));
  if (o.close_radius_px > 0) cv::morphologyEx(mask, mask, cv::MORPH_CLOSE, Disk(o.close_radius_px));
  mask &= inside;
  RemoveSmall(mask, r.min_region_px, o.max_hole_px);
  mask &= inside;
  r.changed = mask;
  r.changed_px = cv::countNonZero(mask);
  cv::Mat l2;
  r.regions = cv::connectedComponents(mask, l2, 8, CV_32S) - 1;
}

}  // namespace

DetectResult DetectChange(const cv::Mat& db_bgr, const cv::Mat& query_warped_bgr,
                          const cv::Mat& overlap, const DetectOptions& o, double scale_m_per_px) {
  o.Check();
  if (db_bgr.type() != CV_8UC3 || query_warped_bgr.type() != CV_8UC3 ||
      db_bgr.size() != query_warped_bgr.size())
    throw Error("DetectChange: needs two 8-bit BGR images of the same size");
  if (overlap.type() != CV_8U || overlap.size() != db_bgr.size())
    throw Error("DetectChange: the overlap must be CV_8U of the images' size");
  DetectResult r;
  r.changed = cv::Mat::zeros(db_bgr.size(), CV_8U);
  r.score = cv::Mat::zeros(db_bgr.size(), CV_32F);
  r.query_normalised = cv::Mat::zeros(db_bgr.size(), CV_8UC3);
  r.min_region_px =
      scale_m_per_px > 0.0
          ? static_cast<int64_t>(std::ceil(o.min_region_m2 / (scale_m_per_px * scale_m_per_px)))
          : o.min_region_px;
  const cv::Mat inside = overlap != 0;
  if (cv::countNonZero(inside) == 0) return r;

  cv::Mat qf, df;
  query_warped_bgr.convertTo(qf, CV_32FC3);
  db_bgr.convertTo(df, CV_32FC3);
  // The direction is chosen once; each pass fits in it (falling back on its own when the gain
  // cannot be inverted), and r.norm_fit reports the last pass's.
  const NormFit want = ChooseNormFit(qf, df, inside, o, r);
  // The first pass fits the normalisation and the noise model on the whole overlap (robustly);
  // each refit pass leaves out what the pass before detected, widened by `refit_margin_px`, so
  // large changes neither bend the normalisation towards themselves nor widen the noise model.
  cv::Mat fit = inside.clone();  // its own pixels: it is narrowed in place below
  for (int pass = 0; pass <= o.refit_passes; ++pass) {
    const cv::Mat& noise = o.noise_from_unchanged ? fit : inside;
    ScorePass(qf, df, inside, fit, noise, o, want, r);
    Segment(inside, o, r);
    if (pass == o.refit_passes) break;
    cv::Mat grown;
    cv::dilate(r.changed, grown, Disk(o.refit_margin_px));
    fit = inside & (grown == 0);
    // Too little left to fit: keep this pass's result.
    if (cv::countNonZero(fit) < cv::countNonZero(inside) / 4) break;
  }
  return r;
}

}  // namespace underloc::change
