#include "underloc/change/classical.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc/slic.hpp>
#include <vector>

#include "underloc/change/amg.h"
#include "underloc/core/error.h"

namespace underloc::change {

void ClassicalOptions::Check() const {
  auto fail = [](const std::string& m) { throw OptionError("ClassicalOptions." + m); };
  if (region_size_px < 4 || region_size_px > 200) fail("region_size_px must be in 4..200");
  if (!(ruler > 0.0f)) fail("ruler must be > 0");
  if (iterations < 1 || iterations > 100) fail("iterations must be in 1..100");
  if (!(blur_sigma_px >= 0.0 && blur_sigma_px <= 10.0)) fail("blur_sigma_px must be in [0, 10]");
  if (!(flatten_sigma_frac >= 0.0 && flatten_sigma_frac <= 1.0)) {
    fail("flatten_sigma_frac must be in [0, 1]");
  }
  if (!(distance_thresh > 0.0)) fail("distance_thresh must be > 0");
  if (!(texture_weight >= 0.0)) fail("texture_weight must be >= 0");
  if (!(min_spread > 0.0)) fail("min_spread must be > 0");
  if (open_radius_px < 0 || open_radius_px > 20) fail("open_radius_px must be in 0..20");
  if (min_region_px < 0) fail("min_region_px must be >= 0");
}

ClassTable ClassicalClassTable() {
  ClassTable t;
  t.classes = {{0, "background", cv::Vec3b(128, 128, 128)},
               {1, "structure", cv::Vec3b(0, 200, 255)}};
  t.background_id = 0;
  return t;
}

namespace {

constexpr int kFeatures = 4;  // L, a, b, texture

// Area-weighted median of values[i] with weights w[i].
double WeightedMedian(std::vector<std::pair<double, double>> vw) {
  std::sort(vw.begin(), vw.end());
  double total = 0.0;
  for (const auto& p : vw) total += p.second;
  double acc = 0.0;
  for (const auto& p : vw) {
    acc += p.second;
    if (acc >= 0.5 * total) return p.first;
  }
  return vw.empty() ? 0.0 : vw.back().first;
}

}  // namespace

ImageMasks SegmentClassical(const cv::Mat& bgr, const ClassicalOptions& options) {
  options.Check();
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    throw Error("SegmentClassical: needs an 8-bit 3-channel BGR image");
  }
  cv::Mat f32;
  bgr.convertTo(f32, CV_32F, 1.0 / 255.0);
  if (options.blur_sigma_px > 0.0) {
    cv::GaussianBlur(f32, f32, cv::Size(), options.blur_sigma_px, options.blur_sigma_px,
                     cv::BORDER_REFLECT101);
  }
  cv::Mat lab;
  cv::cvtColor(f32, lab, cv::COLOR_BGR2Lab);  // L 0..100, a/b about -127..127
  if (options.flatten_sigma_frac > 0.0) {
    std::vector<cv::Mat> c3;
    cv::split(lab, c3);
    cv::Mat low;
    const double sigma = options.flatten_sigma_frac * std::max(bgr.cols, bgr.rows);
    cv::GaussianBlur(c3[0], low, cv::Size(), sigma, sigma, cv::BORDER_REFLECT101);
    c3[0] = c3[0] - low + cv::mean(c3[0])[0];
    cv::merge(c3, lab);
  }

  cv::Ptr<cv::ximgproc::SuperpixelSLIC> slic = cv::ximgproc::createSuperpixelSLIC(
      lab, cv::ximgproc::SLICO, options.region_size_px, options.ruler);
  slic->iterate(options.iterations);
  slic->enforceLabelConnectivity(25);
  cv::Mat sp;
  slic->getLabels(sp);
  const int n_sp = slic->getNumberOfSuperpixels();

  // Texture: gradient magnitude of L.
  std::vector<cv::Mat> ch;
  cv::split(lab, ch);
  cv::Mat gx, gy, grad;
  cv::Sobel(ch[0], gx, CV_32F, 1, 0, 3, 0.25);
  cv::Sobel(ch[0], gy, CV_32F, 0, 1, 3, 0.25);
  cv::magnitude(gx, gy, grad);

