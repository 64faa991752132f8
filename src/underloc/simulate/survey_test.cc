#include "underloc/simulate/survey.h"

#include <gtest/gtest.h>

#include <cmath>

#include "underloc/simulate/render.h"
#include "underloc/simulate/truth.h"

namespace underloc::simulate {
namespace {

cv::Point2d Project(const CameraModel& cam, const CameraPose& pose, cv::Vec3d X) {
  const cv::Vec3d xc = pose.R_world_camera.t() * (X - pose.centre_m);
  const cv::Vec3d p = cam.K * xc;
  return {p[0] / p[2], p[1] / p[2]};
}

CameraPose Pose(double x, double y, double alt, double heading, double pitch, double roll) {
  CameraPose p;
  p.centre_m = {x, y, alt};
  p.heading_deg = heading;
  p.R_world_camera = CameraRotation(heading, pitch, roll);
  return p;
}

TEST(Camera, IntrinsicsFollowFieldOfView) {
  CameraOptions o;
  const CameraModel c = MakeCamera(o);
  EXPECT_NEAR(c.K(0, 0), 320.0 / std::tan(35.0 * M_PI / 180), 1e-9);
  EXPECT_DOUBLE_EQ(c.K(0, 2), 319.5);
  EXPECT_DOUBLE_EQ(c.K(1, 2), 239.5);
}

TEST(Camera, GoldenNadirProjection) {
  const CameraModel cam = MakeCamera(CameraOptions());
  const double f = 320.0 / std::tan(35.0 * M_PI / 180);  // 457.0074
  // Heading north, 2 m up: a point 1 m east appears f/2 px right of centre; 1 m north appears up.
  const CameraPose north = Pose(5, 5, 2, 0, 0, 0);
  const cv::Matx33d H = WorldToImageHomography(cam, north);
  const cv::Point2d e = ApplyHomography(H, {6, 5});
  EXPECT_NEAR(e.x, 319.5 + f / 2, 1e-9);
  EXPECT_NEAR(e.y, 239.5, 1e-9);
  const cv::Point2d n = ApplyHomography(H, {5, 6});
  EXPECT_NEAR(n.x, 319.5, 1e-9);
  EXPECT_NEAR(n.y, 239.5 - f / 2, 1e-9);
  // Heading east: image up is east, image right is south.
  const cv::Matx33d He = WorldToImageHomography(cam, Pose(5, 5, 2, 90, 0, 0));
  EXPECT_NEAR(ApplyHomography(He, {6, 5}).y, 239.5 - f / 2, 1e-9);
  EXPECT_NEAR(ApplyHomography(He, {5, 4}).x, 319.5 + f / 2, 1e-9);
  // The third coordinate is the depth.
  const cv::Vec3d w = H * cv::Vec3d(5, 5, 1);
  EXPECT_NEAR(w[2], 2.0, 1e-12);
}

TEST(Camera, HomographyEqualsPinholeProjectionWithTilt) {
  const CameraModel cam = MakeCamera(CameraOptions());
  for (double heading : {0.0, 37.0, -140.0}) {
    const CameraPose p = Pose(3, -2, 2.5, heading, 6, -4);
    const cv::Matx33d H = WorldToImageHomography(cam, p);
    for (cv::Point2d X : {cv::Point2d(3.4, -1.8), cv::Point2d(2.1, -2.9), cv::Point2d(3, -2)}) {
      const cv::Point2d a = ApplyHomography(H, X);
      const cv::Point2d b = Project(cam, p, {X.x, X.y, 0});
      EXPECT_NEAR(a.x, b.x, 1e-9);
      EXPECT_NEAR(a.y, b.y, 1e-9);
    }
  }
}

TEST(Camera, QuaternionMatchesRotation) {
  for (double h : {0.0, 90.0, 179.0, -63.0}) {
    const cv::Matx33d R = CameraRotation(h, 3, -2);
    const cv::Vec4d q = RotationToQuaternion(R);
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    const cv::Matx33d Rq(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                         2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                         2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y));
    EXPECT_LT(cv::norm(Rq - R), 1e-9) << h;
    EXPECT_NEAR(cv::determinant(R), 1.0, 1e-12);
  }
}

TEST(MapGeometry, TransformsAreInverse) {
  SimulatorOptions o;
  o.site.size_m = 5;
  const MapGeometry g = MakeMapGeometry(o);
  EXPECT_DOUBLE_EQ(g.metres_per_px, 0.004);
  const cv::Point2d p(1.234, 4.321);
  const cv::Point2d uv = g.ToMap(p);
  const cv::Point2d q = ApplyHomography(g.MetresToMap(), p);
  EXPECT_NEAR(uv.x, q.x, 1e-9);
  EXPECT_NEAR(uv.y, q.y, 1e-9);
  const cv::Point2d back = g.ToMetres(uv);
  EXPECT_NEAR(back.x, p.x, 1e-12);
  EXPECT_NEAR(back.y, p.y, 1e-12);
  // North-up: larger y is a smaller row.
  EXPECT_LT(g.ToMap({0, 5}).y, g.ToMap({0, 0}).y);
  // The site lies inside the map with a margin.
  EXPECT_GT(g.ToMap({0, 0}).x, 100);
  EXPECT_LT(g.ToMap({5, 0}).x, g.width_px - 100);
}

TEST(MapGeometry, MegapixelCapEnlargesPixels) {
  SimulatorOptions o;
  o.site.size_m = 50;
  o.map.max_megapixels = 16;
  const MapGeometry g = MakeMapGeometry(o);
  EXPECT_GT(g.metres_per_px, 0.004);
  EXPECT_LE(static_cast<double>(g.width_px) * g.height_px, 16e6 * 1.01);
}

TEST(Trajectory, PatternsStayInRegionAndAreOrdered) {
  for (Pattern pat : {Pattern::kLawnmower, Pattern::kTransect, Pattern::kSpiral}) {
    SCOPED_TRACE(ToString(pat));
    SimulatorOptions o;
    o.site.size_m = 10;
    o.site.images_per_visit = 50;
    o.survey.pattern = pat;
    o.survey.heading_deg = 30;
    const CameraModel cam = MakeCamera(o.camera);
    std::mt19937_64 rng(3);
    const VisitPlan plan = PlanVisit(o, cam, 1, 30, rng);
    const auto poses = SampleTrajectory(o, plan, rng);
    ASSERT_EQ(poses.size(), 50u);
    for (size_t i = 0; i < poses.size(); ++i) {
      EXPECT_GE(poses[i].centre_m[0], -1e-9);
      EXPECT_LE(poses[i].centre_m[0], 10 + 1e-9);
      EXPECT_GE(poses[i].centre_m[1], -1e-9);
      EXPECT_LE(poses[i].centre_m[1], 10 + 1e-9);
      EXPECT_GT(poses[i].centre_m[2], 1.5);
      if (i > 0) {
        EXPECT_GT(poses[i].ts_ns, poses[i - 1].ts_ns);
      }
    }
  }
}

TEST(Trajectory, RevisitHeadingAndPartialOverlap) {
  SimulatorOptions o = PresetOptions("hard");
  const CameraModel cam = MakeCamera(o.camera);
  std::mt19937_64 rng(5);
  const VisitPlan v1 = PlanVisit(o, cam, 1, 0, rng);
  const VisitPlan v2 = PlanVisit(o, cam, 2, v1.heading_deg, rng);
  EXPECT_EQ(v1.offset_m, cv::Point2d(0, 0));
  EXPECT_LT(v1.region_m.x + v1.region_m.width, o.site.size_m);  // partial: visit 1 on the left
  EXPECT_GT(v2.region_m.x, 0);                                  // visit 2 on the right
  EXPECT_GT(v2.region_m.x, 0);
  EXPECT_LT(v2.region_m.x, v1.region_m.x + v1.region_m.width);  // they overlap
  EXPECT_GT(v1.start_ns + 300LL * 86400 * 1000000000LL, 0);
  EXPECT_GT(v2.start_ns - v1.start_ns, 300LL * 86400 * 1000000000LL);  // about a year apart
}

}  // namespace
}  // namespace underloc::simulate
