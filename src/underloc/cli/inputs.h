#pragma once
// Collecting the images of a run from a plain folder or a VSLAM-LAB sequence.
#include <filesystem>
#include <string>
#include <vector>

#include "underloc/pipeline/index.h"

namespace underloc::cli {

// Exactly one of `images_dir` / `sequence_dir` is non-empty. For a sequence the keys are the paths
// relative to the sequence folder and, when its calibration.yaml has distortion, `preprocess`
// gets the calibration (images are undistorted).
std::vector<ImageItem> CollectImages(const std::string& images_dir, const std::string& sequence_dir,
                                     std::vector<std::filesystem::path>* skipped,
                                     PreprocessOptions* preprocess);

}  // namespace underloc::cli