  std::vector<std::array<double, kFeatures>> sum(n_sp, {0, 0, 0, 0});
  std::vector<double> area(n_sp, 0.0);
  for (int y = 0; y < sp.rows; ++y) {
    const int* l = sp.ptr<int>(y);
    const cv::Vec3f* p = lab.ptr<cv::Vec3f>(y);
    const float* g = grad.ptr<float>(y);
    for (int x = 0; x < sp.cols; ++x) {
      const int s = l[x];
      if (s < 0 || s >= n_sp) continue;
      sum[s][0] += p[x][0];
      sum[s][1] += p[x][1];
      sum[s][2] += p[x][2];
      sum[s][3] += g[x];
      area[s] += 1.0;
    }
  }
  std::vector<std::array<double, kFeatures>> feat(n_sp);
  for (int s = 0; s < n_sp; ++s) {
    for (int k = 0; k < kFeatures; ++k) feat[s][k] = area[s] > 0 ? sum[s][k] / area[s] : 0.0;
  }
  std::array<double, kFeatures> centre{}, spread{};
  for (int k = 0; k < kFeatures; ++k) {
    std::vector<std::pair<double, double>> vw;
    for (int s = 0; s < n_sp; ++s) {
      if (area[s] > 0) vw.emplace_back(feat[s][k], area[s]);
    }
    centre[k] = WeightedMedian(vw);
    for (auto& p : vw) p.first = std::abs(p.first - centre[k]);
    // 1.4826 * MAD estimates a standard deviation for Gaussian data.
    spread[k] = std::max(options.min_spread, 1.4826 * WeightedMedian(vw));
  }
  const std::array<double, kFeatures> weight{1.0, 1.0, 1.0, options.texture_weight};
  std::vector<uchar> is_structure(n_sp, 0);
  for (int s = 0; s < n_sp; ++s) {
    double d2 = 0.0;
    for (int k = 0; k < kFeatures; ++k) {
      const double z = (feat[s][k] - centre[k]) / spread[k];
      d2 += weight[k] * z * z;
    }
    is_structure[s] = std::sqrt(d2) > options.distance_thresh ? 255 : 0;
  }
  cv::Mat merged(sp.size(), CV_8U);
  for (int y = 0; y < sp.rows; ++y) {
    const int* l = sp.ptr<int>(y);
    uchar* m = merged.ptr<uchar>(y);
    for (int x = 0; x < sp.cols; ++x) m[x] = (l[x] >= 0 && l[x] < n_sp) ? is_structure[l[x]] : 0;
  }
  if (options.open_radius_px > 0) {
    const int r = options.open_radius_px;
    const cv::Mat k = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1));
    cv::morphologyEx(merged, merged, cv::MORPH_OPEN, k, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT,
                     cv::Scalar(0));
  }
  if (options.min_region_px > 0) {
    RemoveSmallRegions(merged, options.min_region_px, /*holes=*/true);
    // Islands: unlike SAM2 keep nothing when every island is small.
    cv::Mat labels, stats, centroids;
    const int n = cv::connectedComponentsWithStats(merged, labels, stats, centroids, 8, CV_32S);
    std::vector<uchar> keep(n, 0);
    for (int i = 1; i < n; ++i)
      keep[i] = stats.at<int>(i, cv::CC_STAT_AREA) >= options.min_region_px;
    for (int y = 0; y < merged.rows; ++y) {
      const int* l = labels.ptr<int>(y);
      uchar* m = merged.ptr<uchar>(y);
      for (int x = 0; x < merged.cols; ++x) m[x] = keep[l[x]] ? 255 : 0;
    }
  }
  ImageMasks out;
  out.merged = merged;
  cv::Mat cc;
  const int n_cc = cv::connectedComponents(merged, cc, 8, CV_32S);
  if (n_cc - 1 > 65535) throw Error("SegmentClassical: more than 65535 regions");
  cc.convertTo(out.instances, CV_16U);
  out.labels = cv::Mat::zeros(merged.size(), CV_16U);
  out.labels.setTo(cv::Scalar(1), merged);
  out.class_table = ClassicalClassTable();
  out.source = "classical:slic";
  return out;
}

}  // namespace underloc::change
