#include "underloc/change/cover.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"

namespace underloc::change {

CoverSampling ParseCoverSampling(const std::string& name) {
  if (name == "stratified") return CoverSampling::kStratified;
  if (name == "random") return CoverSampling::kRandom;
  if (name == "grid") return CoverSampling::kGrid;
  throw OptionError("cover sampling '" + name + "' unknown; allowed: stratified, random, grid");
}

std::string CoverSamplingName(CoverSampling s) {
  switch (s) {
    case CoverSampling::kStratified:
      return "stratified";
    case CoverSampling::kRandom:
      return "random";
    case CoverSampling::kGrid:
      return "grid";
  }
  return "stratified";
}

void CoverPointOptions::Check() const {
  if (points < 1 || points > 100000)
    throw OptionError("CoverPointOptions.points must be 1..100000");
}

nlohmann::json CoverPointOptions::ToJson() const {
  return {{"points", points}, {"sampling", CoverSamplingName(sampling)}, {"seed", seed}};
}

CoverPointOptions CoverPointOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "cover_points");
  CoverPointOptions o;
  f.Get("points", o.points);
  f.GetEnum("sampling", o.sampling, ParseCoverSampling);
  f.Get("seed", o.seed);
  o.Check();
  return o;
}

std::pair<double, double> WilsonInterval(int64_t k, int64_t n, double confidence) {
  if (!(confidence >= 0.5 && confidence <= 0.999))
    throw OptionError("confidence must be in [0.5, 0.999]");
  if (n <= 0) return {0.0, 1.0};
  // Two-sided normal quantile by bisection on erfc (no table, any level).
  const double alpha = 1.0 - confidence;
  double lo = 0.0, hi = 10.0;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (std::erfc(mid / std::sqrt(2.0)) > alpha ? lo : hi) = mid;
  }
  const double z = 0.5 * (lo + hi), z2 = z * z;
  const double p = static_cast<double>(k) / n;
  const double denom = 1.0 + z2 / n;
  const double centre = (p + z2 / (2.0 * n)) / denom;
  const double half = z * std::sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom;
  // k = 0 and k = n have their bounds at exactly 0 and 1 (the formula gives them up to rounding).
  return {k == 0 ? 0.0 : std::max(0.0, centre - half), k == n ? 1.0 : std::min(1.0, centre + half)};
}

namespace {

CoverTable EmptyTable(const ClassTable& table, bool by_points, double confidence) {
  CoverTable t;
  t.by_points = by_points;
  t.confidence = confidence;
  for (const auto& c : table.classes) t.classes.push_back({c.id, c.name, 0, 0, 0, 0});
  std::sort(t.classes.begin(), t.classes.end(),
            [](const ClassCover& a, const ClassCover& b) { return a.id < b.id; });
  return t;
}

void Finish(CoverTable& t) {
  for (auto& c : t.classes) {
    c.fraction = t.total > 0 ? static_cast<double>(c.count) / t.total : 0.0;
    if (t.by_points) {
      std::tie(c.ci_low, c.ci_high) = WilsonInterval(c.count, t.total, t.confidence);
    } else {
      c.ci_low = c.ci_high = c.fraction;
    }
  }
}

int LabelAt(const cv::Mat& labels, int x, int y) {
  return labels.depth() == CV_16U ? labels.at<uint16_t>(y, x) : labels.at<uchar>(y, x);
}

void CheckLabels(const cv::Mat& labels, const char* what) {
  if (labels.empty() || labels.channels() != 1 ||
      (labels.depth() != CV_8U && labels.depth() != CV_16U))
    throw Error(std::string(what) + ": the label map must be CV_8U or CV_16U, one channel");
}

// Index of each id in t.classes (-1 = unknown).
std::vector<int> IdIndex(const CoverTable& t) {
  std::vector<int> index(65536, -1);
  for (std::size_t i = 0; i < t.classes.size(); ++i) index[t.classes[i].id] = static_cast<int>(i);
  return index;
}

[[noreturn]] void UnknownLabel(int id, int x, int y) {
  throw Error("label " + std::to_string(id) + " at (" + std::to_string(x) + ", " +
              std::to_string(y) + ") is not in the class table");
}

}  // namespace

void CoverTable::Add(const CoverTable& o) {
  if (o.by_points != by_points || o.classes.size() != classes.size())
    throw Error("CoverTable::Add: tables of different kinds or classes");
  for (std::size_t i = 0; i < classes.size(); ++i) {
    if (classes[i].id != o.classes[i].id)
      throw Error("CoverTable::Add: tables of different classes");
    classes[i].count += o.classes[i].count;
  }
  total += o.total;
  Finish(*this);
}

const ClassCover* CoverTable::Find(int id) const {
  for (const auto& c : classes)
    if (c.id == id) return &c;
  return nullptr;
}

nlohmann::json CoverTable::ToJson() const {
  nlohmann::json cls = nlohmann::json::array();
  for (const auto& c : classes)
    cls.push_back({{"id", c.id},
                   {"name", c.name},
                   {"count", c.count},
                   {"fraction", c.fraction},
                   {"ci_low", c.ci_low},
                   {"ci_high", c.ci_high}});
  return {{"method", by_points ? "points" : "labels"},
          {"confidence", confidence},
          {"total", total},
          {"classes", cls}};
}

