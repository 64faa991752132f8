#include "underloc/geometry/homography.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <sstream>
#include <stdexcept>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/json_fields.h"

namespace underloc {

void HomographyOptions::Check() const {
  if (method != "magsac" && method != "ransac")
    throw OptionError("homography.method must be magsac or ransac, got '" + method + "'");
  if (!(threshold_px > 0 && threshold_px < 100))
    throw OptionError("homography.threshold_px must be in (0, 100)");
  if (!(confidence > 0 && confidence < 1))
    throw OptionError("homography.confidence must be in (0, 1)");
  if (max_iterations < 10) throw OptionError("homography.max_iterations must be >= 10");
  if (min_inliers < 4) throw OptionError("homography.min_inliers must be >= 4");
  if (restarts < 1 || restarts > 64) throw OptionError("homography.restarts must be in [1, 64]");
  if (threads < 1 || threads > 1024) throw OptionError("homography.threads must be in [1, 1024]");
}

nlohmann::json HomographyOptions::ToJson() const {
  return {{"method", method},           {"threshold_px", threshold_px},
          {"confidence", confidence},   {"max_iterations", max_iterations},
          {"min_inliers", min_inliers}, {"restarts", restarts},
          {"threads", threads}};
}

HomographyOptions HomographyOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "homography");
  HomographyOptions o;
  f.Get("method", o.method);
  f.Get("threshold_px", o.threshold_px);
  f.Get("confidence", o.confidence);
  f.Get("max_iterations", o.max_iterations);
  f.Get("min_inliers", o.min_inliers);
  f.Get("restarts", o.restarts);
  f.Get("threads", o.threads);
  o.Check();
  return o;
}

cv::Point2d ApplyHomography(const cv::Matx33d& H, const cv::Point2d& p) {
  const double w = H(2, 0) * p.x + H(2, 1) * p.y + H(2, 2);
  return {(H(0, 0) * p.x + H(0, 1) * p.y + H(0, 2)) / w,
          (H(1, 0) * p.x + H(1, 1) * p.y + H(1, 2)) / w};
}

