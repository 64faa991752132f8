#pragma once
// Percent cover per class, the way reef monitoring reports it: from a full label map (every pixel
// counts) or by the point-count method of CoralNet / CPCe (N points, each scored with the class
// under it), with a binomial confidence interval; and the cover change between two visits over the
// co-registered overlap only (the pixels both visits saw).
//
//   const auto pts = SampleCoverPoints(labels.size(), overlap, CoverPointOptions{});
//   const CoverTable a = CoverFromPoints(labels, pts, table, 0.95);
//   const CoverTable b = CoverFromLabels(labels, overlap, table);
//   CoverTable visit = a; visit.Add(other_image);   // per visit: counts pooled over images
//
// Confidence interval of a point count: Wilson's score interval for k of n points (well behaved
// for k = 0 and k = n, unlike the normal approximation); pooled tables recompute it from the pooled
// counts (points of different images are treated as one sample). Label-map cover is a census of
// the region's pixels: its interval is the fraction itself.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/change/masks.h"

namespace underloc::change {

enum class CoverSampling {
  kStratified,  // one uniform random point per cell of the grid (CPCe's stratified random)
  kRandom,      // N uniform random points
  kGrid,        // the centres of the grid's cells
  // The grid: cols = round(sqrt(N * width / height)), rows = round(N / cols) (about N cells).
};
CoverSampling ParseCoverSampling(const std::string& name);  // "stratified" | "random" | "grid"
std::string CoverSamplingName(CoverSampling s);

struct CoverPointOptions {
  int points = 100;  // N points per image (about N for the grid kinds), 1..100000
  CoverSampling sampling = CoverSampling::kStratified;
  std::uint64_t seed = 1;  // random and stratified sampling
  void Check() const;
  nlohmann::json ToJson() const;
  static CoverPointOptions FromJson(const nlohmann::json& j);  // missing keys keep defaults
};

struct ClassCover {
  int id = 0;
  std::string name;
  int64_t count = 0;  // pixels (label map) or points (point count) of the class
  double fraction = 0;
  double ci_low = 0, ci_high = 0;  // confidence interval of `fraction`
};

struct CoverTable {
  bool by_points = false;           // point count (true) or label-map census (false)
  double confidence = 0.95;         // level of the intervals
  int64_t total = 0;                // pixels or points counted
  std::vector<ClassCover> classes;  // every class of the table, ascending id

  // Pools another table of the same kind and classes (a visit = its images); throws otherwise.
  void Add(const CoverTable& other);
  const ClassCover* Find(int id) const;
  nlohmann::json ToJson() const;
};

// Wilson score interval of k successes in n trials at `confidence` (0.5..0.999); [0, 1] for n = 0.
std::pair<double, double> WilsonInterval(int64_t k, int64_t n, double confidence);

// Points (pixel centres) inside `region` (CV_8U, nonzero = usable; empty = whole image), seeded and
// deterministic. Stratified and grid points of a cell outside the region are dropped (so fewer
// than N may come back when the region is not the whole image); random points are drawn inside it.
std::vector<cv::Point> SampleCoverPoints(cv::Size size, const cv::Mat& region,
                                         const CoverPointOptions& options);

// Census of a label map (CV_16U or CV_8U class ids of `table`) inside `region` (empty = all).
// Throws underloc::Error naming the pixel of an id not in the table.
CoverTable CoverFromLabels(const cv::Mat& labels, const cv::Mat& region, const ClassTable& table);
// Point count: the class under each point.
CoverTable CoverFromPoints(const cv::Mat& labels, const std::vector<cv::Point>& points,
                           const ClassTable& table, double confidence = 0.95);

struct CoverChange {
  int id = 0;
  std::string name;
  double db_fraction = 0, query_fraction = 0;  // cover in each visit, over the overlap
  double change = 0;                           // query - database (fraction of the overlap)
};
// Cover of each class in both visits over the overlap only: db_labels in database pixels and the
// query's labels warped into the database image (ChangeResult::query_labels_warped).
std::vector<CoverChange> CoverChangeInOverlap(const cv::Mat& db_labels,
                                              const cv::Mat& query_labels_warped,
                                              const cv::Mat& overlap, const ClassTable& table);

}  // namespace underloc::change
