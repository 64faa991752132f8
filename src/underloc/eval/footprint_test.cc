// Footprint geometry by hand, exact convex intersection, and the gridded ground truth against a
// brute-force loop.
#include "underloc/eval/footprint.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "underloc/core/error.h"

namespace underloc::eval {
namespace {

constexpr double kPi = 3.14159265358979323846;

// 100 x 50 pixels, 90° horizontal field of view: fx = fy = 50, the image spans ±1 x ±0.5 in
// normalised coordinates, so ±2 m x ±1 m at 2 m altitude.
PinholeIntrinsics Camera() { return {50, 50, 49.5, 24.5, 100, 50}; }

TEST(Footprint, NadirRectangleByHand) {
  FootprintPose pose;
  pose.x_m = 10;
  pose.y_m = 20;
  pose.altitude_m = 2;
  pose.R_world_camera = NadirCameraRotation(0, 0, 0);  // image up = north
  const auto fp = GroundFootprint(pose, Camera());
  ASSERT_TRUE(fp);
  ASSERT_EQ(fp->size(), 4u);
  // Top-left pixel edge: west and north.
  EXPECT_NEAR((*fp)[0].x_m, 8.0, 1e-12);
  EXPECT_NEAR((*fp)[0].y_m, 21.0, 1e-12);
  EXPECT_NEAR((*fp)[2].x_m, 12.0, 1e-12);
  EXPECT_NEAR((*fp)[2].y_m, 19.0, 1e-12);
  EXPECT_NEAR(PolygonArea(*fp), 8.0, 1e-12);
  // Heading 90° (east): image up points east, so the top-left corner lies north-east.
  pose.R_world_camera = NadirCameraRotation(kPi / 2, 0, 0);
  const auto east = GroundFootprint(pose, Camera());
  ASSERT_TRUE(east);
  EXPECT_NEAR((*east)[0].x_m, 11.0, 1e-12);
  EXPECT_NEAR((*east)[0].y_m, 22.0, 1e-12);
  EXPECT_NEAR(PolygonArea(*east), 8.0, 1e-12);
  // Pitched 20°: still a convex quadrilateral, larger than nadir.
  pose.R_world_camera = NadirCameraRotation(0, 20 * kPi / 180, 0);
  const auto pitched = GroundFootprint(pose, Camera());
  ASSERT_TRUE(pitched);
  EXPECT_GT(PolygonArea(*pitched), 8.0);
  // Looking at the horizon or with no altitude: no footprint.
  pose.R_world_camera = NadirCameraRotation(0, 80 * kPi / 180, 0);
  EXPECT_FALSE(GroundFootprint(pose, Camera()));
  pose.R_world_camera = NadirCameraRotation(0, 0, 0);
  pose.altitude_m = 0;
  EXPECT_FALSE(GroundFootprint(pose, Camera()));
}

TEST(Footprint, OverlapOfSquaresByHand) {
  const Polygon a = {{0, 0}, {2, 0}, {2, 2}, {0, 2}};
  const Polygon b = {{1, 0}, {3, 0}, {3, 2}, {1, 2}};
  const Polygon small = {{1.5, 1.5}, {1.5, 1.0}, {1.0, 1.0}, {1.0, 1.5}};  // clockwise, inside a
  auto o = Overlap(a, b);
  EXPECT_NEAR(o.overlap, 0.5, 1e-12);
  EXPECT_NEAR(o.iou, 2.0 / 6.0, 1e-12);
  o = Overlap(a, small);
  EXPECT_NEAR(o.overlap, 1.0, 1e-12);  // fully inside the larger one
  EXPECT_NEAR(o.iou, 0.25 / 4.0, 1e-12);
  const Polygon far = {{5, 5}, {6, 5}, {6, 6}, {5, 6}};
  EXPECT_TRUE(ConvexIntersection(a, far).empty());
  EXPECT_DOUBLE_EQ(Overlap(a, far).overlap, 0.0);
  // A rotated square (diamond) on a: exact area of the octagon-free case by hand: the diamond
  // with vertices on the square's edge midpoints covers half the square.
  const Polygon diamond = {{1, 0}, {2, 1}, {1, 2}, {0, 1}};
  EXPECT_NEAR(PolygonArea(ConvexIntersection(a, diamond)), 2.0, 1e-12);
}

TEST(Footprint, GriddedGroundTruthEqualsBruteForce) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> pos(0, 30), head(-kPi, kPi), tilt(-0.2, 0.2),
      alt(1.5, 3.0);
  auto random_footprints = [&](int n) {
    std::vector<std::optional<Polygon>> out;
    for (int i = 0; i < n; ++i) {
      FootprintPose p;
      p.x_m = pos(rng);
      p.y_m = pos(rng);
      p.altitude_m = alt(rng);
      p.R_world_camera = NadirCameraRotation(head(rng), tilt(rng), tilt(rng));
      out.push_back(i % 17 == 5 ? std::nullopt : GroundFootprint(p, Camera()));
    }
    return out;
  };
  const auto db = random_footprints(300), q = random_footprints(120);
  for (double f : {0.1, 0.5, 0.9}) {
    const auto g = BuildFootprintGroundTruth(db, q, f);
    std::size_t pairs = 0;
    for (std::size_t i = 0; i < q.size(); ++i) {
      std::vector<int> expect;
      for (std::size_t d = 0; d < db.size(); ++d)
        if (q[i] && db[d] && Overlap(*q[i], *db[d]).overlap >= f)
          expect.push_back(static_cast<int>(d));
      EXPECT_EQ(g.gt.Positives(i), expect) << "query " << i << " F " << f;
      pairs += expect.size();
    }
    EXPECT_EQ(g.pairs.size(), pairs);
    if (f == 0.1) {
      EXPECT_GT(pairs, 50u);  // the test exercises real overlaps
    }
  }
  EXPECT_THROW(BuildFootprintGroundTruth(db, q, 0.0), OptionError);
}

}  // namespace
}  // namespace underloc::eval
