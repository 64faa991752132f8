#include "underloc/datasets/squidle.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "underloc/core/error.h"
#include "underloc/datasets/csv.h"
#include "underloc/datasets/utm.h"

namespace underloc::datasets {
namespace fs = std::filesystem;

void SquidleOptions::Check() const {
  if (!utm_zone.empty()) ParseUtmZone(utm_zone);
  if (origin_m && (!std::isfinite((*origin_m)[0]) || !std::isfinite((*origin_m)[1]))) {
    throw OptionError("squidle: origin_m must be finite");
  }
  if (!images_dir.empty() && !fs::is_directory(images_dir)) {
    throw OptionError("squidle: images_dir is not a folder: " + images_dir.string());
  }
}

namespace {
// Days since 1970-01-01 of a proleptic Gregorian date (Howard Hinnant's algorithm).
std::int64_t DaysFromCivil(std::int64_t y, unsigned m, unsigned d) {
  y -= m <= 2;
  const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
  const unsigned yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<std::int64_t>(doe) - 719468;
}
}  // namespace

std::optional<std::int64_t> ParseIso8601Ns(const std::string& in) {
  const std::string s = Trim(in);
  int y, mo, d, h = 0, mi = 0, se = 0;
  std::size_t pos = 0;
  auto digits = [&](int n, int& out) {
    if (pos + n > s.size()) return false;
    out = 0;
    for (int i = 0; i < n; ++i) {
      const char c = s[pos + i];
      if (c < '0' || c > '9') return false;
      out = out * 10 + (c - '0');
    }
    pos += n;
    return true;
  };
  auto expect = [&](char c) {
    if (pos < s.size() && s[pos] == c) {
      ++pos;
      return true;
    }
    return false;
  };
  if (!digits(4, y) || !expect('-') || !digits(2, mo) || !expect('-') || !digits(2, d)) {
    return std::nullopt;
  }
  std::int64_t frac_ns = 0;
  if (pos < s.size() && (s[pos] == 'T' || s[pos] == ' ')) {
    ++pos;
    if (!digits(2, h) || !expect(':') || !digits(2, mi)) return std::nullopt;
    if (expect(':') && !digits(2, se)) return std::nullopt;
    if (expect('.')) {
      std::int64_t scale = 100000000;
      bool any = false;
      while (pos < s.size() && s[pos] >= '0' && s[pos] <= '9') {
        frac_ns += (s[pos] - '0') * scale;
        scale /= 10;
        ++pos;
        any = true;
      }
      if (!any) return std::nullopt;
    }
  }
  std::int64_t offset_s = 0;
  if (pos < s.size()) {
    if (s[pos] == 'Z') {
      ++pos;
    } else if (s[pos] == '+' || s[pos] == '-') {
      const int sign = s[pos] == '+' ? 1 : -1;
      ++pos;
      int oh = 0, om = 0;
      if (!digits(2, oh)) return std::nullopt;
      expect(':');
      if (pos < s.size() && !digits(2, om)) return std::nullopt;
      offset_s = sign * (oh * 3600 + om * 60);
    }
  }
  if (pos != s.size()) return std::nullopt;
  if (mo < 1 || mo > 12 || d < 1 || d > 31 || h > 23 || mi > 59 || se > 60) return std::nullopt;
  const std::int64_t secs = DaysFromCivil(y, mo, d) * 86400 + h * 3600 + mi * 60 + se - offset_s;
  return secs * 1000000000 + frac_ns;
}

std::string MediaFileName(const std::string& p) {
  std::string s = p;
  const auto q = s.find_first_of("?#");
  if (q != std::string::npos && s.find("://") != std::string::npos) s = s.substr(0, q);
  const auto slash = s.find_last_of("/\\");
  if (slash != std::string::npos) s = s.substr(slash + 1);
  std::string out;  // percent-decoding
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else {
      out += s[i];
    }
  }
  return out;
}

