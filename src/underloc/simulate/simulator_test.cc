#include "underloc/simulate/simulator.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/simulate/seafloor.h"
#include "underloc/simulate/truth.h"

namespace underloc::simulate {
namespace {
namespace fs = std::filesystem;

fs::path Scratch(const std::string& name) {
  const fs::path p = fs::path(UNDERLOC_TEST_TMP) / "simulate" / name;
  fs::remove_all(p);
  return p;
}

// A tiny survey: 2 m site, 8 mm map pixels, 160x120 images.
SimulatorOptions Tiny(const std::string& preset = "default") {
  SimulatorOptions o = PresetOptions(preset);
  o.site.size_m = 2;
  o.site.images_per_visit = 4;
  o.map.resolution_mm = 8;
  o.camera.width_px = 160;
  o.camera.height_px = 120;
  o.output.preview_max_px = 128;
  return o;
}

std::map<std::string, std::string> ReadTree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file())
      files[fs::relative(e.path(), root).generic_string()] = ReadFileToString(e.path());
  return files;
}

TEST(Simulate, SameSeedSameBytesWhateverTheThreadCount) {
  const SimulatorOptions o = Tiny();
  const fs::path a = Scratch("det_a"), b = Scratch("det_b");
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  Simulate(o, a);
  omp_set_num_threads(std::max(2, threads));
  Simulate(o, b);
  omp_set_num_threads(threads);
  const auto ta = ReadTree(a), tb = ReadTree(b);
  ASSERT_EQ(ta.size(), tb.size());
  EXPECT_GT(ta.size(), 15u);
  for (const auto& [name, bytes] : ta) {
    ASSERT_TRUE(tb.count(name)) << name;
    EXPECT_TRUE(bytes == tb.at(name)) << name << " differs";
  }
}

TEST(Simulate, DifferentSeedDifferentData) {
  SimulatorOptions o = Tiny();
  const fs::path a = Scratch("seed_a"), b = Scratch("seed_b");
  Simulate(o, a);
  o.seed = 2;
  Simulate(o, b);
  EXPECT_NE(ReadFileToString(a / "visit_1/rgb_0/000000.jpg"),
            ReadFileToString(b / "visit_1/rgb_0/000000.jpg"));
  EXPECT_NE(ReadFileToString(a / "truth/visit_1/labels.png"),
            ReadFileToString(b / "truth/visit_1/labels.png"));
  EXPECT_NE(ReadFileToString(a / "visit_2/groundtruth.csv"),
            ReadFileToString(b / "visit_2/groundtruth.csv"));
}

TEST(Simulate, TruthIsSelfConsistent) {
  const fs::path dir = Scratch("consistency");
  SimulatorOptions o = Tiny();
  o.site.visits = 3;
  Simulate(o, dir);
  const SurveyTruth t = LoadSurveyTruth(dir);
  ASSERT_EQ(t.visits.size(), 3u);
  ASSERT_EQ(t.images.size(), 12u);
  EXPECT_EQ(t.image_size, cv::Size(160, 120));
  for (const TruthImage& a : t.images) {
    // The map point under image a's centre, projected into every other image with its own H, must
    // land where TrueHomography(a, b) sends a's centre.
    const cv::Point2d ca(79.5, 59.5);
    const cv::Point2d m = ApplyHomography(a.H_map_to_image.inv(), ca);
    // The centre ray hits the seafloor close to below the camera (small tilt).
    const cv::Point2d world = ApplyHomography(t.metres_to_map.inv(), m);
    EXPECT_LT(cv::norm(world - a.position_m), 0.25 * a.altitude_m) << a.name;
    for (const TruthImage& b : t.images) {
      const cv::Point2d direct = ApplyHomography(b.H_map_to_image, m);
      const cv::Point2d composed = ApplyHomography(TrueHomography(t, a.name, b.name), ca);
      EXPECT_NEAR(direct.x, composed.x, 1e-6 * (1 + std::abs(direct.x)));
      EXPECT_NEAR(direct.y, composed.y, 1e-6 * (1 + std::abs(direct.y)));
    }
    const cv::Matx33d I = TrueHomography(t, a.name, a.name);
    EXPECT_LT(cv::norm(I - cv::Matx33d::eye()), 1e-9);
  }
  // H from the metres transform and the pose agree with groundtruth.csv's camera centre: the
  // camera centre projects to the principal point only for a nadir camera, so check altitude via
  // the depth coordinate instead: w of the point below the camera ~ altitude.
  for (const TruthImage& a : t.images) {
    const cv::Point2d below = ApplyHomography(t.metres_to_map, a.position_m);
    const cv::Vec3d w = a.H_map_to_image * cv::Vec3d(below.x, below.y, 1);
    EXPECT_NEAR(w[2], a.altitude_m, 0.05 * a.altitude_m) << a.name;
  }
  // Lookup by path works, unknown names throw.
  EXPECT_EQ(&t.Image((dir / "visit_2/rgb_0/000001.jpg").string()),
            &t.Image("visit_2/rgb_0/000001.jpg"));
  EXPECT_THROW(t.Image("visit_9/rgb_0/000000.jpg"), Error);
}

