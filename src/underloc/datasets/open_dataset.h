#pragma once
// Opens any dataset UnderLoc reads by auto-detection:
//   a .csv file        → SQUIDLE+ export (has `path_best`) or generic `image,x,y` / `image,lat,lon`
//   a folder with rgb.csv / rgb.txt          → VSLAM-LAB (current / legacy)
//   a folder with cameras.txt + images.txt (also under sparse/0 or sparse) → COLMAP text model
//   a folder with positions.csv or images.csv → generic folder + CSV
//   a folder of `@east@north@` images        → VPR-methods-evaluation
// The image-name prefix filters split one model into query and database (Eiffel Tower: the 2015
// visit is the query set).
#include <cstdint>
#include <filesystem>
#include <string>

#include "underloc/datasets/sequence.h"

namespace underloc::datasets {

struct DatasetOptions {
  std::string format;          // force one: vslamlab, colmap, vpr-folder, positions-csv, squidle
  std::string include_prefix;  // keep only images whose name starts with this
  std::string exclude_prefix;  // drop images whose name starts with this
  std::string utm_zone;        // for lat/lon sources; empty = zone of the first valid row
  std::filesystem::path images_dir;  // images folder for CSV sources / COLMAP (default: beside)
  std::int64_t association_tolerance_ns = 10'000'000;  // VSLAM-LAB image ↔ ground truth
  bool require_positions = false;                      // throw when an image has no position
};

// Names the detected format (one of the strings above); throws underloc::Error listing what was
// looked for when nothing matches.
std::string DetectDatasetFormat(const std::filesystem::path& path);
Sequence OpenDataset(const std::filesystem::path& path, const DatasetOptions& options = {});

}  // namespace underloc::datasets
