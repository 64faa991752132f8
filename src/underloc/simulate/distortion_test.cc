// Lens distortion of the simulator: the model against OpenCV's, the exact inverse, renders that
// undistort back to the ideal view, the zero default, calibration.yaml read back by the datasets
// reader, and option checks.
#include "underloc/simulate/distortion.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/vslamlab.h"
#include "underloc/simulate/render.h"
#include "underloc/simulate/simulator.h"
#include "underloc/simulate/truth.h"

namespace underloc::simulate {
namespace {
namespace fs = std::filesystem;

fs::path Scratch(const std::string& name) {
  const fs::path p = fs::path(UNDERLOC_TEST_TMP) / "simulate_distortion" / name;
  fs::remove_all(p);
  return p;
}

// A tiny survey: 2 m site, 8 mm map pixels, 160x120 images.
SimulatorOptions Tiny() {
  SimulatorOptions o = PresetOptions("default");
  o.site.size_m = 2;
  o.site.images_per_visit = 4;
  o.map.resolution_mm = 8;
  o.camera.width_px = 160;
  o.camera.height_px = 120;
  o.output.preview_max_px = 128;
  return o;
}

// Strong barrel distortion with tangential terms that is still monotonic over a 70 deg image: the
// corners see about 30 % beyond the ideal half-diagonal.
void SetBarrel(CameraOptions& c) {
  c.k1 = -0.25;
  c.k2 = 0.05;
  c.p1 = 0.002;
  c.p2 = -0.0015;
  c.k3 = 0.0;
}

std::string CheckMessage(const SimulatorOptions& o) {
  try {
    o.Check();
  } catch (const OptionError& e) {
    return e.what();
  }
  return "";
}

std::map<std::string, std::string> ReadTree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file())
      files[fs::relative(e.path(), root).generic_string()] = ReadFileToString(e.path());
  return files;
}

cv::Mat CameraMatrix(const PinholeCalibration& k) {
  return (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
}
cv::Mat Coefficients(const PinholeCalibration& k) {
  return (cv::Mat_<double>(1, 5) << k.k1, k.k2, k.p1, k.p2, k.k3);
}

// Pixels of the undistorted frame whose distorted location is at least one pixel inside the
// distorted image (OpenCV's own map, independent of the simulator's inverse).
cv::Mat ValidInterior(const cv::Mat& K, const cv::Mat& D, cv::Size size) {
  cv::Mat mx, my;
  cv::initUndistortRectifyMap(K, D, cv::noArray(), K, size, CV_32FC1, mx, my);
  cv::Mat valid = (mx >= 1) & (mx <= size.width - 2) & (my >= 1) & (my <= size.height - 2);
  return valid;
}

// Mean absolute difference over the channels of the pixels in `mask`.
double MeanAbsDiff(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  const cv::Scalar s = cv::mean(d, mask);
  return (s[0] + s[1] + s[2]) / 3;
}

TEST(Distortion, ModelIsOpenCvs) {
  const cv::Vec<double, 5> k(-0.21, 0.034, 0.0017, -0.0023, 0.011);
  const cv::Matx33d K(457.0, 0, 319.5, 0, 457.0, 239.5, 0, 0, 1);
  std::vector<cv::Point3d> rays;
  for (double y = -0.6; y <= 0.6; y += 0.15)
    for (double x = -0.8; x <= 0.8; x += 0.2) rays.emplace_back(x, y, 1.0);
  std::vector<cv::Point2d> projected;
  cv::projectPoints(rays, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, k, projected);
  for (size_t i = 0; i < rays.size(); ++i) {
    const cv::Point2d d = DistortNormalised(k, {rays[i].x, rays[i].y});
    EXPECT_NEAR(K(0, 0) * d.x + K(0, 2), projected[i].x, 1e-9);
    EXPECT_NEAR(K(1, 1) * d.y + K(1, 2), projected[i].y, 1e-9);
  }
}

TEST(Distortion, InverseIsExact) {
  const cv::Matx33d K(457.0, 0, 319.5, 0, 457.0, 239.5, 0, 0, 1);
  for (const cv::Vec<double, 5>& k :
       {cv::Vec<double, 5>(-0.25, 0.05, 0.002, -0.0015, 0),
        cv::Vec<double, 5>(0.3, 0.1, 0, 0, 0.05), cv::Vec<double, 5>(-0.1, 0, 0.02, 0.03, 0)}) {
    SCOPED_TRACE(cv::format("k = %g %g %g %g %g", k[0], k[1], k[2], k[3], k[4]));
    std::vector<cv::Point2d> pixels, opencv;
    for (double y = 0; y < 480; y += 37)
      for (double x = 0; x < 640; x += 41) pixels.emplace_back(x, y);
    pixels.emplace_back(0, 0);
    pixels.emplace_back(639, 479);
    // OpenCV's iterative inverse, run to convergence, as the reference.
    cv::undistortPoints(
        pixels, opencv, K, k, cv::noArray(), K,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 500, 1e-15));
    double worst_roundtrip = 0, worst_vs_opencv = 0;
    for (size_t i = 0; i < pixels.size(); ++i) {
      const cv::Point2d n((pixels[i].x - K(0, 2)) / K(0, 0), (pixels[i].y - K(1, 2)) / K(1, 1));
      const cv::Point2d u = UndistortNormalised(k, n);
      const cv::Point2d back = DistortNormalised(k, u);
      worst_roundtrip = std::max(worst_roundtrip, K(0, 0) * cv::norm(back - n));
      const cv::Point2d upx(K(0, 0) * u.x + K(0, 2), K(1, 1) * u.y + K(1, 2));
      worst_vs_opencv = std::max(worst_vs_opencv, cv::norm(upx - opencv[i]));
    }
    EXPECT_LT(worst_roundtrip, 1e-6);  // px
    EXPECT_LT(worst_vs_opencv, 1e-3);  // px
  }
}