// Noise-free, optics off, no supersampling: each image is the full-resolution map sampled at
// H^-1(pixel). Checked against an independent double-precision bilinear sampler.
TEST(Simulate, ImageIsTheMapWarpedByTrueHomography) {
  const fs::path dir = Scratch("warp");
  SimulatorOptions o = Tiny();
  o.optics.enabled = false;
  o.camera.supersample = 1;
  o.output.image_format = "png";
  o.output.write_full_maps = true;
  o.survey.attitude_jitter_deg = 5;  // visible perspective
  Simulate(o, dir);
  const SurveyTruth t = LoadSurveyTruth(dir);
  for (int v = 1; v <= 2; ++v) {
    const cv::Mat map =
        cv::imread((dir / ("truth/visit_" + std::to_string(v) + "/map.png")).string());
    ASSERT_FALSE(map.empty());
    for (const TruthImage* im : t.VisitImages(v)) {
      const cv::Mat img = cv::imread(im->path.string());
      ASSERT_EQ(img.size(), cv::Size(160, 120));
      const cv::Matx33d Hinv = im->H_map_to_image.inv();
      double sum = 0;
      int count = 0, large = 0;
      for (int y = 0; y < img.rows; y += 3) {
        for (int x = 0; x < img.cols; x += 3) {
          const cv::Point2d m =
              ApplyHomography(Hinv, {static_cast<double>(x), static_cast<double>(y)});
          const int u0 = static_cast<int>(std::floor(m.x)), v0 = static_cast<int>(std::floor(m.y));
          ASSERT_TRUE(u0 >= 0 && v0 >= 0 && u0 + 1 < map.cols && v0 + 1 < map.rows);
          const double ax = m.x - u0, ay = m.y - v0;
          for (int c = 0; c < 3; ++c) {
            const double s =
                (map.at<cv::Vec3b>(v0, u0)[c] * (1 - ax) + map.at<cv::Vec3b>(v0, u0 + 1)[c] * ax) *
                    (1 - ay) +
                (map.at<cv::Vec3b>(v0 + 1, u0)[c] * (1 - ax) +
                 map.at<cv::Vec3b>(v0 + 1, u0 + 1)[c] * ax) *
                    ay;
            const double d = std::abs(s - img.at<cv::Vec3b>(y, x)[c]);
            sum += d;
            ++count;
            if (d > 3) ++large;  // OpenCV interpolates with 1/32-pixel fixed-point weights
          }
        }
      }
      EXPECT_LT(sum / count, 0.6) << im->name;
      EXPECT_LT(large, count / 200) << im->name;
    }
  }
}

