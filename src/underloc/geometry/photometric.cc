#include "underloc/geometry/photometric.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <vector>

#include "underloc/core/parallel_for.h"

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

// Gaussian blur of float image `f` by `sigma` px, borders reflected. A wide blur is as well made
// on a copy shrunk to sigma 2 px and enlarged again (cheaper).
cv::Mat WideBlur(const cv::Mat& f, double sigma) {
  cv::Mat blur;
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
  return blur;
}

// `m` as float minus its Gaussian blur of `sigma` px (none when sigma <= 0), then divided by its
// local RMS over a Gaussian window of `contrast_sigma` px (none when <= 0), regularised: the
// divisor is the square root of the local mean square plus a quarter of the image's, so that
// flat, noise-only regions are not amplified to the contrast of textured ones.
cv::Mat HighPass(const cv::Mat& m, double sigma, double contrast_sigma) {
  cv::Mat f;
  m.convertTo(f, CV_32F);
  if (sigma <= 0) return f;
  const cv::Mat high = f - WideBlur(f, sigma);
  if (contrast_sigma <= 0) return high;
  cv::Mat power = WideBlur(high.mul(high), contrast_sigma);
  const double regulariser = 0.25 * cv::mean(power)[0];
  if (!(regulariser > 0)) return high;  // a flat image: nothing to normalise
  cv::sqrt(power + regulariser, power);
  return high / power;
}

cv::Matx33d Translation(double x, double y) { return {1, 0, x, 0, 1, y, 0, 0, 1}; }

bool Finite(const cv::Matx33d& H) {
  return std::all_of(H.val, H.val + 9, [](double v) { return std::isfinite(v); });
}

// The smallest rectangle holding the non-zero pixels of `mask`, grown by `margin` px and clipped
// to the mask's size.
cv::Rect GrownBoundingRect(const cv::Mat& mask, int margin) {
  const cv::Rect r = cv::boundingRect(mask);
  return (r - cv::Point(margin, margin) + cv::Size(2 * margin, 2 * margin)) &
         cv::Rect(0, 0, mask.cols, mask.rows);
}

// Bilinear value of float image `m` at (x, y); the caller keeps 0 <= x < cols - 1 and
// 0 <= y < rows - 1.
inline float Bilinear(const cv::Mat& m, float x, float y) {
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const float fx = x - static_cast<float>(x0), fy = y - static_cast<float>(y0);
  const float* r0 = m.ptr<float>(y0) + x0;
  const float* r1 = m.ptr<float>(y0 + 1) + x0;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
}

// Where H maps pixel (x, y), or false when its denominator is not positive (behind the camera).
inline bool Map(const cv::Matx33d& H, double x, double y, double* X, double* Y) {
  const double w = H(2, 0) * x + H(2, 1) * y + H(2, 2);
  if (!(w > 0)) return false;
  *X = (H(0, 0) * x + H(0, 1) * y + H(0, 2)) / w;
  *Y = (H(1, 0) * x + H(1, 1) * y + H(1, 2)) / w;
  return true;
}

// Rows are processed in bands of kBand, each band summed on its own and the bands added in
// order: the result does not depend on the number of threads.
constexpr int kBand = 16;
// The robust pass is kept only when it leaves at least this share of the overlap.
constexpr double kRobustMinKept = 0.25;
constexpr int kTile = 64;

// Sums of one ECC iteration over the template pixels whose image under the warp falls on a valid
// input pixel: count, sums of template t and warped input i and of their products, and of the
// Jacobian J (8 parameters), J t, J i and J J^T (upper triangle, row-major).
struct EccSums {
  double n = 0, t = 0, i = 0, tt = 0, ii = 0, ti = 0;
  std::array<double, 8> j{}, jt{}, ji{};
  std::array<double, 36> jj{};
  void Add(const EccSums& o) {
    n += o.n, t += o.t, i += o.i, tt += o.tt, ii += o.ii, ti += o.ti;
    for (int k = 0; k < 8; ++k) j[k] += o.j[k], jt[k] += o.jt[k], ji[k] += o.ji[k];
    for (int k = 0; k < 36; ++k) jj[k] += o.jj[k];
  }
};