HomographyReport EstimateHomography(const std::vector<cv::Point2d>& p1,
                                    const std::vector<cv::Point2d>& p2,
                                    const HomographyOptions& opt) {
  if (p1.size() != p2.size()) throw Error("EstimateHomography: point vectors differ in size");
  HomographyReport r;
  if (p1.size() < 4 || static_cast<int>(p1.size()) < opt.min_inliers) {
    r.failure = "too few matches (" + std::to_string(p1.size()) + ", need " +
                std::to_string(std::max(4, opt.min_inliers)) + ")";
    r.inlier_mask.assign(p1.size(), 0);
    return r;
  }
  cv::Mat mask;
  cv::Mat H;
  try {
    if (opt.method == "ransac") {
      H = cv::findHomography(p1, p2, cv::RANSAC, opt.threshold_px, mask, opt.max_iterations,
                             opt.confidence);
    } else {
      const double t2 = (opt.threshold_px / 3) * (opt.threshold_px / 3);
      std::vector<cv::Mat> models(opt.restarts), masks(opt.restarts);
      std::vector<double> scores(opt.restarts, std::numeric_limits<double>::infinity());
      std::vector<std::string> errors(opt.restarts);
      std::vector<std::exception_ptr> failures(opt.restarts);
      const int nt = std::min(opt.threads, opt.restarts);
#pragma omp parallel for num_threads(nt) schedule(static, 1) if (nt > 1)
      for (int seed = 0; seed < opt.restarts; ++seed) {
        try {
          cv::UsacParams prm;  // what cv::USAC_MAGSAC selects, with an explicit seed
          prm.confidence = opt.confidence;
          prm.maxIterations = opt.max_iterations;
          prm.threshold = opt.threshold_px;
          prm.sampler = cv::SAMPLING_UNIFORM;
          prm.score = cv::SCORE_METHOD_MAGSAC;
          prm.loMethod = cv::LOCAL_OPTIM_SIGMA;
          prm.loIterations = 10;
          prm.loSampleSize = 60;
          prm.randomGeneratorState = seed;
          cv::Mat h = cv::findHomography(p1, p2, masks[seed], prm);
          if (h.empty()) continue;
          double score = 0;
          const cv::Matx33d hx(h.ptr<double>());
          for (std::size_t i = 0; i < p1.size(); ++i) {
            const cv::Point2d d = ApplyHomography(hx, p1[i]) - p2[i];
            const double e2 = d.dot(d);
            score += std::isfinite(e2) ? std::min(e2, t2) : t2;
          }
          models[seed] = h;
          scores[seed] = score;
        } catch (const cv::Exception& e) {
          errors[seed] = e.what();
        } catch (...) {  // e.g. bad_alloc: must not leave the parallel region
          failures[seed] = std::current_exception();
        }
      }
      for (const auto& f : failures)
        if (f) std::rethrow_exception(f);
      // Lowest score wins, ties to the lower seed: the same model for any number of threads.
      int best = -1;
      for (int seed = 0; seed < opt.restarts; ++seed) {
        if (!errors[seed].empty()) {
          r.failure = "homography estimation failed: " + errors[seed];
          r.inlier_mask.assign(p1.size(), 0);
          return r;
        }
        if (!models[seed].empty() && (best < 0 || scores[seed] < scores[best])) best = seed;
      }
      if (best >= 0) {
        H = models[best];
        mask = masks[best];
      }
    }
  } catch (const cv::Exception& e) {
    r.failure = std::string("homography estimation failed: ") + e.what();
    r.inlier_mask.assign(p1.size(), 0);
    return r;
  }
  if (H.empty()) {
    r.failure = "no homography found (degenerate or inconsistent correspondences)";
    r.inlier_mask.assign(p1.size(), 0);
    return r;
  }
  r.H = cv::Matx33d(H.ptr<double>());
  if (std::abs(r.H(2, 2)) > 1e-12) r.H *= 1.0 / r.H(2, 2);
  r.inlier_mask.assign(mask.ptr<unsigned char>(), mask.ptr<unsigned char>() + mask.total());
  for (unsigned char m : r.inlier_mask) r.num_inliers += m != 0;
  if (r.num_inliers < opt.min_inliers) {
    r.failure = "too few inliers (" + std::to_string(r.num_inliers) + " < " +
                std::to_string(opt.min_inliers) + ")";
    return r;
  }
  r.success = true;
  return r;
}

ReprojectionError BidirectionalReprojectionError(const cv::Matx33d& H,
                                                 const std::vector<cv::Point2d>& p1,
                                                 const std::vector<cv::Point2d>& p2,
                                                 const std::vector<unsigned char>& mask) {
  if (p1.size() != p2.size() || (!mask.empty() && mask.size() != p1.size()))
    throw Error("BidirectionalReprojectionError: sizes differ");
  ReprojectionError e;
  const double inf = std::numeric_limits<double>::infinity();
  const double det = cv::determinant(H);
  const bool invertible = std::isfinite(det) && std::abs(det) > 1e-12;
  const cv::Matx33d Hi = invertible ? H.inv() : cv::Matx33d::eye();
  double sf = 0, sb = 0, mf = 0, mb = 0;
  for (std::size_t i = 0; i < p1.size(); ++i) {
    if (!mask.empty() && !mask[i]) continue;
    ++e.count;
    const cv::Point2d f = ApplyHomography(H, p1[i]) - p2[i];
    const cv::Point2d b = ApplyHomography(Hi, p2[i]) - p1[i];
    sf += f.dot(f);
    sb += b.dot(b);
    mf += std::sqrt(f.dot(f));
    mb += std::sqrt(b.dot(b));
  }
  if (e.count == 0) return e;
  if (!invertible) {
    e.forward_rmse_px = e.backward_rmse_px = e.bidirectional_px = inf;
    e.forward_mean_px = e.backward_mean_px = e.mean_bidirectional_px = inf;
    return e;
  }
  e.forward_rmse_px = std::sqrt(sf / e.count);
  e.backward_rmse_px = std::sqrt(sb / e.count);
  if (!std::isfinite(e.forward_rmse_px)) e.forward_rmse_px = inf;
  if (!std::isfinite(e.backward_rmse_px)) e.backward_rmse_px = inf;
  e.bidirectional_px = 0.5 * (e.forward_rmse_px + e.backward_rmse_px);
  e.forward_mean_px = std::isfinite(mf) ? mf / e.count : inf;
  e.backward_mean_px = std::isfinite(mb) ? mb / e.count : inf;
  e.mean_bidirectional_px = 0.5 * (e.forward_mean_px + e.backward_mean_px);
  return e;
}

