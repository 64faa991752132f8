#pragma once
// Image-folder datasets:
//  - gmberton/VPR-methods-evaluation folders: images (listed recursively by io's ListImages) whose
//    file names carry UTM as `@<east>@<north>@<zone number>@<zone letter>@<lat>@<lon>@…@.jpg`
//    (only east and north are required; the zone is kept when present).
//  - a generic folder of images plus a CSV with a header `image,x,y` (metres) or `image,lat,lon`
//    (WGS84, converted to UTM with one zone per dataset). `image` is relative to the images folder.
#include <filesystem>
#include <string>
#include <vector>

#include "underloc/datasets/sequence.h"

namespace underloc::datasets {

// True when at least one image under dir has an `@east@north@` name (false for a non-folder).
bool IsVprFolder(const std::filesystem::path& dir);
// Reads a VPR-methods-evaluation folder. Throws naming the file whose name does not parse
// (a name without '@' fields is an error: the folder mixes conventions).
Sequence ReadVprFolder(const std::filesystem::path& dir);

struct PositionsCsvOptions {
  std::filesystem::path images_dir;  // default: the CSV's folder
  std::string utm_zone;              // for lat/lon CSVs; empty = zone of the first row
  bool require_images_exist = true;
  void Check() const;
};
// Reads a generic CSV of image positions. Throws naming the file and row for a wrong header, a
// row with missing fields, or non-finite numbers.
Sequence ReadPositionsCsv(const std::filesystem::path& csv,
                          const PositionsCsvOptions& options = {});

}  // namespace underloc::datasets
