#include "underloc/datasets/folders.h"

#include "underloc/core/error.h"
#include "underloc/core/safe_path.h"
#include "underloc/datasets/csv.h"
#include "underloc/datasets/utm.h"
#include "underloc/io/image.h"

namespace underloc::datasets {
namespace fs = std::filesystem;

namespace {
// Every image below `dir` (sorted by path); empty when there is none.
std::vector<fs::path> ImagesBelow(const fs::path& dir) {
  ListImagesOptions o;
  o.recursive = true;
  o.allow_empty = true;
  return ListImages(dir, o).images;
}

std::vector<std::string> AtFields(const std::string& name) {
  std::vector<std::string> f;
  std::size_t start = 0;
  while (true) {
    const auto p = name.find('@', start);
    f.push_back(name.substr(start, p == std::string::npos ? std::string::npos : p - start));
    if (p == std::string::npos) break;
    start = p + 1;
  }
  return f;  // f[0] is the prefix before the first '@'
}
}  // namespace

bool IsVprFolder(const fs::path& dir) {
  if (!fs::is_directory(dir)) return false;
  for (const auto& p : ImagesBelow(dir)) {
    const auto f = AtFields(p.filename().string());
    if (f.size() >= 3 && ParseFiniteDouble(f[1]) && ParseFiniteDouble(f[2])) return true;
  }
  return false;
}

Sequence ReadVprFolder(const fs::path& dir_in) {
  const fs::path dir = fs::absolute(dir_in);
  Sequence seq;
  seq.format = "vpr-folder";
  seq.root = dir;
  seq.name = dir.filename().string();
  if (!fs::is_directory(dir)) throw Error(dir.string() + ": no images found (not a folder)");
  const auto images = ImagesBelow(dir);
  if (images.empty()) throw Error(dir.string() + ": no images found");
  for (const auto& p : images) {
    const auto f = AtFields(p.filename().string());
    const auto e = f.size() >= 3 ? ParseFiniteDouble(f[1]) : std::nullopt;
    const auto n = f.size() >= 3 ? ParseFiniteDouble(f[2]) : std::nullopt;
    if (!e || !n) {
      throw Error(p.string() + ": file name is not '@<east>@<north>@...' (VPR-methods-evaluation)");
    }
    SequenceImage im;
    im.path = p;
    im.name = fs::relative(p, dir).string();
    RequireSafeName(im.name, PathShape::kSubfolders, p.string());
    im.position = Position{*e, *n, std::nullopt};
    seq.images.push_back(im);
    if (seq.utm_zone.empty() && f.size() >= 5 && !f[3].empty() && !f[4].empty()) {
      try {
        seq.utm_zone = ParseUtmZone(f[3] + f[4]).ToString();
      } catch (const Error&) {
      }
    }
  }
  return seq;
}

void PositionsCsvOptions::Check() const {
  if (!utm_zone.empty()) ParseUtmZone(utm_zone);
}

Sequence ReadPositionsCsv(const fs::path& csv, const PositionsCsvOptions& options) {
  options.Check();
  const CsvTable t = ReadCsv(csv);
  const int c_img = t.RequireColumn("image");
  const bool metric = t.Column("x") >= 0 && t.Column("y") >= 0;
  const bool geo = t.Column("lat") >= 0 && t.Column("lon") >= 0;
  if (!metric && !geo) {
    throw Error(csv.string() + ":1: header must have 'image,x,y' (metres) or 'image,lat,lon'");
  }
  const int c_a = metric ? t.Column("x") : t.Column("lat");
  const int c_b = metric ? t.Column("y") : t.Column("lon");
  const int c_z = metric ? t.Column("z") : -1;
  Sequence seq;
  seq.format = "positions-csv";
  seq.root = options.images_dir.empty() ? fs::absolute(csv).parent_path()
                                        : fs::absolute(options.images_dir);
  seq.name = seq.root.filename().string();
  std::optional<UtmZone> zone;
  if (!options.utm_zone.empty()) zone = ParseUtmZone(options.utm_zone);
  for (const CsvRow& row : t.rows) {
    if (row.fields.size() != t.header.size()) {
      throw Error(t.Where(row) + ": " + std::to_string(row.fields.size()) +
                  " fields but the header has " + std::to_string(t.header.size()));
    }
    const std::string& name = t.Field(row, c_img);
    if (name.empty()) throw Error(t.Where(row) + ": empty 'image'");
    RequireSafeName(name, PathShape::kSubfolders, t.Where(row));
    const auto a = ParseFiniteDouble(t.Field(row, c_a));
    const auto b = ParseFiniteDouble(t.Field(row, c_b));
    if (!a || !b) {
      throw Error(t.Where(row) + ": position is not finite ('" + t.Field(row, c_a) + "', '" +
                  t.Field(row, c_b) + "')");
    }
    SequenceImage im;
    im.path = seq.root / name;
    im.name = name;
    im.source_row = row.line;
    if (options.require_images_exist && !fs::exists(im.path)) {
      throw Error(t.Where(row) + ": image does not exist: " + im.path.string());
    }
    if (metric) {
      std::optional<double> z;
      if (c_z >= 0) z = ParseFiniteDouble(t.Field(row, c_z));
      im.position = Position{*a, *b, z};
    } else {
      if (!zone) zone = StandardUtmZone(*a, *b);
      const UtmPoint u = LatLonToUtm(*a, *b, *zone);
      im.position = Position{u.easting_m, u.northing_m, std::nullopt};
    }
    seq.images.push_back(im);
  }
  if (zone) seq.utm_zone = zone->ToString();
  return seq;
}

}  // namespace underloc::datasets