// Every distorted pixel samples the ideal view exactly where OpenCV's model sends it: the remap
// projects back onto the pixel, and the sampler reproduces a linear ramp (pixel centres at integer
// coordinates, no half-pixel shift).
TEST(Distortion, RemapIsTheExactInverseOfTheModel) {
  CameraOptions co;
  co.width_px = 160;
  co.height_px = 120;
  SetBarrel(co);
  const CameraModel cam = MakeCamera(co);
  const DistortionRemap r = MakeDistortionRemap(cam, 2);
  EXPECT_GT(r.left, 2);  // barrel: the corners see beyond the ideal image
  EXPECT_GT(r.top, 2);
  EXPECT_EQ(r.view.K(0, 2), cam.K(0, 2) + r.left);
  EXPECT_EQ(r.view.K(1, 2), cam.K(1, 2) + r.top);
  EXPECT_FALSE(r.view.HasDistortion());
  std::vector<cv::Point3d> rays;
  std::vector<cv::Point2d> pixels;
  for (int y = 0; y < cam.height_px; ++y)
    for (int x = 0; x < cam.width_px; ++x) {
      const cv::Vec2d u = r.map.at<cv::Vec2d>(y, x) - cv::Vec2d(r.left, r.top);
      ASSERT_GE(u[0] + r.left, 1.0);
      ASSERT_LE(u[0] + r.left, r.view.width_px - 2.0);
      ASSERT_GE(u[1] + r.top, 1.0);
      ASSERT_LE(u[1] + r.top, r.view.height_px - 2.0);
      rays.emplace_back((u[0] - cam.K(0, 2)) / cam.K(0, 0), (u[1] - cam.K(1, 2)) / cam.K(1, 1), 1);
      pixels.emplace_back(x, y);
    }
  std::vector<cv::Point2d> projected;
  cv::projectPoints(rays, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cam.K, cam.distortion, projected);
  double worst = 0;
  for (size_t i = 0; i < pixels.size(); ++i)
    worst = std::max(worst, cv::norm(projected[i] - pixels[i]));
  EXPECT_LT(worst, 1e-6);  // px
  cv::Mat ramp(r.view.height_px, r.view.width_px, CV_32FC3);
  for (int y = 0; y < ramp.rows; ++y)
    for (int x = 0; x < ramp.cols; ++x) ramp.at<cv::Vec3f>(y, x) = {1.0f * x, 1.0f * y, 0.5f};
  const cv::Mat sampled = ApplyDistortion(ramp, r);
  ASSERT_EQ(sampled.size(), cv::Size(cam.width_px, cam.height_px));
  for (int y = 0; y < sampled.rows; ++y)
    for (int x = 0; x < sampled.cols; ++x) {
      const cv::Vec3f v = sampled.at<cv::Vec3f>(y, x);
      const cv::Vec2d m = r.map.at<cv::Vec2d>(y, x);
      ASSERT_NEAR(v[0], m[0], 1e-3) << x << "," << y;
      ASSERT_NEAR(v[1], m[1], 1e-3) << x << "," << y;
    }
}