std::string HomographyDegeneracy(const cv::Matx33d& H, int width, int height, double max_scale) {
  for (int i = 0; i < 9; ++i)
    if (!std::isfinite(H.val[i])) return "homography has non-finite entries";
  const double det = cv::determinant(H);
  if (std::abs(det) < 1e-12) return "homography is not invertible";
  const cv::Point2d c[4] = {
      {-0.5, -0.5}, {width - 0.5, -0.5}, {width - 0.5, height - 0.5}, {-0.5, height - 0.5}};
  cv::Point2d q[4];
  for (int i = 0; i < 4; ++i) {
    const double w = H(2, 0) * c[i].x + H(2, 1) * c[i].y + H(2, 2);
    if (!(w > 0)) return "image corner maps behind the camera (w <= 0)";
    q[i] = ApplyHomography(H, c[i]);
  }
  // Convex and same orientation as the source: all cross products positive.
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d a = q[(i + 1) % 4] - q[i], b = q[(i + 2) % 4] - q[(i + 1) % 4];
    if (a.x * b.y - a.y * b.x <= 0) return "homography folds or mirrors the image (non-convex)";
  }
  double area = 0;
  for (int i = 0; i < 4; ++i) area += q[i].x * q[(i + 1) % 4].y - q[(i + 1) % 4].x * q[i].y;
  const double ratio = 0.5 * std::abs(area) / (static_cast<double>(width) * height);
  if (ratio > max_scale * max_scale || ratio < 1.0 / (max_scale * max_scale))
    return "homography scales the image area by " + std::to_string(ratio) + " (outside 1/" +
           std::to_string(max_scale * max_scale) + ".." + std::to_string(max_scale * max_scale) +
           ")";
  return {};
}

double MeanCornerError(const cv::Matx33d& He, const cv::Matx33d& Ht, int width, int height) {
  const cv::Point2d c[4] = {
      {0, 0}, {width - 1.0, 0}, {width - 1.0, height - 1.0}, {0, height - 1.0}};
  double s = 0;
  for (const auto& p : c) s += cv::norm(ApplyHomography(He, p) - ApplyHomography(Ht, p));
  return s / 4;
}

