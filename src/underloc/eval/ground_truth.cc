#include "underloc/eval/ground_truth.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>

#include "underloc/core/error.h"

namespace underloc::eval {
namespace {

std::int64_t CellKey(std::int64_t ix, std::int64_t iy) {
  return (ix << 32) ^ static_cast<std::int64_t>(static_cast<std::uint32_t>(iy));
}

void CheckFinite(const std::vector<Point2>& pts, const char* what) {
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (!std::isfinite(pts[i].x_m) || !std::isfinite(pts[i].y_m)) {
      throw Error(std::string("ground truth: ") + what + " position " + std::to_string(i) +
                  " is not finite");
    }
  }
}

}  // namespace

GroundTruth GroundTruth::Build(const std::vector<Point2>& db, const std::vector<Point2>& queries,
                               double radius_m) {
  const double r2 = radius_m * radius_m;
  return Build(db, queries, radius_m, radius_m, [&](std::size_t d, std::size_t q) {
    const double ex = db[d].x_m - queries[q].x_m;
    const double ey = db[d].y_m - queries[q].y_m;
    const double e2 = ex * ex + ey * ey;
    // Compared squared, as before: the planar test stays exact at the boundary.
    return e2 <= r2 ? 0.0 : std::numeric_limits<double>::infinity();
  });
}

GroundTruth GroundTruth::Build(const std::vector<Point2>& db, const std::vector<Point2>& queries,
                               double radius_m, double search_radius_m,
                               const std::function<double(std::size_t, std::size_t)>& distance) {
  if (!std::isfinite(radius_m) || radius_m <= 0.0) {
    throw OptionError("ground truth: radius_m must be finite and > 0, got " +
                      std::to_string(radius_m));
  }
  if (!std::isfinite(search_radius_m) || search_radius_m < radius_m) {
    throw OptionError("ground truth: search radius must be finite and >= the radius");
  }
  CheckFinite(db, "database");
  CheckFinite(queries, "query");
  // Grid of cell size search_radius_m; a query only needs its own cell and the 8 neighbours.
  const double cell = search_radius_m;
  auto cell_of = [cell](double v) {
    const double c = std::floor(v / cell);
    if (std::abs(c) > 2.0e9) throw Error("ground truth: coordinate too large for the grid");
    return static_cast<std::int64_t>(c);
  };
  std::vector<std::pair<std::int64_t, int>> keyed(db.size());
  for (std::size_t i = 0; i < db.size(); ++i) {
    keyed[i] = {CellKey(cell_of(db[i].x_m), cell_of(db[i].y_m)), static_cast<int>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  const double s2 = search_radius_m * search_radius_m;

  GroundTruth gt;
  gt.num_db_ = db.size();
  gt.radius_m_ = radius_m;
  gt.positives_.resize(queries.size());
  for (std::size_t q = 0; q < queries.size(); ++q) {
    const std::int64_t cx = cell_of(queries[q].x_m);
    const std::int64_t cy = cell_of(queries[q].y_m);
    std::vector<int>& out = gt.positives_[q];
    for (std::int64_t dx = -1; dx <= 1; ++dx) {
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        const std::int64_t key = CellKey(cx + dx, cy + dy);
        auto it = std::lower_bound(keyed.begin(), keyed.end(), std::make_pair(key, -1));
        for (; it != keyed.end() && it->first == key; ++it) {
          const Point2& p = db[it->second];
          const double ex = p.x_m - queries[q].x_m;
          const double ey = p.y_m - queries[q].y_m;
          if (ex * ex + ey * ey > s2) continue;
          if (distance(static_cast<std::size_t>(it->second), q) <= radius_m)
            out.push_back(it->second);
        }
      }
    }
    std::sort(out.begin(), out.end());
  }
  return gt;
}

GroundTruth GroundTruth::FromPositives(std::vector<std::vector<int>> positives, std::size_t num_db,
                                       double radius_m) {
  GroundTruth gt;
  gt.num_db_ = num_db;
  gt.radius_m_ = radius_m;
  for (std::size_t q = 0; q < positives.size(); ++q) {
    auto& p = positives[q];
    for (int d : p) {
      if (d < 0 || static_cast<std::size_t>(d) >= num_db) {
        throw Error("ground truth: query " + std::to_string(q) + " has positive " +
                    std::to_string(d) + " outside the database of " + std::to_string(num_db));
      }
    }
    std::sort(p.begin(), p.end());
    p.erase(std::unique(p.begin(), p.end()), p.end());
  }
  gt.positives_ = std::move(positives);
  return gt;
}

bool GroundTruth::IsPositive(std::size_t q, int db_index) const {
  const auto& p = positives_.at(q);
  return std::binary_search(p.begin(), p.end(), db_index);
}

std::size_t GroundTruth::NumQueriesWithPositive() const {
  std::size_t n = 0;
  for (const auto& p : positives_) n += p.empty() ? 0 : 1;
  return n;
}

std::size_t GroundTruth::NumPositivePairs() const {
  std::size_t n = 0;
  for (const auto& p : positives_) n += p.size();
  return n;
}

}  // namespace underloc::eval