// The images of cv::findTransformECC's algorithm once it has prepared them: the template and the
// input smoothed by a 5x5 Gaussian, the input's gradients ([-0.5 0 0.5]) zeroed outside its
// valid pixels, and those valid pixels (the given mask shrunk by the smoothing's support).
struct EccImages {
  cv::Mat tmpl;   // float
  cv::Mat input;  // float, 3 channels: the smoothed input, its x and y gradients
  cv::Mat valid;  // 8-bit 0/1, of the input
  cv::Mat tmask;  // 8-bit, of the template: its zero pixels are left out; empty: none
};

EccImages PrepareEcc(const cv::Mat& tmpl, const cv::Mat& input, const cv::Mat& input_mask) {
  EccImages e;
  const cv::Size k(5, 5);
  cv::GaussianBlur(tmpl, e.tmpl, k, 0, 0);
  cv::Mat image, gx, gy, valid, validf;
  cv::GaussianBlur(input, image, k, 0, 0);
  cv::threshold(input_mask, valid, 0, 1, cv::THRESH_BINARY);
  valid.convertTo(validf, CV_32F);
  cv::GaussianBlur(validf, validf, k, 0, 0);
  validf *= 0.5 / 0.95;  // 1 only where the blurred mask is (almost) 1
  validf.convertTo(e.valid, CV_8U);
  e.valid.convertTo(validf, CV_32F);
  const cv::Matx13f dx(-0.5f, 0.0f, 0.5f);
  cv::filter2D(image, gx, -1, dx);
  cv::filter2D(image, gy, -1, dx.t());
  const cv::Mat channels[] = {image, gx.mul(validf), gy.mul(validf)};
  cv::merge(channels, 3, e.input);
  return e;
}

// The Jacobian of the warped input with respect to the 8 parameters at template pixel (x, y) is
// J = (x u, y u, a, c) with u = (a, c, d), (a, c) the input's gradient divided by the warp's
// denominator and d = -(X a + Y c) at the warped point (X, Y). A row segment (fixed y,
// one tile's columns) is summed as products of u's components weighted by 1, x and x^2, and
// turned into the sums of J after.
constexpr int kPair[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};  // u_i u_j -> 6 products

// Per-row sums of the valid pixels gathered by AccumulateEcc (x, t, i and u = (a, c, d)), in
// kLanes interleaved partial sums so that the compiler can vectorise the loop without reordering
// float additions; the lanes are added in a fixed order at the end.
constexpr int kLanes = 4;
enum RowSum {
  kN,
  kT,
  kI,
  kTT,
  kII,
  kTI,
  kP0,
  kP1 = kP0 + 6,
  kP2 = kP1 + 6,
  kUt0 = kP2 + 6,
  kUt1 = kUt0 + 3,
  kUi0 = kUt1 + 3,
  kUi1 = kUi0 + 3,
  kU0 = kUi1 + 3,
  kU1 = kU0 + 3,
  kRowSums = kU1 + 3
};

void SumRow(const float* bx, const float* bt, const float* bi, const float* const bu[3], int m,
            double out[kRowSums]) {
  float acc[kRowSums][kLanes] = {};
  const auto add = [&](int j, int l) {
    const float px = bx[j], px2 = px * px, tv = bt[j], iv = bi[j];
    const float u[3] = {bu[0][j], bu[1][j], bu[2][j]};
    const float pr[6] = {u[0] * u[0], u[0] * u[1], u[0] * u[2],
                         u[1] * u[1], u[1] * u[2], u[2] * u[2]};
    acc[kN][l] += 1;
    acc[kT][l] += tv;
    acc[kI][l] += iv;
    acc[kTT][l] += tv * tv;
    acc[kII][l] += iv * iv;
    acc[kTI][l] += tv * iv;
    for (int k = 0; k < 6; ++k) {
      acc[kP0 + k][l] += pr[k];
      acc[kP1 + k][l] += pr[k] * px;
      acc[kP2 + k][l] += pr[k] * px2;
    }
    for (int k = 0; k < 3; ++k) {
      acc[kUt0 + k][l] += u[k] * tv;
      acc[kUt1 + k][l] += u[k] * tv * px;
      acc[kUi0 + k][l] += u[k] * iv;
      acc[kUi1 + k][l] += u[k] * iv * px;
      acc[kU0 + k][l] += u[k];
      acc[kU1 + k][l] += u[k] * px;
    }
  };
  int j = 0;
  for (; j + kLanes <= m; j += kLanes)
    for (int l = 0; l < kLanes; ++l) add(j + l, l);
  for (int l = 0; j < m; ++j, ++l) add(j, l);
  for (int k = 0; k < kRowSums; ++k) {
    double t = 0;
    for (int l = 0; l < kLanes; ++l) t += acc[k][l];
    out[k] = t;
  }
}