TEST(Simulate, ChangeMasksAndLabels) {
  const fs::path dir = Scratch("change");
  SimulatorOptions o = Tiny("typhoon");
  o.site.size_m = 3;
  Simulate(o, dir);
  const SurveyTruth t = LoadSurveyTruth(dir);
  const cv::Mat m1 = cv::imread(t.visits[0].change_mask.string(), cv::IMREAD_UNCHANGED);
  const cv::Mat m2 = cv::imread(t.visits[1].change_mask.string(), cv::IMREAD_UNCHANGED);
  const cv::Mat l1 = cv::imread(t.visits[0].labels.string(), cv::IMREAD_UNCHANGED);
  const cv::Mat l2 = cv::imread(t.visits[1].labels.string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(m1.type(), CV_8U);
  ASSERT_EQ(m1.size(), t.map_size);
  EXPECT_EQ(cv::countNonZero(m1), 0);
  EXPECT_GT(cv::countNonZero(m2), 0);
  double lmax;
  cv::minMaxLoc(l2, nullptr, &lmax);
  EXPECT_LE(lmax, kRubble);
  // The mask is exactly where the class changed, or an object changed identity; class changes
  // are always inside it.
  cv::Mat diff;
  cv::compare(l1, l2, diff, cv::CMP_NE);
  cv::Mat outside = diff & ~m2;
  EXPECT_EQ(cv::countNonZero(outside), 0);
  // Typhoon leaves rubble and bleached colonies.
  EXPECT_GT(cv::countNonZero(l2 == kRubble) + cv::countNonZero(l2 == kBleached), 0);
  // The mask seen in an image of visit 2 is binary and image-sized.
  const cv::Mat mi = TrueChangeMaskInImage(t, t.VisitImages(2)[0]->name, 2);
  EXPECT_EQ(mi.size(), cv::Size(160, 120));
  EXPECT_EQ(cv::countNonZero((mi != 0) & (mi != 255)), 0);
  const cv::Mat li = TrueLabelsInImage(t, t.VisitImages(1)[0]->name, 1);
  EXPECT_EQ(li.size(), cv::Size(160, 120));
  EXPECT_THROW(TrueChangeMaskInImage(t, t.images[0].name, 3), Error);
  const auto& manifest = t.manifest;
  EXPECT_EQ(manifest["visits"][1]["changes_since_previous_visit"]["removed"].get<int>() > 0 ||
                manifest["visits"][1]["changes_since_previous_visit"]["bleached"].get<int>() > 0,
            true);
}

TEST(Simulate, RefusesForeignNonEmptyFolderAndReplacesItsOwnOutput) {
  const fs::path dir = Scratch("foreign");
  fs::create_directories(dir);
  WriteFileAtomic(dir / "notes.txt", "mine");
  EXPECT_THROW(Simulate(Tiny(), dir), Error);
  EXPECT_TRUE(fs::exists(dir / "notes.txt"));

  const fs::path ours = Scratch("rerun");
  SimulatorOptions o = Tiny();
  o.site.images_per_visit = 6;
  Simulate(o, ours);
  o.site.images_per_visit = 3;
  Simulate(o, ours);
  EXPECT_FALSE(fs::exists(ours / "visit_1/rgb_0/000005.jpg"));  // stale images were removed
  EXPECT_EQ(LoadSurveyTruth(ours).images.size(), 6u);
}

TEST(Simulate, InvalidOptionsThrowBeforeWriting) {
  const fs::path dir = Scratch("invalid");
  SimulatorOptions o = Tiny();
  o.camera.hfov_deg = 200;
  try {
    Simulate(o, dir);
    FAIL() << "no throw";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("camera.hfov_deg"), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(dir));
}

TEST(Simulate, PatternsAndOverlapModesRun) {
  for (const char* yaml :
       {"survey: {pattern: spiral}", "survey: {pattern: transect, transect_lines: 2}",
        "survey: {overlap: crossing}", "survey: {overlap: partial}",
        "optics: {caustics_strength: 1.0, motion_blur_px: 4}"}) {
    SCOPED_TRACE(yaml);
    SimulatorOptions o = Tiny();
    ApplyYaml(o, yaml, "inline");
    const fs::path dir = Scratch("patterns");
    EXPECT_NO_THROW(Simulate(o, dir));
    EXPECT_EQ(LoadSurveyTruth(dir).images.size(), 8u);
  }
}

TEST(Simulate, RealPhotoTextures) {
  const fs::path euvp = fs::path(UNDERLOC_SHARED_DATA) / "euvp";
  if (!fs::is_directory(euvp)) GTEST_SKIP() << "shared data not found: " << euvp;
  SimulatorOptions o = Tiny();
  o.seafloor.texture_dir = euvp.string();
  o.seafloor.texture_fraction = 1.0;
  const fs::path dir = Scratch("photos");
  Simulate(o, dir);
  const SurveyTruth t = LoadSurveyTruth(dir);
  EXPECT_GT(t.manifest["texture_photos"].size(), 10u);
}

}  // namespace
}  // namespace underloc::simulate