namespace {
// Where H (H(2,2) = 1) maps (x, y), and the derivatives of that point by the 8 free entries of H
// (row-major, H(2,2) left out); false when the point maps to infinity.
bool MapWithJacobian(const cv::Matx33d& H, double x, double y, cv::Point2d* q,
                     cv::Matx<double, 2, 8>* J) {
  const double d = H(2, 0) * x + H(2, 1) * y + 1;
  if (!(std::abs(d) > 1e-12)) return false;
  const double X = (H(0, 0) * x + H(0, 1) * y + H(0, 2)) / d;
  const double Y = (H(1, 0) * x + H(1, 1) * y + H(1, 2)) / d;
  *q = {X, Y};
  *J = cv::Matx<double, 2, 8>::zeros();
  (*J)(0, 0) = x / d, (*J)(0, 1) = y / d, (*J)(0, 2) = 1 / d;
  (*J)(1, 3) = x / d, (*J)(1, 4) = y / d, (*J)(1, 5) = 1 / d;
  (*J)(0, 6) = -x * X / d, (*J)(0, 7) = -y * X / d;
  (*J)(1, 6) = -x * Y / d, (*J)(1, 7) = -y * Y / d;
  return true;
}

// A similarity moving the centroid of the masked points to the origin and their mean distance from
// it to sqrt(2) (Hartley's normalisation); sets *scale to its scale. False when they coincide.
bool Normalising(const std::vector<cv::Point2d>& p, const std::vector<unsigned char>& mask,
                 cv::Matx33d* T, double* scale) {
  cv::Point2d c(0, 0);
  int n = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (mask.empty() || mask[i]) c += p[i], ++n;
  if (n == 0) return false;
  c *= 1.0 / n;
  double d = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (mask.empty() || mask[i]) d += cv::norm(p[i] - c);
  d /= n;
  if (!(d > 0)) return false;
  *scale = std::sqrt(2.0) / d;
  *T = {*scale, 0, -*scale * c.x, 0, *scale, -*scale * c.y, 0, 0, 1};
  return true;
}
}  // namespace

double PredictedCornerError(const cv::Matx33d& H0, const std::vector<cv::Point2d>& p1,
                            const std::vector<cv::Point2d>& p2,
                            const std::vector<unsigned char>& mask, int width, int height) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (p1.size() != p2.size() || (!mask.empty() && mask.size() != p1.size())) return nan;
  // Made in normalised coordinates of both images: the normal matrix of pixel coordinates is
  // conditioned like (x X)^2, which would lose precision on large images.
  cv::Matx33d T1, T2;
  double s1 = 0, s2 = 0;
  if (!Normalising(p1, mask, &T1, &s1) || !Normalising(p2, mask, &T2, &s2)) return nan;
  cv::Matx33d H = T2 * H0 * T1.inv();
  if (!(std::abs(H(2, 2)) > 1e-12)) return nan;
  H *= 1.0 / H(2, 2);
  cv::Matx<double, 8, 8> JtJ = cv::Matx<double, 8, 8>::zeros();
  double sum_sq = 0;
  int n = 0;
  for (std::size_t i = 0; i < p1.size(); ++i) {
    if (!mask.empty() && !mask[i]) continue;
    const cv::Point2d a = ApplyHomography(T1, p1[i]);
    cv::Point2d q;
    cv::Matx<double, 2, 8> J;
    if (!MapWithJacobian(H, a.x, a.y, &q, &J)) return nan;
    JtJ += J.t() * J;
    const cv::Point2d r = q - ApplyHomography(T2, p2[i]);
    sum_sq += r.dot(r);
    ++n;
  }
  if (n < 5) return nan;
  // JtJ is symmetric: one eigendecomposition both checks it (collinear or coincident points leave
  // a direction of H unconstrained) and inverts it.
  cv::Vec<double, 8> lambda;
  cv::Matx<double, 8, 8> V;  // rows: eigenvectors, eigenvalues descending
  cv::eigen(JtJ, lambda, V);
  if (!(lambda[7] > 1e-12 * lambda[0])) return nan;
  cv::Matx<double, 8, 8> inv_lambda = cv::Matx<double, 8, 8>::zeros();
  for (int k = 0; k < 8; ++k) inv_lambda(k, k) = 1 / lambda[k];
  const cv::Matx<double, 8, 8> C = V.t() * inv_lambda * V * (sum_sq / (2.0 * n - 8));
  const double cx[4] = {0, width - 1.0, width - 1.0, 0};
  const double cy[4] = {0, 0, height - 1.0, height - 1.0};
  double s = 0;
  for (int c = 0; c < 4; ++c) {
    const cv::Point2d a = ApplyHomography(T1, {cx[c], cy[c]});
    cv::Point2d q;
    cv::Matx<double, 2, 8> G;
    if (!MapWithJacobian(H, a.x, a.y, &q, &G)) return nan;
    const cv::Matx22d S = G * C * G.t();  // normalised second-image units: / s2^2 in pixels
    // E|e| of a 2-D Gaussian displacement of per-axis variance v is sqrt(pi v / 2) =
    // sqrt(pi) / 2 sqrt(trace).
    s += std::sqrt(std::numbers::pi) / 2 * std::sqrt(std::max(0.0, S(0, 0) + S(1, 1))) / s2;
  }
  return s / 4;
}