// (a) A distorted survey, undistorted with cv::undistort and the calibration it wrote, is the
// ideal render of the same view (the map warped by the true homography) in the valid interior.
TEST(Distortion, UndistortedImagesMatchTheIdealRender) {
  const fs::path dir = Scratch("undistort");
  SimulatorOptions o = Tiny();
  SetBarrel(o.camera);
  o.optics.enabled = false;
  o.output.image_format = "png";
  o.output.write_full_maps = true;
  // Low altitude on a coarse map: the images are smooth at the pixel scale, so the two bilinear
  // resamplings (distortion, then cv::undistort) lose little and geometry errors dominate.
  o.survey.altitude_m = 0.5;
  o.survey.revisit_altitude_change_m = 0.05;
  o.survey.altitude_noise_m = 0.02;
  o.map.resolution_mm = 12;
  Simulate(o, dir);
  const auto calib = datasets::ReadCalibrationYaml(dir / "visit_1/calibration.yaml");
  ASSERT_TRUE(calib && calib->HasDistortion());
  const cv::Mat K = CameraMatrix(*calib), D = Coefficients(*calib);
  const cv::Size size(160, 120);
  const cv::Mat valid = ValidInterior(K, D, size);
  const double valid_fraction = cv::countNonZero(valid) / static_cast<double>(size.area());
  EXPECT_GT(valid_fraction, 0.6);
  const SurveyTruth t = LoadSurveyTruth(dir);
  double worst = 0;
  for (int v = 1; v <= 2; ++v) {
    const cv::Mat map =
        cv::imread((dir / ("truth/visit_" + std::to_string(v) + "/map.png")).string());
    ASSERT_FALSE(map.empty());
    for (const TruthImage* im : t.VisitImages(v)) {
      SCOPED_TRACE(im->name);
      const cv::Mat distorted = cv::imread(im->path.string());
      ASSERT_EQ(distorted.size(), size);
      // The ideal view has content everywhere, so must the distorted image (no black border).
      cv::Mat grey;
      cv::cvtColor(distorted, grey, cv::COLOR_BGR2GRAY);
      EXPECT_EQ(cv::countNonZero(grey == 0), 0);
      cv::Mat undistorted;
      cv::undistort(distorted, undistorted, K, D, K);
      const cv::Mat ideal = WarpMap(map, im->H_map_to_image, size, o.camera.supersample);
      const double mae = MeanAbsDiff(undistorted, ideal, valid);
      std::printf("%s: MAE undistorted vs ideal %.3f, distorted vs ideal %.3f (grey levels)\n",
                  im->name.c_str(), mae, MeanAbsDiff(distorted, ideal, valid));
      EXPECT_LT(mae, 2.5);
      // The distortion is real: without undistortion the images disagree a lot.
      EXPECT_GT(MeanAbsDiff(distorted, ideal, valid), 4 * mae);
      worst = std::max(worst, mae);
    }
  }
  std::printf("worst MAE %.3f grey levels over %.0f %% of the image\n", worst,
              100 * valid_fraction);
}

// The same with water, light and motion blur on (noise off), at the RenderImage level on a
// synthetic map: exposure, vignetting and blur are those of the ideal view.
TEST(Distortion, OpticsAreThoseOfTheIdealView) {
  MapGeometry g;
  g.metres_per_px = 0.006;
  g.x0_m = -3;
  g.y0_m = 3;
  g.width_px = g.height_px = 1000;
  cv::Mat noise(g.height_px, g.width_px, CV_8UC3);
  cv::RNG(7).fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat map;
  cv::GaussianBlur(noise, map, cv::Size(), 4.0);
  cv::normalize(map, map, 0, 255, cv::NORM_MINMAX);
  SimulatorOptions o = Tiny();
  o.optics.read_noise = 0;
  o.optics.shot_noise = 0;
  o.optics.motion_blur_px = 3;
  CameraModel ideal = MakeCamera(o.camera);
  SetBarrel(o.camera);
  const CameraModel distorted = MakeCamera(o.camera);
  ASSERT_TRUE(distorted.HasDistortion());
  ASSERT_FALSE(ideal.HasDistortion());
  CameraPose pose;
  pose.centre_m = {0.1, -0.2, 1.6};
  pose.R_world_camera = CameraRotation(35, 3, -2);
  std::mt19937_64 rng(3);
  const VisitOptics vo = SampleVisitOptics(o.optics, rng);
  const cv::Mat a = RenderImage(map, g, ideal, pose, vo, o.optics, 2, 11, 0.0);
  const cv::Mat b = RenderImage(map, g, distorted, pose, vo, o.optics, 2, 11, 0.0);
  const cv::Mat K(distorted.K), D(distorted.distortion);
  cv::Mat undistorted;
  cv::undistort(b, undistorted, K, D, K);
  const cv::Mat valid = ValidInterior(K, D.t(), a.size());
  const double mae = MeanAbsDiff(undistorted, a, valid);
  std::printf("optics on: MAE undistorted vs ideal %.3f, distorted vs ideal %.3f\n", mae,
              MeanAbsDiff(b, a, valid));
  EXPECT_LT(mae, 2.0);
  EXPECT_GT(MeanAbsDiff(b, a, valid), 4 * mae);
  // The same centre brightness: exposure comes from the same principal point.
  const cv::Rect centre(70, 50, 20, 20);
  EXPECT_NEAR(cv::mean(undistorted(centre))[1], cv::mean(a(centre))[1], 1.0);
}

