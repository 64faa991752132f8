#pragma once
// COLMAP text models (cameras.txt, images.txt; points3D.txt is not needed), e.g. the Eiffel Tower
// dataset (one global model over the 2015/2016/2018/2020 visits). Camera centre C = −Rᵀt with R
// from the world-to-camera quaternion (qw, qx, qy, qz) and t = (tx, ty, tz) of images.txt;
// Position = C in model units (metres for a metric model). Query/DB split by image-name prefix
// (DatasetOptions::include_prefix / exclude_prefix in open_dataset.h, or SplitByPrefix below).
#include <filesystem>
#include <string>
#include <utility>

#include "underloc/datasets/sequence.h"

namespace underloc::datasets {

struct ColmapOptions {
  // Folder the NAME column of images.txt is relative to. Empty: the first of <model dir>,
  // its parent and grandparent (for <root>/sparse/0) under which the first image exists.
  std::filesystem::path images_dir;
  bool require_images_exist = false;  // models often list images that are not shipped
};

// Folder holding cameras.txt and images.txt: `dir` itself, dir/sparse/0 or dir/sparse; empty
// path when none.
std::filesystem::path FindColmapModel(const std::filesystem::path& dir);
// Reads the model. Images are sorted by name. The calibration of the camera the first image uses
// is returned when it is a pinhole-like model (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL,
// OPENCV). Throws naming the file and line on malformed input.
Sequence ReadColmapText(const std::filesystem::path& dir, const ColmapOptions& options = {});

// Images whose name starts with prefix (first), and the rest (second).
std::pair<Sequence, Sequence> SplitByPrefix(const Sequence& seq, const std::string& prefix);

}  // namespace underloc::datasets