EccSums AccumulateEcc(const EccImages& e, const cv::Matx33d& W) {
  const int rows = e.tmpl.rows, cols = e.tmpl.cols;
  const int bands = (rows + kBand - 1) / kBand;
  std::vector<EccSums> part(static_cast<std::size_t>(bands));
  const double xmax = e.input.cols - 1, ymax = e.input.rows - 1;
  ParallelFor(cv::Range(0, bands), [&](const cv::Range& r) {
    // The valid pixels of one row: x, template, warped input, u.
    std::vector<float> buf(6 * static_cast<std::size_t>(cols));
    float* bx = buf.data();
    float* bt = bx + cols;
    float* bi = bt + cols;
    float* const bu[3] = {bi + cols, bi + 2 * cols, bi + 3 * cols};
    for (int b = r.start; b < r.end; ++b) {
      EccSums& s = part[static_cast<std::size_t>(b)];
      // Tiles of kBand rows x kTile columns: the input pixels a tile reads stay in the cache
      // from one of its rows to the next.
      for (int x_start = 0; x_start < cols; x_start += kTile)
        for (int y = b * kBand; y < std::min(rows, (b + 1) * kBand); ++y) {
          const float* t_row = e.tmpl.ptr<float>(y);
          const std::uint8_t* m_row = e.tmask.empty() ? nullptr : e.tmask.ptr<std::uint8_t>(y);
          const double nx = W(0, 1) * y + W(0, 2), ny = W(1, 1) * y + W(1, 2),
                       nw = W(2, 1) * y + W(2, 2);
          int m = 0;
          for (int x = x_start; x < std::min(cols, x_start + kTile); ++x) {
            if (m_row && !m_row[x]) continue;
            const double w = W(2, 0) * x + nw;
            if (!(w > 0)) continue;
            const double inv = 1 / w;
            const double X = (W(0, 0) * x + nx) * inv, Y = (W(1, 0) * x + ny) * inv;
            if (!(X >= 0 && Y >= 0 && X < xmax && Y < ymax)) continue;
            const int x0 = static_cast<int>(X), y0 = static_cast<int>(Y);
            const float fx = static_cast<float>(X - x0), fy = static_cast<float>(Y - y0);
            if (!e.valid.ptr<std::uint8_t>(y0 + (fy >= 0.5f))[x0 + (fx >= 0.5f)]) continue;
            const float* q0 = e.input.ptr<float>(y0) + 3 * x0;
            const float* q1 = e.input.ptr<float>(y0 + 1) + 3 * x0;
            const float w00 = (1 - fx) * (1 - fy), w01 = fx * (1 - fy), w10 = (1 - fx) * fy,
                        w11 = fx * fy;
            float v[3];
            for (int c = 0; c < 3; ++c)
              v[c] = w00 * q0[c] + w01 * q0[3 + c] + w10 * q1[c] + w11 * q1[3 + c];
            const auto fi = static_cast<float>(inv);
            const float a = v[1] * fi, c = v[2] * fi;
            bx[m] = static_cast<float>(x);
            bt[m] = t_row[x];
            bi[m] = v[0];
            bu[0][m] = a;
            bu[1][m] = c;
            bu[2][m] = -(static_cast<float>(X) * a + static_cast<float>(Y) * c);
            ++m;
          }
          double rs[kRowSums];
          SumRow(bx, bt, bi, bu, m, rs);
          s.n += rs[kN], s.t += rs[kT], s.i += rs[kI];
          s.tt += rs[kTT], s.ii += rs[kII], s.ti += rs[kTI];
          // Parameter k of J: kind 0 = x u_c, 1 = y u_c, 2 = u_c, with c its component of u.
          const double yd = y;
          const auto kind = [](int k) { return k < 3 ? 0 : k < 6 ? 1 : 2; };
          const auto comp = [](int k) { return k < 6 ? k % 3 : k - 6; };
          const auto lin = [&](int w0, int w1, int k) {
            const int c = comp(k);
            return kind(k) == 0 ? rs[w1 + c] : kind(k) == 1 ? yd * rs[w0 + c] : rs[w0 + c];
          };
          for (int k = 0; k < 8; ++k) {
            s.j[k] += lin(kU0, kU1, k);
            s.jt[k] += lin(kUt0, kUt1, k);
            s.ji[k] += lin(kUi0, kUi1, k);
          }
          int q = 0;
          for (int k = 0; k < 8; ++k)
            for (int l = k; l < 8; ++l) {
              const int pk = kPair[comp(k)][comp(l)];
              const int lo = std::min(kind(k), kind(l)), hi = std::max(kind(k), kind(l));
              double v;
              if (lo == 0 && hi == 0)
                v = rs[kP2 + pk];  // x x
              else if (lo == 0 && hi == 1)
                v = yd * rs[kP1 + pk];  // x y
              else if (lo == 0)
                v = rs[kP1 + pk];  // x 1
              else if (lo == 1 && hi == 1)
                v = yd * yd * rs[kP0 + pk];  // y y
              else if (lo == 1)
                v = yd * rs[kP0 + pk];  // y 1
              else
                v = rs[kP0 + pk];  // 1 1
              s.jj[q++] += v;
            }
        }
    }
  });
  EccSums total;
  for (const auto& p : part) total.Add(p);
  return total;
}

