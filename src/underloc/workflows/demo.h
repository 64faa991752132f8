#pragma once
// `underloc demo`: simulate a small two-visit site, index visit 1, query visit 2, evaluate against
// the simulator's exact truth (retrieval, registration, change) and write a report folder.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "underloc/io/image.h"
#include "underloc/retrieval/global_descriptor.h"
#include "underloc/retrieval/pca.h"

namespace underloc::workflows {

struct DemoOptions {
  std::filesystem::path out = "demo-out";
  uint64_t seed = 1;               // simulator seed
  std::string preset = "default";  // simulator preset: easy | default | hard | typhoon
  double size_m = 8.0;             // side of the simulated site, metres
  int images_per_visit = 40;       // images per visit
  double radius_m = 2.0;           // localisation radius of the ground truth
  int threads = 2;
  GlobalOptions global;  // the index's global descriptor (default VLAD)
  // The index's preprocessing (its navigation-normalised views: normalize, ...); the simulator's
  // nav.csv gives every image a heading and an altitude.
  PreprocessOptions preprocess;
  PcaWhiteningOptions pca;  // the index's PCA-whitening of the global descriptors (dim 0: off)
  // Lens distortion of the simulated camera, OpenCV's k1 k2 p1 p2 k3 (all 0: ideal pinhole). The
  // images are written distorted and undistorted by the pipeline with calibration.yaml.
  std::vector<double> lens_distortion;
  int change_pairs = 20;  // accepted pairs compared for change (segmentation is slowest)
  int pairs_to_draw = 3;  // registered pairs drawn as images
  bool quiet = false;
  void Check() const;
};

// Runs everything; returns the summary also written to OUT/summary.json and OUT/summary.md.
nlohmann::json RunDemo(const DemoOptions& options);

}  // namespace underloc::workflows
