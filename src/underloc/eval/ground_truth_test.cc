#include "underloc/eval/ground_truth.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/progress.h"

namespace underloc::eval {
namespace {

TEST(GroundTruth, InclusiveRadiusAndHalfMetre) {
  // Offsets of exactly 0.5 m are positives (≤ R); 0.5000001 m is not.
  const std::vector<Point2> db = {{0, 0}, {0.5, 0}, {0, -0.5}, {0.5000001, 0}, {-0.3, -0.3}};
  const std::vector<Point2> q = {{0, 0}, {10, 10}, {0.25, 0}};
  const GroundTruth gt = GroundTruth::Build(db, q, 0.5);
  EXPECT_EQ(gt.Positives(0), (std::vector<int>{0, 1, 2, 4}));  // |(-0.3,-0.3)| = 0.424
  EXPECT_TRUE(gt.Positives(1).empty());
  // (0,-0.5) is 0.559 m away, (-0.3,-0.3) 0.626 m.
  EXPECT_EQ(gt.Positives(2), (std::vector<int>{0, 1, 3}));
  EXPECT_EQ(gt.NumQueriesWithPositive(), 2u);
  EXPECT_EQ(gt.NumPositivePairs(), 7u);
  EXPECT_TRUE(gt.IsPositive(0, 4));
  EXPECT_FALSE(gt.IsPositive(0, 3));
}

TEST(GroundTruth, MatchesBruteForceOnRandomUtmLikePoints) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> ux(692000.0, 692060.0), uy(-30.0, 30.0);
  std::vector<Point2> db(800), q(300);
  for (auto& p : db) p = {ux(rng), uy(rng)};
  for (auto& p : q) p = {ux(rng), uy(rng)};
  for (double r : {0.5, 3.0, 7.25}) {
    const GroundTruth gt = GroundTruth::Build(db, q, r);
    for (std::size_t i = 0; i < q.size(); ++i) {
      std::vector<int> expect;
      for (std::size_t d = 0; d < db.size(); ++d) {
        if (std::hypot(db[d].x_m - q[i].x_m, db[d].y_m - q[i].y_m) <= r) {
          expect.push_back(static_cast<int>(d));
        }
      }
      ASSERT_EQ(gt.Positives(i), expect) << "query " << i << " radius " << r;
    }
  }
}

TEST(GroundTruth, RejectsBadInput) {
  EXPECT_THROW(GroundTruth::Build({}, {}, 0.0), OptionError);
  EXPECT_THROW(GroundTruth::Build({}, {}, -1.0), OptionError);
  EXPECT_THROW(GroundTruth::Build({}, {}, std::numeric_limits<double>::quiet_NaN()), OptionError);
  EXPECT_THROW(GroundTruth::Build({{0, std::numeric_limits<double>::quiet_NaN()}}, {}, 1.0), Error);
  EXPECT_THROW(GroundTruth::FromPositives({{0, 3}}, 3), Error);
  const GroundTruth gt = GroundTruth::FromPositives({{2, 0, 2}, {}}, 3);
  EXPECT_EQ(gt.Positives(0), (std::vector<int>{0, 2}));
}

// Timing note for docs/benchmark.md (no assertion): run with --gtest_also_run_disabled_tests.
TEST(GroundTruth, DISABLED_Timing10kBy10k) {
  std::mt19937_64 rng(1);
  // A 10k-image survey over 100 m × 100 m (about 1 m spacing), radius 5 m.
  std::uniform_real_distribution<double> u(0.0, 100.0);
  std::vector<Point2> db(10000), q(10000);
  for (auto& p : db) p = {u(rng), u(rng)};
  for (auto& p : q) p = {u(rng), u(rng)};
  for (double r : {0.5, 5.0, 10.0}) {
    Stopwatch sw;
    const GroundTruth gt = GroundTruth::Build(db, q, r);
    std::cout << "10k x 10k radius " << r << " m: " << sw.ElapsedMs() << " ms, "
              << gt.NumPositivePairs() << " positive pairs\n";
  }
  // 100k × 100k over 1 km × 1 km (one image per 10 m²).
  std::uniform_real_distribution<double> big(0.0, 1000.0);
  std::vector<Point2> db2(100000), q2(100000);
  for (auto& p : db2) p = {big(rng), big(rng)};
  for (auto& p : q2) p = {big(rng), big(rng)};
  for (double r : {0.5, 5.0}) {
    Stopwatch sw;
    const GroundTruth gt = GroundTruth::Build(db2, q2, r);
    std::cout << "100k x 100k radius " << r << " m: " << sw.ElapsedMs() << " ms, "
              << gt.NumPositivePairs() << " positive pairs\n";
  }
}

TEST(GroundTruth, ExactDistanceInsideThePlanarSearchRadius) {
  // Planar positions say all three are within 2 m; the exact distance (here: planar x only,
  // standing in for haversine or 3-D) decides, inclusive.
  const std::vector<Point2> db = {{0, 0}, {1.0, 1.5}, {1.5, 0}};
  const std::vector<Point2> q = {{0, 0}};
  const GroundTruth gt = GroundTruth::Build(db, q, 1.0, 2.0, [&](std::size_t d, std::size_t qi) {
    return std::abs(db[d].x_m - q[qi].x_m);
  });
  EXPECT_EQ(gt.Positives(0), (std::vector<int>{0, 1}));
  EXPECT_THROW(GroundTruth::Build(db, q, 1.0, 0.5, [](std::size_t, std::size_t) { return 0.0; }),
               OptionError);
}

}  // namespace
}  // namespace underloc::eval