// cv::findTransformECC's forward-additive iterations for MOTION_HOMOGRAPHY (Evangelidis and
// Psarakis, 2008), with each iteration's warps, Jacobian and projections made in one pass over
// the template (AccumulateEcc) instead of whole-image passes, and exact bilinear sampling.
// W (normalised, W(2,2) = 1) maps template pixels to input pixels and is updated in place.
// Returns "" on success, or why not.
// `made` counts the iterations; `converged` says whether they stopped by epsilon.
std::string IterateEcc(const EccImages& e, int iterations, double epsilon, cv::Matx33d* W,
                       int* made, bool* converged) {
  double rho = -1, last_rho = -epsilon;
  for (*made = 0; *made < iterations && std::abs(rho - last_rho) >= epsilon; ++*made) {
    const EccSums s = AccumulateEcc(e, *W);
    if (s.n < 16) return "overlap too small for photometric alignment";
    const double mi = s.i / s.n, mt = s.t / s.n;
    const double img_norm2 = s.ii - s.n * mi * mi, tmp_norm2 = s.tt - s.n * mt * mt;
    const double correlation = s.ti - s.n * mt * mi;
    last_rho = rho;
    rho = correlation / std::sqrt(img_norm2 * tmp_norm2);
    if (!std::isfinite(rho)) return "ECC did not converge: NaN encountered";
    cv::Matx<double, 8, 8> hessian;
    int q = 0;
    for (int k = 0; k < 8; ++k)
      for (int l = k; l < 8; ++l) hessian(k, l) = hessian(l, k) = s.jj[q++];
    cv::Vec<double, 8> ip, tp;
    for (int k = 0; k < 8; ++k) {
      ip[k] = s.ji[k] - mi * s.j[k];  // J projected on the zero-mean warped input
      tp[k] = s.jt[k] - mt * s.j[k];  // and on the zero-mean template
    }
    bool ok = true;
    const cv::Matx<double, 8, 8> hinv = hessian.inv(cv::DECOMP_LU, &ok);
    if (!ok) return "ECC did not converge: singular Hessian";
    const cv::Vec<double, 8> iph = hinv * ip;
    const double lambda_n = img_norm2 - ip.dot(iph);
    const double lambda_d = correlation - tp.dot(iph);
    if (!(lambda_d > 0))
      return "ECC did not converge: the correlation would be minimised (images uncorrelated or "
             "not overlapping)";
    const double lambda = lambda_n / lambda_d;
    const cv::Vec<double, 8> dp = hinv * (lambda * tp - ip);
    // Parameter order of the Jacobian: W00 W10 W20 W01 W11 W21 W02 W12.
    cv::Matx33d& w = *W;
    w(0, 0) += dp[0], w(1, 0) += dp[1], w(2, 0) += dp[2];
    w(0, 1) += dp[3], w(1, 1) += dp[4], w(2, 1) += dp[5];
    w(0, 2) += dp[6], w(1, 2) += dp[7];
  }
  *converged = std::abs(rho - last_rho) < epsilon;
  return "";
}

