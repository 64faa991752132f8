#pragma once
// VSLAM-LAB sequences (reference.md §4), both layouts:
//  - current: rgb_0/, rgb.csv `ts_rgb_0 (ns),path_rgb_0[,...]`, groundtruth.csv
//    `ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw` (optional `depth (m)`, `altitude (m)`),
//    calibration.yaml YAML 1.2 with a `cameras:` list; optional nav.csv `ts (ns)` with any of
//    `heading (rad)`, `altitude (m)` (the vehicle's navigation, e.g. the simulator's noisy one:
//    SequenceImage::navigation, apart from the ground truth);
//  - legacy: rgb/, rgb.txt `<timestamp_s> rgb/<file>`, groundtruth.txt TUM `ts tx ty tz qx qy qz
//  qw`
//    or groundtruth.csv `ts,tx,ty,tz,qx,qy,qz,qw` (seconds), OpenCV-style calibration.yaml
//    (`%YAML:1.0`, `Camera.fx` … keys).
// Images are associated with ground truth by timestamp: the nearest within the tolerance; images
// without one keep no position and are counted in Sequence::warnings.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "underloc/datasets/sequence.h"

namespace underloc::datasets {

struct VslamLabOptions {
  // Largest |t_image − t_truth| accepted when associating (ns). 0 = exact match only.
  std::int64_t association_tolerance_ns = 10'000'000;  // 10 ms
  bool require_images_exist = true;                    // throw when a listed image file is missing
  void Check() const;
};

// True when `dir` looks like a VSLAM-LAB sequence (rgb.csv or rgb.txt present).
bool IsVslamLabSequence(const std::filesystem::path& dir);
// Reads either layout. Throws underloc::Error naming the file and row on malformed input.
Sequence ReadVslamLab(const std::filesystem::path& dir, const VslamLabOptions& options = {});

// Reads calibration.yaml in either style (the OpenCV `%YAML:1.0` header is handled); nullopt when
// the file does not exist. Throws naming the file and key on a malformed file.
std::optional<PinholeCalibration> ReadCalibrationYaml(const std::filesystem::path& path);

}  // namespace underloc::datasets
