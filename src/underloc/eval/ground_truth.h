#pragma once
// Ground truth of a place-recognition benchmark from positions (paper §V, reference.md §2).
//
// Positions are metres in one planar frame (local or UTM, one zone per dataset); only x and y are
// used, depth is ignored. A database image d is a positive of query q when the planar distance
// |p_q − p_d| ≤ radius_m (inclusive; radius_m is a real number, 0.5 works). Built with a uniform
// grid of cell size radius_m over the database, so the cost is O((|D| + |Q|) log |D| + #pairs),
// not |Q|×|D|.
#include <cstddef>
#include <functional>
#include <vector>

namespace underloc::eval {

// A planar position in metres.
struct Point2 {
  double x_m = 0.0;
  double y_m = 0.0;
};

class GroundTruth {
 public:
  GroundTruth() = default;
  // Throws underloc::Error when radius_m is not finite and > 0 or a position is not finite (the
  // message names the list and index).
  static GroundTruth Build(const std::vector<Point2>& db, const std::vector<Point2>& queries,
                           double radius_m);
  // As Build, for distances the plane only approximates (haversine on latitude/longitude, 3-D
  // Euclidean): pairs within search_radius_m on the plane (which must bound the planar distance
  // of every true positive) are positive when distance(db_index, query_index) <= radius_m.
  static GroundTruth Build(const std::vector<Point2>& db, const std::vector<Point2>& queries,
                           double radius_m, double search_radius_m,
                           const std::function<double(std::size_t, std::size_t)>& distance);
  // Builds from explicit positive lists (indices into the database, any order, duplicates
  // removed). Throws when an index is out of range.
  static GroundTruth FromPositives(std::vector<std::vector<int>> positives, std::size_t num_db,
                                   double radius_m = 0.0);

  std::size_t num_queries() const { return positives_.size(); }
  std::size_t num_db() const { return num_db_; }
  double radius_m() const { return radius_m_; }
  // Database indices within the radius of query q, ascending.
  const std::vector<int>& Positives(std::size_t q) const { return positives_.at(q); }
  bool IsPositive(std::size_t q, int db_index) const;
  // Number of queries with at least one positive in the database.
  std::size_t NumQueriesWithPositive() const;
  // Total number of positive (query, db) pairs.
  std::size_t NumPositivePairs() const;

 private:
  std::vector<std::vector<int>> positives_;
  std::size_t num_db_ = 0;
  double radius_m_ = 0.0;
};

}  // namespace underloc::eval