cv::Mat Resized(const cv::Mat& m, double s) {
  if (s == 1.0) return m;
  cv::Mat out;
  const cv::Size size(std::max(1, static_cast<int>(std::lround(m.cols * s))),
                      std::max(1, static_cast<int>(std::lround(m.rows * s))));
  cv::resize(m, out, size, 0, 0, cv::INTER_AREA);
  return out;
}

// The pixels of `tmpl` (float) that H maps inside `input` (float) and whose neighbourhood
// correlates with it: local NCC over a Gaussian window of σ `sigma` px at least `ratio` x the
// NCC of the whole overlap. `*overlap_px` gets the overlap's pixel count. Empty when the overlap
// is too small or does not correlate (NCC <= 0): there is nothing to be robust about.
cv::Mat ConsistentPixels(const cv::Mat& tmpl, const cv::Mat& input, const cv::Matx33d& H,
                         double sigma, double ratio, double* overlap_px) {
  cv::Mat warped, inside;
  cv::warpPerspective(input, warped, cv::Mat(H), tmpl.size(),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, 0);
  const cv::Mat overlap = OverlapMask(tmpl.size(), input.size(), H, 2);
  overlap.convertTo(inside, CV_32F, 1.0 / 255);
  const cv::Mat t = tmpl.mul(inside), i = warped.mul(inside);
  const auto local = [&](const cv::Mat& m) {
    cv::Mat out;
    cv::GaussianBlur(m, out, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
    return out;
  };
  const cv::Mat tt = t.mul(t), ii = i.mul(i), ti = t.mul(i);
  // The overlap's NCC from the same sums.
  const double n = cv::sum(inside)[0];
  *overlap_px = n;
  if (n < 16) return {};
  const double st = cv::sum(t)[0], si = cv::sum(i)[0];
  const double vt_all = cv::sum(tt)[0] - st * st / n, vi_all = cv::sum(ii)[0] - si * si / n;
  const double rho =
      vt_all > 0 && vi_all > 0 ? (cv::sum(ti)[0] - st * si / n) / std::sqrt(vt_all * vi_all) : 0;
  if (!(rho > 0)) return {};
  cv::Mat w = local(inside);
  cv::max(w, 1e-6, w);
  const cv::Mat mt = local(t) / w, mi = local(i) / w;
  // Variances clamped at 0 (float cancellation); flat neighbourhoods get NCC 0 and are left
  // out, which costs nothing: they have no gradient to align.
  const cv::Mat vt = cv::max(local(tt) / w - mt.mul(mt), 0);
  const cv::Mat vi = cv::max(local(ii) / w - mi.mul(mi), 0);
  const cv::Mat cov = local(ti) / w - mt.mul(mi);
  cv::Mat denom;
  cv::sqrt(cv::max(vt.mul(vi), 1e-12), denom);
  cv::Mat keep = cov / denom >= ratio * rho;
  keep &= overlap;
  return keep;
}

}  // namespace

std::string EccOptions::Problem() const {
  if (levels < 1 || levels > 8) return "levels must be in [1, 8]";
  if (iterations < 1 || iterations > 1000) return "iterations must be in [1, 1000]";
  if (!(epsilon >= 0 && std::isfinite(epsilon))) return "epsilon must be finite and >= 0";
  if (max_long_side < 64 || max_long_side > 16384) return "max_long_side must be in [64, 16384]";
  if (!(highpass_sigma >= 0 && highpass_sigma <= 1000))
    return "highpass_sigma must be in [0, 1000]";
  if (!(contrast_sigma_px >= 0 && contrast_sigma_px <= 1000))
    return "contrast_sigma_px must be in [0, 1000]";
  if (!(robust_sigma_px >= 1 && robust_sigma_px <= 50)) return "robust_sigma_px must be in [1, 50]";
  if (!(robust_ncc_ratio >= 0 && robust_ncc_ratio < 1)) return "robust_ncc_ratio must be in [0, 1)";
  return "";
}

