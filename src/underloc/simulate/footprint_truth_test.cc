// Footprint ground truth validated on the simulator: the footprint cast from each image's pose
// (eval/footprint.h) equals the one its exact homography gives, so the ground truth from the poses
// is the one from the homographies; the agreement of the noisy navigation's is printed.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <set>

#include "underloc/core/fs.h"
#include "underloc/eval/footprint.h"
#include "underloc/simulate/simulator.h"
#include "underloc/simulate/truth.h"

namespace underloc::simulate {
namespace {
namespace fs = std::filesystem;
constexpr double kDeg = 3.14159265358979323846 / 180;

TEST(FootprintTruth, PoseFootprintEqualsHomographyFootprint) {
  const fs::path root = fs::path(UNDERLOC_TEST_TMP) / "simulate" / "footprint_truth";
  fs::remove_all(root);
  SimulatorOptions o = PresetOptions("hard");  // heading, altitude and attitude vary
  o.seed = 11;
  o.site.size_m = 4;
  o.site.images_per_visit = 24;
  o.map.resolution_mm = 8;
  o.camera.width_px = 160;
  o.camera.height_px = 120;
  o.output.preview_max_px = 64;
  Simulate(o, root);
  const SurveyTruth t = LoadSurveyTruth(root);
  const auto hom = ReadJsonFile(root / "truth" / "homographies.json");
  const eval::PinholeIntrinsics cam{t.K(0, 0), t.K(1, 1),          t.K(0, 2),
                                    t.K(1, 2), t.image_size.width, t.image_size.height};
  const cv::Matx33d map_to_metres = t.metres_to_map.inv();
  std::vector<std::optional<eval::Polygon>> from_h[2], from_pose[2], from_nav[2];
  double worst = 0;
  for (const TruthImage& im : t.images) {
    if (im.visit > 2) continue;
    const auto& j = hom["images"][im.name];
    eval::FootprintPose pose;
    pose.x_m = im.position_m.x;
    pose.y_m = im.position_m.y;
    pose.altitude_m = im.altitude_m;
    pose.R_world_camera =
        eval::NadirCameraRotation(im.heading_deg * kDeg, j["pitch_deg"].get<double>() * kDeg,
                                  j["roll_deg"].get<double>() * kDeg);
    const auto fp = eval::GroundFootprint(pose, cam);
    ASSERT_TRUE(fp) << im.name;
    // The exact footprint: image corners back through H_map_to_image, map pixels to metres.
    const cv::Matx33d image_to_metres = map_to_metres * im.H_map_to_image.inv();
    eval::Polygon exact;
    for (const auto& c :
         {cv::Point2d(-0.5, -0.5), cv::Point2d(cam.width - 0.5, -0.5),
          cv::Point2d(cam.width - 0.5, cam.height - 0.5), cv::Point2d(-0.5, cam.height - 0.5)}) {
      const cv::Point2d m = ApplyHomography(image_to_metres, c);
      exact.push_back({m.x, m.y});
    }
    for (int k = 0; k < 4; ++k)
      worst = std::max(worst, std::hypot((*fp)[k].x_m - exact[k].x_m, (*fp)[k].y_m - exact[k].y_m));
    pose.x_m = im.nav_position_m.x;
    pose.y_m = im.nav_position_m.y;
    pose.altitude_m = j["nav_altitude_m"].get<double>();
    from_h[im.visit - 1].push_back(exact);
    from_pose[im.visit - 1].push_back(fp);
    from_nav[im.visit - 1].push_back(eval::GroundFootprint(pose, cam));
  }
  EXPECT_LT(worst, 1e-6) << "largest corner difference, metres";
  // Ground truth at 50 % overlap: from the truth poses identical to the homographies; from the
  // noisy navigation, agreement on the positive pairs as the share both call positive.
  const auto gh = eval::BuildFootprintGroundTruth(from_h[0], from_h[1], 0.5);
  const auto gp = eval::BuildFootprintGroundTruth(from_pose[0], from_pose[1], 0.5);
  const auto gn = eval::BuildFootprintGroundTruth(from_nav[0], from_nav[1], 0.5);
  std::set<std::pair<std::size_t, int>> truth_pairs, nav_pairs;
  for (std::size_t q = 0; q < gh.gt.num_queries(); ++q) {
    EXPECT_EQ(gp.gt.Positives(q), gh.gt.Positives(q)) << q;
    for (int d : gh.gt.Positives(q)) truth_pairs.insert({q, d});
    for (int d : gn.gt.Positives(q)) nav_pairs.insert({q, d});
  }
  ASSERT_GT(truth_pairs.size(), 5u);
  std::size_t both = 0;
  for (const auto& p : truth_pairs) both += nav_pairs.count(p);
  const double jaccard = static_cast<double>(both) / (truth_pairs.size() + nav_pairs.size() - both);
  std::cout << "footprint ground truth, truth vs navigation: " << truth_pairs.size() << " / "
            << nav_pairs.size() << " positive pairs, " << both << " in both, Jaccard " << jaccard
            << "\n";
  // The agreement with the noisy navigation is a measurement (docs/benchmark.md quotes this
  // line), not a pass/fail criterion: no threshold for it is derived from anything but this run.
  EXPECT_GT(nav_pairs.size(), 0u);
}

}  // namespace
}  // namespace underloc::simulate
