#include "underloc/cli/flags.h"

#include <yaml-cpp/yaml.h>

#include <fstream>
#include <regex>
#include <sstream>

#include "underloc/core/error.h"

namespace underloc::cli {

void AddPreprocessFlags(CLI::App& app, PreprocessOptions& o) {
  app.add_option("--max-long-side", o.max_long_side, "Working image long side, pixels")
      ->default_val(o.max_long_side);
  app.add_option("--max-short-side", o.max_short_side, "Working image short side, pixels")
      ->default_val(o.max_short_side);
  app.add_flag("--clahe,!--no-clahe", o.clahe,
               "Contrast-limited histogram equalisation (underwater)");
}

void AddFeatureFlags(CLI::App& app, FeatureOptions& o) {
  app.add_option("--features", o.type, "Local features: rootsift | sift | orb | akaze")
      ->default_val(o.type);
  app.add_option("--max-keypoints", o.max_keypoints, "Strongest keypoints kept per image")
      ->default_val(o.max_keypoints);
  app.add_option("--models", o.model_dir,
                 "Folder with ONNX model files for learned features (see `underloc models`)");
}

void AddMatcherFlags(CLI::App& app, MatcherOptions& o) {
  app.add_option("--matcher", o.type, "Matcher: mnn (mutual nearest neighbour + ratio test)")
      ->default_val(o.type);
  app.add_option("--ratio", o.ratio, "Lowe ratio threshold (1 disables)")->default_val(o.ratio);
  app.add_option("--match-backend", o.backend, "Float descriptors: gemm (exact) | flann")
      ->default_val(o.backend);
  app.add_option("--matcher-models", o.model_dir,
                 "Folder with ONNX model files for learned matchers (default: --models)");
}

void AddRegistrationFlags(CLI::App& app, RegistrationOptions& o) {
  app.add_option("--homography", o.homography.method,
                 "Robust estimator: magsac (MAGSAC++) | ransac")
      ->default_val(o.homography.method);
  app.add_option("--ransac-threshold", o.homography.threshold_px,
                 "Inlier threshold, working-image pixels")
      ->default_val(o.homography.threshold_px);
  app.add_option("--magsac-restarts", o.homography.restarts,
                 "Seeded MAGSAC++ runs; the tightest model (truncated error at threshold/3) wins")
      ->default_val(o.homography.restarts);
  app.add_option("--min-inliers", o.homography.min_inliers, "Fewer inliers -> rejected")
      ->default_val(o.homography.min_inliers);
  app.add_option("--chi", o.max_reprojection_error_px,
                 "Reject pairs whose bidirectional reprojection error exceeds this (working px)")
      ->default_val(o.max_reprojection_error_px);
  app.add_option("--reprojection-over", o.reprojection_over,
                 "Reprojection error over: inliers | matches")
      ->default_val(o.reprojection_over);
}

void AddVladFlags(CLI::App& app, VladOptions& o) {
  app.add_option("--vlad-clusters", o.num_clusters,
                 "VLAD vocabulary size (k-means on the database)")
      ->default_val(o.num_clusters);
  app.add_option("--seed", o.seed, "Seed of the vocabulary's k-means")->default_val(o.seed);
}

PinholeCalibration ReadCalibrationYaml(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error("cannot read calibration file: " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  // OpenCV-style files start with "%YAML:1.0", which YAML 1.2 parsers reject; drop that line.
  std::string text = std::regex_replace(ss.str(), std::regex("^%YAML:1\\.0[^\n]*\n"), "");
  text = std::regex_replace(text, std::regex("!!opencv-matrix"), "");
  PinholeCalibration c;
  try {
    const YAML::Node y = YAML::Load(text);
    if (y["cameras"]) {
      const YAML::Node cam = y["cameras"][0];
      c.fx = cam["focal_length"][0].as<double>();
      c.fy = cam["focal_length"][1].as<double>();
      c.cx = cam["principal_point"][0].as<double>();
      c.cy = cam["principal_point"][1].as<double>();
      if (cam["distortion_coefficients"]) {
        const auto d = cam["distortion_coefficients"];
        double* k[5] = {&c.k1, &c.k2, &c.p1, &c.p2, &c.k3};
        for (std::size_t i = 0; i < d.size() && i < 5; ++i) *k[i] = d[i].as<double>();
      }
      if (cam["image_dimension"]) {
        c.width = cam["image_dimension"][0].as<int>();
        c.height = cam["image_dimension"][1].as<int>();
      }
    } else if (y["Camera.fx"]) {
      c.fx = y["Camera.fx"].as<double>();
      c.fy = y["Camera.fy"].as<double>();
      c.cx = y["Camera.cx"].as<double>();
      c.cy = y["Camera.cy"].as<double>();
      for (auto [key, dst] : {std::pair{"Camera.k1", &c.k1},
                              {"Camera.k2", &c.k2},
                              {"Camera.p1", &c.p1},
                              {"Camera.p2", &c.p2},
                              {"Camera.k3", &c.k3}})
        if (y[key]) *dst = y[key].as<double>();
      if (y["Camera.w"]) c.width = y["Camera.w"].as<int>();
      if (y["Camera.h"]) c.height = y["Camera.h"].as<int>();
    } else {
      throw Error("calibration " + path + " has neither a `cameras:` list nor Camera.fx keys");
    }
  } catch (const YAML::Exception& e) {
    throw Error("invalid calibration YAML " + path + ": " + e.what());
  }
  if (!(c.fx > 0 && c.fy > 0)) throw Error("calibration " + path + ": focal length must be > 0");
  return c;
}

}  // namespace underloc::cli