cv::Matx33d ScaleHomography(const cv::Matx33d& H, double s1x, double s1y, double s2x, double s2y) {
  return Normalised(ScaleMatrix(s2x, s2y) * H * ScaleMatrix(s1x, s1y).inv());
}

double OverlapNcc(const cv::Mat& first, const cv::Mat& second, const cv::Matx33d& H,
                  const cv::Mat& mask_first) {
  // Float views as they are (the refinement passes its high-passed float images), else copies.
  cv::Mat a = first, b = second;
  if (a.type() != CV_32F) first.convertTo(a, CV_32F);
  if (b.type() != CV_32F) second.convertTo(b, CV_32F);
  // Pixels of `first` whose image lies inside `second` with a 2-px margin.
  const double xmax = b.cols - 3, ymax = b.rows - 3;
  double n = 0, sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  for (int y = 0; y < a.rows; ++y) {
    const float* row = a.ptr<float>(y);
    const std::uint8_t* m_row = mask_first.empty() ? nullptr : mask_first.ptr<std::uint8_t>(y);
    double rsa = 0, rsb = 0, rsaa = 0, rsbb = 0, rsab = 0;
    int rn = 0;
    for (int x = 0; x < a.cols; ++x) {
      if (m_row && !m_row[x]) continue;
      double X, Y;
      if (!Map(H, x, y, &X, &Y) || !(X >= 2 && Y >= 2 && X <= xmax && Y <= ymax)) continue;
      const double u = row[x], v = Bilinear(b, static_cast<float>(X), static_cast<float>(Y));
      ++rn, rsa += u, rsb += v, rsaa += u * u, rsbb += v * v, rsab += u * v;
    }
    n += rn, sa += rsa, sb += rsb, saa += rsaa, sbb += rsbb, sab += rsab;
  }
  if (n < 16) return 0;
  const double cov = sab - sa * sb / n, va = saa - sa * sa / n, vb = sbb - sb * sb / n;
  return va > 0 && vb > 0 ? cov / std::sqrt(va * vb) : 0;
}