// (b) Coefficients set to 0 (as a config would) write exactly the default survey.
TEST(Distortion, ZeroCoefficientsWriteTheDefaultBytes) {
  const fs::path a = Scratch("zero_default"), b = Scratch("zero_explicit"), c = Scratch("tiny_k1");
  SimulatorOptions o = Tiny();
  Simulate(o, a);
  ApplyYaml(o, "camera: {k1: 0, k2: 0.0, p1: 0, p2: 0, k3: 0e0}", "inline");
  Simulate(o, b);
  const auto ta = ReadTree(a), tb = ReadTree(b);
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [name, bytes] : ta) {
    ASSERT_TRUE(tb.count(name)) << name;
    EXPECT_TRUE(bytes == tb.at(name)) << name << " differs";
  }
  EXPECT_NE(ta.at("visit_1/calibration.yaml").find("distortion_coefficients: [0.0, 0.0, 0.0, 0.0]"),
            std::string::npos);
  // A small coefficient does change the images (the comparison above can see it).
  o.camera.k1 = 0.01;
  Simulate(o, c);
  EXPECT_NE(ReadFileToString(a / "visit_1/rgb_0/000000.jpg"),
            ReadFileToString(c / "visit_1/rgb_0/000000.jpg"));
  EXPECT_EQ(ReadFileToString(a / "truth/homographies.json"),
            ReadFileToString(c / "truth/homographies.json"));  // truth is in undistorted pixels
}

// The distorted survey is as deterministic as the pinhole one, whatever the thread count.
TEST(Distortion, SameBytesWhateverTheThreadCount) {
  SimulatorOptions o = Tiny();
  SetBarrel(o.camera);
  const fs::path a = Scratch("threads_1"), b = Scratch("threads_n");
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  Simulate(o, a);
  omp_set_num_threads(std::max(2, threads));
  Simulate(o, b);
  omp_set_num_threads(threads);
  const auto ta = ReadTree(a), tb = ReadTree(b);
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [name, bytes] : ta) {
    ASSERT_TRUE(tb.count(name)) << name;
    EXPECT_TRUE(bytes == tb.at(name)) << name << " differs";
  }
}