std::vector<cv::Point> SampleCoverPoints(cv::Size size, const cv::Mat& region,
                                         const CoverPointOptions& o) {
  o.Check();
  if (size.width <= 0 || size.height <= 0) throw Error("SampleCoverPoints: empty image");
  if (!region.empty() && (region.type() != CV_8U || region.size() != size))
    throw Error("SampleCoverPoints: the region must be CV_8U of the image size");
  auto usable = [&](int x, int y) { return region.empty() || region.at<uchar>(y, x) != 0; };
  std::mt19937_64 rng(o.seed);
  std::vector<cv::Point> out;
  if (o.sampling == CoverSampling::kRandom) {
    std::uniform_int_distribution<int> ux(0, size.width - 1), uy(0, size.height - 1);
    if (!region.empty() && cv::countNonZero(region) == 0) return out;
    for (int tries = 0; static_cast<int>(out.size()) < o.points && tries < 1000 * o.points;
         ++tries) {
      const cv::Point p(ux(rng), uy(rng));
      if (usable(p.x, p.y)) out.push_back(p);
    }
    return out;
  }
  // The grid nearest to N cells with square-ish cells: cols = round(sqrt(N * aspect)),
  // rows = round(N / cols); every cell gets one point (cols * rows may differ from N slightly).
  const double aspect = static_cast<double>(size.width) / size.height;
  const int cols = std::max(1, static_cast<int>(std::lround(std::sqrt(o.points * aspect))));
  const int rows = std::max(1, static_cast<int>(std::lround(static_cast<double>(o.points) / cols)));
  const double cw = static_cast<double>(size.width) / cols,
               ch = static_cast<double>(size.height) / rows;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < cols * rows; ++i) {
    const int cx = i % cols, cy = i / cols;
    const double fx = o.sampling == CoverSampling::kGrid ? 0.5 : u(rng);
    const double fy = o.sampling == CoverSampling::kGrid ? 0.5 : u(rng);
    const int x = std::clamp(static_cast<int>((cx + fx) * cw), 0, size.width - 1);
    const int y = std::clamp(static_cast<int>((cy + fy) * ch), 0, size.height - 1);
    if (usable(x, y)) out.emplace_back(x, y);
  }
  return out;
}

CoverTable CoverFromLabels(const cv::Mat& labels, const cv::Mat& region, const ClassTable& table) {
  CheckLabels(labels, "CoverFromLabels");
  if (!region.empty() && (region.type() != CV_8U || region.size() != labels.size()))
    throw Error("CoverFromLabels: the region must be CV_8U of the label map's size");
  CoverTable t = EmptyTable(table, false, 1.0);
  const std::vector<int> index = IdIndex(t);
  for (int y = 0; y < labels.rows; ++y)
    for (int x = 0; x < labels.cols; ++x) {
      if (!region.empty() && !region.at<uchar>(y, x)) continue;
      const int id = LabelAt(labels, x, y);
      if (index[id] < 0) UnknownLabel(id, x, y);
      ++t.classes[index[id]].count;
      ++t.total;
    }
  Finish(t);
  return t;
}

CoverTable CoverFromPoints(const cv::Mat& labels, const std::vector<cv::Point>& points,
                           const ClassTable& table, double confidence) {
  CheckLabels(labels, "CoverFromPoints");
  WilsonInterval(0, 1, confidence);  // validates the level
  CoverTable t = EmptyTable(table, true, confidence);
  const std::vector<int> index = IdIndex(t);
  for (const auto& p : points) {
    if (p.x < 0 || p.y < 0 || p.x >= labels.cols || p.y >= labels.rows)
      throw Error("CoverFromPoints: point (" + std::to_string(p.x) + ", " + std::to_string(p.y) +
                  ") is outside the label map");
    const int id = LabelAt(labels, p.x, p.y);
    if (index[id] < 0) UnknownLabel(id, p.x, p.y);
    ++t.classes[index[id]].count;
    ++t.total;
  }
  Finish(t);
  return t;
}

std::vector<CoverChange> CoverChangeInOverlap(const cv::Mat& db_labels,
                                              const cv::Mat& query_labels_warped,
                                              const cv::Mat& overlap, const ClassTable& table) {
  if (db_labels.size() != query_labels_warped.size() || overlap.size() != db_labels.size() ||
      overlap.type() != CV_8U)
    throw Error("CoverChangeInOverlap: label maps and overlap must have the database image's size");
  const CoverTable a = CoverFromLabels(db_labels, overlap, table);
  const CoverTable b = CoverFromLabels(query_labels_warped, overlap, table);
  std::vector<CoverChange> out;
  for (std::size_t i = 0; i < a.classes.size(); ++i)
    out.push_back({a.classes[i].id, a.classes[i].name, a.classes[i].fraction, b.classes[i].fraction,
                   b.classes[i].fraction - a.classes[i].fraction});
  return out;
}

}  // namespace underloc::change