EccResult RefineHomographyEcc(const cv::Mat& first, const cv::Mat& second, const cv::Matx33d& H0,
                              const EccOptions& o) {
  EccResult r;
  if (first.empty() || second.empty() || first.type() != CV_8U || second.type() != CV_8U) {
    r.failure = "ECC needs two non-empty 8-bit grey images";
    return r;
  }
  if (const std::string problem = o.Problem(); !problem.empty()) {
    r.failure = "ECC option " + problem;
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
    const double contrast = o.contrast_sigma_px > 0 ? std::max(1.0, o.contrast_sigma_px * k) : 0;
    const cv::Mat f = HighPass(Resized(first, s1), sigma, contrast);
    const cv::Mat s = HighPass(Resized(second, s2), sigma, contrast);
    if (std::min({f.cols, f.rows, s.cols, s.rows}) < 32) continue;  // too small to align
    // Per-axis factors as cv::resize made them.
    const double f1x = static_cast<double>(f.cols) / first.cols,
                 f1y = static_cast<double>(f.rows) / first.rows;
    const double f2x = static_cast<double>(s.cols) / second.cols,
                 f2y = static_cast<double>(s.rows) / second.rows;
    const cv::Matx33d Hl = ScaleHomography(H, f1x, f1y, f2x, f2y);
    const cv::Mat overlap = OverlapMask(f.size(), s.size(), Hl, 2);
    if (cv::countNonZero(overlap) < 0.05 * f.total()) {
      r.failure = "overlap too small for photometric alignment";
      return r;
    }
    // ECC's work per iteration grows with the template, and its start-up with the input image:
    // both are cropped to what the overlap covers, with a margin. Pixels outside the overlap
    // carry no weight in ECC anyway, and template pixels the warp moves off the input crop count
    // as outside it: a warp moved further than the margin loses only the overlap's edge from
    // the sums. Hc maps the template crop to the input crop.
    const int margin = 16;
    const cv::Rect crop1 = GrownBoundingRect(overlap, margin);
    const cv::Mat in_second = OverlapMask(s.size(), f.size(), Hl.inv(), 0);
    const cv::Rect crop2 = GrownBoundingRect(in_second, margin);
    if (crop2.width < 8 || crop2.height < 8) {
      r.failure = "overlap too small for photometric alignment";
      return r;
    }
    const cv::Mat fc = f(crop1), sc = s(crop2);
    const cv::Matx33d to_crop =
        Translation(-crop2.x, -crop2.y) * Hl * Translation(crop1.x, crop1.y);
    // The starting estimate in the crops, for the NCC before.
    const cv::Matx33d H0c = Translation(-crop2.x, -crop2.y) *
                            ScaleHomography(H0, f1x, f1y, f2x, f2y) * Translation(crop1.x, crop1.y);
    if (level == 0) r.ncc_before = OverlapNcc(fc, sc, H0c);
    // The valid pixels of the INPUT image (`second`): a template pixel counts while the warp
    // maps it onto one, so the overlap follows the warp. A 2-px border of the crop is left out
    // (interpolation and gradients there would read outside it).
    cv::Mat valid_c(sc.size(), CV_8U, cv::Scalar(0));
    valid_c(cv::Rect(2, 2, sc.cols - 4, sc.rows - 4)).setTo(255);
    cv::Matx33d Hc = Normalised(to_crop);
    int made = 0;
    bool converged = false;
    EccImages prepared = PrepareEcc(fc, sc, valid_c);
    const std::string failed =
        IterateEcc(prepared, o.iterations, o.epsilon, &Hc, &made, &converged);
    if (level == 0) {
      r.iterations = made;
      r.converged = converged;
    }
    if (!failed.empty()) {
      r.failure = failed;
      return r;
    }
    if (!Finite(Hc)) {
      r.failure = "ECC gave a non-finite warp";
      return r;
    }
    cv::Mat robust_mask;  // the pixels the robust pass kept (empty: it did not run)
    // A second pass stops by epsilon only after two iterations. A first pass that ran to its
    // limit and left the correlation lower than the start's was diverging: the pixels that
    // agree with where it ended would only hold the second pass there.
    std::optional<double> first_pass_ncc;  // at the first pass's end, computed once
    const cv::Matx33d first_pass_end = Hc;
    const auto FirstPassNcc = [&] {
      if (!first_pass_ncc) first_pass_ncc = OverlapNcc(fc, sc, first_pass_end);
      return *first_pass_ncc;
    };
    if (level == 0 && !converged && FirstPassNcc() <= OverlapNcc(fc, sc, Normalised(to_crop)))
      r.diverged = true;
    if (level == 0 && o.robust && o.iterations >= 2 && !r.diverged) {
      // The second pass, from where the first stopped, without the pixels that disagree. It
      // runs even when the first did not converge but raised the correlation: changed seafloor
      // can keep that one moving.
      double in_overlap = 0;
      const cv::Mat keep =
          ConsistentPixels(fc, sc, Hc, o.robust_sigma_px, o.robust_ncc_ratio, &in_overlap);
      const double kept = keep.empty() ? 0 : cv::countNonZero(keep);
      if (in_overlap > 0 && kept >= kRobustMinKept * in_overlap) {
        cv::Matx33d Hr = Hc;
        int made_r = 0;
        bool converged_r = false;
        prepared.tmask = keep;
        if (IterateEcc(prepared, o.iterations, o.epsilon, &Hr, &made_r, &converged_r).empty() &&
            converged_r && Finite(Hr)) {
          Hc = Hr;
          robust_mask = keep;
          r.iterations += made_r;
          r.converged = true;
          r.robust_kept = true;
          r.robust_excluded = 1 - kept / in_overlap;
          // Both NCCs over the same pixels: the overlap less what the robust pass left out.
          r.ncc_before = OverlapNcc(fc, sc, H0c, robust_mask);
        }
      }
    }
    if (level == 0)
      r.ncc_after = r.robust_kept ? OverlapNcc(fc, sc, Hc, robust_mask) : FirstPassNcc();
    const cv::Matx33d Hn =
        Normalised(Translation(crop2.x, crop2.y) * Hc * Translation(-crop1.x, -crop1.y));
    H = ScaleHomography(Hn, 1 / f1x, 1 / f1y, 1 / f2x, 1 / f2y);
  }
  r.H = H;
  r.success = true;
  return r;
}

}  // namespace underloc