// (c) calibration.yaml reads back through the datasets reader with the exact coefficients.
TEST(Distortion, CalibrationRoundTripsThroughTheDatasetsReader) {
  const fs::path dir = Scratch("calibration");
  SimulatorOptions o = Tiny();
  o.site.visits = 2;
  o.camera.k1 = -0.123456789012345;
  o.camera.k2 = 0.0314159265358979;
  o.camera.p1 = 1.5e-3;
  o.camera.p2 = -7.25e-4;
  o.camera.k3 = -0.01;
  Simulate(o, dir);
  const SurveyTruth t = LoadSurveyTruth(dir);
  for (int v = 1; v <= 2; ++v) {
    SCOPED_TRACE(v);
    const datasets::Sequence s = datasets::ReadVslamLab(dir / ("visit_" + std::to_string(v)));
    EXPECT_EQ(s.images.size(), 4u);
    EXPECT_EQ(s.NumWithPosition(), 4u);
    ASSERT_TRUE(s.calibration);
    const PinholeCalibration& k = *s.calibration;
    EXPECT_TRUE(k.HasDistortion());
    EXPECT_EQ(k.k1, o.camera.k1);
    EXPECT_EQ(k.k2, o.camera.k2);
    EXPECT_EQ(k.p1, o.camera.p1);
    EXPECT_EQ(k.p2, o.camera.p2);
    EXPECT_EQ(k.k3, o.camera.k3);
    EXPECT_NEAR(k.fx, t.K(0, 0), 1e-6 * t.K(0, 0));  // written with 9 significant digits
    EXPECT_NEAR(k.fy, t.K(1, 1), 1e-6 * t.K(1, 1));
    EXPECT_NEAR(k.cx, t.K(0, 2), 1e-6 * t.K(0, 2));
    EXPECT_NEAR(k.cy, t.K(1, 2), 1e-6 * t.K(1, 2));
    EXPECT_EQ(k.width, 160);
    EXPECT_EQ(k.height, 120);
    EXPECT_GT(k.fps, 0);
  }
  const auto& cam = t.manifest["camera"]["distortion_k1_k2_p1_p2_k3"];
  ASSERT_EQ(cam.size(), 5u);
  EXPECT_EQ(cam[0].get<double>(), o.camera.k1);
  EXPECT_EQ(cam[4].get<double>(), o.camera.k3);
  const cv::Vec<double, 5> written(o.camera.k1, o.camera.k2, o.camera.p1, o.camera.p2, o.camera.k3);
  EXPECT_EQ(t.distortion, written);
  // The default camera reads back as undistorted.
  const fs::path ideal = Scratch("calibration_ideal");
  Simulate(Tiny(), ideal);
  const auto k0 = datasets::ReadCalibrationYaml(ideal / "visit_1/calibration.yaml");
  ASSERT_TRUE(k0);
  EXPECT_FALSE(k0->HasDistortion());
  const cv::Vec<double, 5> none = cv::Vec<double, 5>::all(0.0);
  EXPECT_EQ(LoadSurveyTruth(ideal).distortion, none);
}

// (d) Out-of-range or folding coefficients fail in Check() naming the field.
TEST(Distortion, InvalidCoefficientsNameTheField) {
  struct Case {
    const char* yaml;
    std::vector<std::string> fragments;
  };
  for (const Case& c : std::vector<Case>{
           {"camera: {k1: 1.5}", {"'camera.k1' = 1.5", "[-1, 1]"}},
           {"camera: {k2: -2}", {"'camera.k2' = -2", "[-1, 1]"}},
           {"camera: {k3: 1.01}", {"'camera.k3' = 1.01", "[-1, 1]"}},
           {"camera: {p1: 0.2}", {"'camera.p1' = 0.2", "[-0.1, 0.1]"}},
           {"camera: {p2: -0.11}", {"'camera.p2' = -0.11", "[-0.1, 0.1]"}},
           // Barrel distortion that turns back before the corners of a 70 deg image.
           {"camera: {k1: -0.5}", {"'camera.k1' = -0.5", "folds back", "not monotonic"}},
           {"camera: {k1: 0.2, k2: -0.9}", {"'camera.k2' = -0.9", "folds back"}},
       }) {
    SCOPED_TRACE(c.yaml);
    SimulatorOptions o = Tiny();
    ApplyYaml(o, c.yaml, "inline");
    const std::string msg = CheckMessage(o);
    for (const auto& f : c.fragments) EXPECT_NE(msg.find(f), std::string::npos) << msg;
  }
  // The same coefficients are fine on a narrower lens, and strong but monotonic ones pass.
  SimulatorOptions narrow = Tiny();
  narrow.camera.k1 = -0.5;
  narrow.camera.hfov_deg = 40;
  EXPECT_EQ(CheckMessage(narrow), "");
  SimulatorOptions barrel = Tiny();
  SetBarrel(barrel.camera);
  EXPECT_EQ(CheckMessage(barrel), "");
  SimulatorOptions pincushion = Tiny();
  pincushion.camera.k1 = 0.3;
  pincushion.camera.k3 = 0.1;
  EXPECT_EQ(CheckMessage(pincushion), "");
  // Simulate refuses before writing anything.
  const fs::path dir = Scratch("invalid");
  SimulatorOptions bad = Tiny();
  bad.camera.k1 = -0.5;
  EXPECT_THROW(Simulate(bad, dir), OptionError);
  EXPECT_FALSE(fs::exists(dir));
}

}  // namespace
}  // namespace underloc::simulate
