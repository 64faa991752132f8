#include "underloc/datasets/open_dataset.h"

#include <algorithm>

#include "underloc/core/error.h"
#include "underloc/datasets/colmap.h"
#include "underloc/datasets/csv.h"
#include "underloc/datasets/folders.h"
#include "underloc/datasets/squidle.h"
#include "underloc/datasets/vslamlab.h"

namespace underloc::datasets {
namespace fs = std::filesystem;

std::string DetectDatasetFormat(const fs::path& path) {
  if (fs::is_regular_file(path)) {
    if (path.extension() != ".csv") throw Error(path.string() + ": not a .csv file or a folder");
    const CsvTable t = ReadCsv(path);
    if (t.Column("path_best") >= 0) return "squidle";
    if (t.Column("image") >= 0) return "positions-csv";
    throw Error(path.string() + ":1: CSV header has neither 'path_best' (SQUIDLE+) nor 'image' " +
                "(generic image,x,y / image,lat,lon)");
  }
  if (!fs::is_directory(path)) throw Error("dataset not found: " + path.string());
  if (IsVslamLabSequence(path)) return "vslamlab";
  if (!FindColmapModel(path).empty()) return "colmap";
  if (fs::is_regular_file(path / "positions.csv") || fs::is_regular_file(path / "images.csv")) {
    return "positions-csv";
  }
  if (IsVprFolder(path)) return "vpr-folder";
  throw Error(path.string() +
              ": unknown dataset layout (looked for rgb.csv/rgb.txt, cameras.txt+images.txt, "
              "positions.csv/images.csv, '@east@north@' image names)");
}

Sequence OpenDataset(const fs::path& path, const DatasetOptions& options) {
  const std::string format = options.format.empty() ? DetectDatasetFormat(path) : options.format;
  Sequence seq;
  if (format == "vslamlab" || format == "vslamlab-legacy") {
    VslamLabOptions o;
    o.association_tolerance_ns = options.association_tolerance_ns;
    seq = ReadVslamLab(path, o);
  } else if (format == "colmap") {
    ColmapOptions o;
    o.images_dir = options.images_dir;
    seq = ReadColmapText(path, o);
  } else if (format == "vpr-folder") {
    seq = ReadVprFolder(path);
  } else if (format == "positions-csv") {
    PositionsCsvOptions o;
    o.images_dir = options.images_dir;
    o.utm_zone = options.utm_zone;
    fs::path csv = path;
    if (fs::is_directory(path)) {
      csv = fs::is_regular_file(path / "positions.csv") ? path / "positions.csv"
                                                        : path / "images.csv";
    }
    seq = ReadPositionsCsv(csv, o);
  } else if (format == "squidle") {
    SquidleOptions o;
    o.images_dir = options.images_dir;
    o.utm_zone = options.utm_zone;
    SquidleImport imp = ReadSquidleExport(path, o);
    seq = std::move(imp.sequence);
    for (const auto& is : imp.issues) {
      seq.warnings.push_back("row " + std::to_string(is.row) + ": " + is.reason + " (skipped)");
    }
  } else {
    throw OptionError("unknown dataset format '" + format +
                      "' (vslamlab, colmap, vpr-folder, positions-csv, squidle)");
  }
  if (!options.include_prefix.empty() || !options.exclude_prefix.empty()) {
    auto& v = seq.images;
    v.erase(std::remove_if(v.begin(), v.end(),
                           [&](const SequenceImage& im) {
                             const bool keep = (options.include_prefix.empty() ||
                                                im.name.rfind(options.include_prefix, 0) == 0) &&
                                               (options.exclude_prefix.empty() ||
                                                im.name.rfind(options.exclude_prefix, 0) != 0);
                             return !keep;
                           }),
            v.end());
    if (v.empty()) {
      throw Error(path.string() + ": no image left after the prefix filter (include '" +
                  options.include_prefix + "', exclude '" + options.exclude_prefix + "')");
    }
  }
  if (options.require_positions) {
    for (const auto& im : seq.images) {
      if (!im.position) throw Error(path.string() + ": image " + im.name + " has no position");
    }
  }
  return seq;
}

}  // namespace underloc::datasets