void CheckHomography(const cv::Matx33d& H, const std::string& what) {
  for (int i = 0; i < 9; ++i) {
    if (!std::isfinite(H.val[i])) throw Error(what + ": homography has a non-finite entry");
  }
  const double scale = cv::norm(H, cv::NORM_INF);
  if (scale == 0.0 || std::abs(cv::determinant(H)) <= 1e-12 * scale * scale * scale) {
    throw Error(what + ": homography is singular");
  }
}

namespace {
// The 9 numbers of a JSON "H": flat or 3 rows of 3.
std::vector<double> JsonHomographyNumbers(const nlohmann::json& h, const std::string& where) {
  std::vector<double> v;
  try {
    for (const auto& e : h) {
      if (e.is_array()) {
        if (e.size() != 3) throw Error(where + ": \"H\" rows must have 3 numbers");
        for (const auto& x : e) v.push_back(x.get<double>());
      } else {
        v.push_back(e.get<double>());
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": \"H\" must hold 9 numbers: " + e.what());
  }
  return v;
}

std::vector<double> TextHomographyNumbers(std::string text, const std::string& where) {
  std::replace(text.begin(), text.end(), ',', ' ');
  std::replace(text.begin(), text.end(), ';', ' ');
  std::istringstream in(text);
  std::vector<double> v;
  std::string tok;
  while (in >> tok) {
    try {
      std::size_t pos = 0;
      v.push_back(std::stod(tok, &pos));
      if (pos != tok.size()) throw std::invalid_argument(tok);
    } catch (const std::exception&) {
      throw Error(where + ": not a number in the homography: '" + tok + "'");
    }
  }
  return v;
}
}  // namespace

cv::Matx33d ReadHomographyFile(const std::filesystem::path& path) {
  const std::string where = path.string();
  const std::string text = ReadFileToString(path);
  std::vector<double> v;
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '{') {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
      throw Error("invalid JSON in " + where + ": " + e.what());
    }
    if (j.is_object() && j.contains("H")) {
      v = JsonHomographyNumbers(j.at("H"), where);
    } else if (j.is_object() && j.contains("pairs") && j.at("pairs").is_array()) {
      const auto& pairs = j.at("pairs");
      if (pairs.size() != 1)
        throw Error(where + ": holds " + std::to_string(pairs.size()) +
                    " pairs; a homography file needs exactly one");
      if (!pairs[0].is_object() || !pairs[0].contains("H"))
        throw Error(where + ": pairs[0] has no key \"H\"");
      v = JsonHomographyNumbers(pairs[0].at("H"), where);
    } else {
      throw Error(where + ": JSON homography needs key \"H\" (or \"pairs\" with one pair)");
    }
  } else {
    v = TextHomographyNumbers(text, where);
  }
  if (v.size() != 9)
    throw Error(where + ": homography needs 9 numbers, found " + std::to_string(v.size()));
  cv::Matx33d H;
  for (int i = 0; i < 9; ++i) H.val[i] = v[i];
  CheckHomography(H, where);
  return H;
}

nlohmann::json HomographyToJson(const cv::Matx33d& H) {
  nlohmann::json j = nlohmann::json::array();
  for (int i = 0; i < 9; ++i) j.push_back(H.val[i]);
  return j;
}

}  // namespace underloc