SquidleImport ReadSquidleExport(const fs::path& csv, const SquidleOptions& options) {
  options.Check();
  const CsvTable t = ReadCsv(csv);
  const int c_path = t.RequireColumn("path_best");
  const int c_lat = t.RequireColumn("pose.lat");
  const int c_lon = t.RequireColumn("pose.lon");
  int c_ts = t.Column("timestamp_start");
  if (c_ts < 0) c_ts = t.Column("pose.timestamp");
  const int c_dep = t.Column("pose.dep");
  const int c_alt = t.Column("pose.alt");

  SquidleImport out;
  Sequence& seq = out.sequence;
  seq.format = "squidle";
  seq.root = fs::absolute(csv).parent_path();
  seq.name = options.name.empty() ? csv.stem().string() : options.name;
  if (c_ts < 0)
    seq.warnings.push_back("no timestamp_start / pose.timestamp column: row order used");
  std::optional<UtmZone> zone;
  if (!options.utm_zone.empty()) zone = ParseUtmZone(options.utm_zone);
  std::map<std::string, std::size_t> seen_media, seen_file;

  auto reject = [&](const CsvRow& row, const std::string& reason) {
    if (options.strict) throw Error(t.Where(row) + ": " + reason + " (--strict)");
    out.issues.push_back({row.line, reason});
  };
  for (const CsvRow& row : t.rows) {
    ++out.rows_read;
    if (row.fields.size() != t.header.size()) {
      reject(row, std::to_string(row.fields.size()) + " fields but the header has " +
                      std::to_string(t.header.size()));
      continue;
    }
    const std::string& media = t.Field(row, c_path);
    if (media.empty()) {
      reject(row, "empty path_best");
      continue;
    }
    const auto lat = ParseFiniteDouble(t.Field(row, c_lat));
    const auto lon = ParseFiniteDouble(t.Field(row, c_lon));
    if (!lat || !lon) {
      reject(row, "missing or NaN coordinates (pose.lat='" + t.Field(row, c_lat) + "', pose.lon='" +
                      t.Field(row, c_lon) + "')");
      continue;
    }
    if (std::abs(*lat) > 90.0 || std::abs(*lon) > 180.0 || *lat < -80.0 || *lat > 84.0) {
      reject(row, "coordinates out of range or outside UTM coverage (" + t.Field(row, c_lat) +
                      ", " + t.Field(row, c_lon) + ")");
      continue;
    }
    std::optional<double> depth, alt;
    if (c_dep >= 0 && !Trim(t.Field(row, c_dep)).empty()) {
      depth = ParseDouble(t.Field(row, c_dep));
      if (!depth || !std::isfinite(*depth)) {
        reject(row, "invalid depth '" + t.Field(row, c_dep) + "'");
        continue;
      }
      if (*depth < 0.0) {
        reject(row, "negative depth " + t.Field(row, c_dep));
        continue;
      }
    }
    if (c_alt >= 0 && !Trim(t.Field(row, c_alt)).empty()) {
      alt = ParseFiniteDouble(t.Field(row, c_alt));
      if (!alt || *alt < 0.0) {
        reject(row, "invalid altitude '" + t.Field(row, c_alt) + "'");
        continue;
      }
    }
    std::optional<std::int64_t> ts;
    if (c_ts >= 0) {
      ts = ParseIso8601Ns(t.Field(row, c_ts));
      if (!ts) {
        reject(row, "invalid timestamp '" + t.Field(row, c_ts) + "'");
        continue;
      }
    }
    const std::string file = MediaFileName(media);
    if (auto it = seen_media.find(media); it != seen_media.end()) {
      reject(row, "duplicate media of row " + std::to_string(it->second));
      continue;
    }
    if (auto it = seen_file.find(file); it != seen_file.end()) {
      reject(row, "duplicate image file name '" + file + "' of row " + std::to_string(it->second));
      continue;
    }
    fs::path image;
    if (!options.images_dir.empty()) {
      image = options.images_dir / file;
    } else if (media.find("://") != std::string::npos) {
      reject(row, "path_best is a URL and no images folder was given: " + media);
      continue;
    } else {
      image = fs::path(media).is_absolute() ? fs::path(media) : seq.root / media;
    }
    if (options.check_images && !fs::is_regular_file(image)) {
      reject(row, "missing image " + image.string());
      continue;
    }
    if (!zone) zone = StandardUtmZone(*lat, *lon);
    UtmPoint u;
    try {
      u = LatLonToUtm(*lat, *lon, *zone);
    } catch (const Error& e) {
      reject(row, e.what());
      continue;
    }
    seen_media[media] = row.line;
    seen_file[file] = row.line;
    SequenceImage im;
    im.path = fs::absolute(image);
    im.name = file;
    im.timestamp_ns = ts;
    im.source_row = row.line;
    const double ox = options.origin_m ? (*options.origin_m)[0] : 0.0;
    const double oy = options.origin_m ? (*options.origin_m)[1] : 0.0;
    im.position = Position{u.easting_m - ox, u.northing_m - oy,
                           depth ? std::optional<double>(-*depth) : std::nullopt};
    im.depth_m = depth;
    im.altitude_m = alt;
    seq.images.push_back(im);
  }
  if (c_ts < 0) {
    for (std::size_t i = 0; i < seq.images.size(); ++i) {
      seq.images[i].timestamp_ns = static_cast<std::int64_t>(i) * 1000000000;
    }
  }
  std::stable_sort(seq.images.begin(), seq.images.end(),
                   [](const SequenceImage& a, const SequenceImage& b) {
                     return a.timestamp_ns.value_or(0) < b.timestamp_ns.value_or(0);
                   });
  if (zone) seq.utm_zone = zone->ToString();
  if (options.origin_m) seq.origin_m = *options.origin_m;
  return out;
}

}  // namespace underloc::datasets
