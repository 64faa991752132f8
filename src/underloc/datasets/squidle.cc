#include "underloc/datasets/squidle.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/safe_path.h"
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
  // Nanoseconds in int64 span the years 1678-2261; dates outside are not representable.
  constexpr std::int64_t kMaxSecs = std::numeric_limits<std::int64_t>::max() / 1000000000 - 1;
  if (secs > kMaxSecs || secs < -kMaxSecs) return std::nullopt;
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

namespace {
// The folder part of a URL or path without scheme, host-less query or trailing slash
// ("https://h/a/b/img.png?x" → "h/a/b").
std::string MediaFolder(const std::string& p) {
  std::string s = p;
  const auto scheme = s.find("://");
  if (scheme != std::string::npos) {
    s = s.substr(scheme + 3);
    const auto q = s.find_first_of("?#");
    if (q != std::string::npos) s = s.substr(0, q);
  }
  const auto slash = s.find_last_of("/\\");
  return slash == std::string::npos ? std::string() : s.substr(0, slash);
}
}  // namespace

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
  const int c_heading = t.Column("pose.data.heading");
  const int c_pitch = t.Column("pose.data.pitch");
  const int c_roll = t.Column("pose.data.roll");
  const int c_deployment = t.Column("deployment.key");
  std::vector<std::string> deployments;  // per accepted row, in file order

  SquidleImport out;
  Sequence& seq = out.sequence;
  seq.format = "squidle";
  seq.positions_only = options.positions_only;
  seq.root = fs::absolute(csv).parent_path();
  seq.name = options.name.empty() ? csv.stem().string() : options.name;
  if (c_ts < 0)
    seq.warnings.push_back("no timestamp_start / pose.timestamp column: row order used");
  std::optional<UtmZone> zone;
  if (!options.utm_zone.empty()) zone = ParseUtmZone(options.utm_zone);
  std::map<std::string, std::size_t> seen_media, seen_file;

  auto reject = [&](const CsvRow& row, const std::string& kind, const std::string& reason) {
    if (options.strict) throw Error(t.Where(row) + ": " + reason + " (--strict)");
    out.issues.push_back({row.line, kind, reason});
  };
  for (const CsvRow& row : t.rows) {
    ++out.rows_read;
    if (row.fields.size() != t.header.size()) {
      reject(row, "wrong field count",
             std::to_string(row.fields.size()) + " fields but the header has " +
                 std::to_string(t.header.size()));
      continue;
    }
    const std::string& media = t.Field(row, c_path);
    if (media.empty()) {
      reject(row, "empty path_best", "empty path_best");
      continue;
    }
    const auto lat = ParseFiniteDouble(t.Field(row, c_lat));
    const auto lon = ParseFiniteDouble(t.Field(row, c_lon));
    if (!lat || !lon) {
      reject(row, "missing coordinates",
             "missing or NaN coordinates (pose.lat='" + t.Field(row, c_lat) + "', pose.lon='" +
                 t.Field(row, c_lon) + "')");
      continue;
    }
    if (std::abs(*lat) > 90.0 || std::abs(*lon) > 180.0 || *lat < -80.0 || *lat > 84.0) {
      reject(row, "coordinates out of range",
             "coordinates out of range or outside UTM coverage (" + t.Field(row, c_lat) + ", " +
                 t.Field(row, c_lon) + ")");
      continue;
    }
    std::optional<double> depth, alt;
    if (c_dep >= 0 && !Trim(t.Field(row, c_dep)).empty()) {
      depth = ParseDouble(t.Field(row, c_dep));
      if (!depth || !std::isfinite(*depth)) {
        reject(row, "invalid depth", "invalid depth '" + t.Field(row, c_dep) + "'");
        continue;
      }
      if (*depth < 0.0) {
        reject(row, "negative depth", "negative depth " + t.Field(row, c_dep));
        continue;
      }
    }
    if (c_alt >= 0 && !Trim(t.Field(row, c_alt)).empty()) {
      alt = ParseFiniteDouble(t.Field(row, c_alt));
      if (!alt || *alt < 0.0) {
        reject(row, "invalid altitude", "invalid altitude '" + t.Field(row, c_alt) + "'");
        continue;
      }
    }
    std::optional<std::int64_t> ts;
    if (c_ts >= 0) {
      ts = ParseIso8601Ns(t.Field(row, c_ts));
      if (!ts) {
        reject(row, "invalid timestamp", "invalid timestamp '" + t.Field(row, c_ts) + "'");
        continue;
      }
    }
    const std::string file = MediaFileName(media);
    // The name the image gets in the sequence (and in a download): never outside the folder.
    if (const std::string why = UnsafePathReason(file, PathShape::kFlat); !why.empty()) {
      reject(row, "unsafe file name", why);
      continue;
    }
    if (auto it = seen_media.find(media); it != seen_media.end()) {
      reject(row, "duplicate media", "duplicate media of row " + std::to_string(it->second));
      continue;
    }
    if (auto it = seen_file.find(file); it != seen_file.end()) {
      reject(row, "duplicate file name",
             "duplicate image file name '" + file + "' of row " + std::to_string(it->second));
      continue;
    }
    fs::path image;
    if (!options.images_dir.empty()) {
      image = options.images_dir / file;
    } else if (media.find("://") != std::string::npos) {
      if (!options.positions_only) {
        reject(row, "URL without an images folder",
               "path_best is a URL and no images folder was given (use --images DIR, "
               "--download or --positions-only): " +
                   media);
        continue;
      }
      image = seq.root / file;  // not there; positions-only sequences list it anyway
    } else {
      image = fs::path(media).is_absolute() ? fs::path(media) : seq.root / media;
    }
    if (options.check_images && !options.positions_only && !fs::is_regular_file(image)) {
      reject(row, "missing image", "missing image " + image.string());
      continue;
    }
    if (!zone) zone = StandardUtmZone(*lat, *lon);
    UtmPoint u;
    try {
      u = LatLonToUtm(*lat, *lon, *zone);
    } catch (const Error& e) {
      reject(row, "UTM projection failed", e.what());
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
    im.source = media;
    auto nav = [&](int c) -> std::optional<double> {
      return c >= 0 ? ParseFiniteDouble(t.Field(row, c)) : std::nullopt;
    };
    im.heading_rad = nav(c_heading);
    im.pitch_rad = nav(c_pitch);
    im.roll_rad = nav(c_roll);
    seq.images.push_back(im);
    std::string deployment = c_deployment >= 0 ? Trim(t.Field(row, c_deployment)) : "";
    if (deployment.empty()) deployment = MediaFolder(media);
    deployments.push_back(deployment);
  }
  if (c_ts < 0) {
    for (std::size_t i = 0; i < seq.images.size(); ++i) {
      seq.images[i].timestamp_ns = static_cast<std::int64_t>(i) * 1000000000;
    }
  }
  std::vector<std::size_t> order(seq.images.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return seq.images[a].timestamp_ns.value_or(0) < seq.images[b].timestamp_ns.value_or(0);
  });
  std::vector<SequenceImage> sorted;
  for (std::size_t i : order) {
    sorted.push_back(std::move(seq.images[i]));
    out.deployment.push_back(deployments[i]);
  }
  seq.images = std::move(sorted);
  if (zone) seq.utm_zone = zone->ToString();
  if (options.origin_m) seq.origin_m = *options.origin_m;
  return out;
}

SplitBy ParseSplitBy(const std::string& name) {
  if (name == "none") return SplitBy::kNone;
  if (name == "deployment") return SplitBy::kDeployment;
  if (name == "year") return SplitBy::kYear;
  throw OptionError("split must be none, deployment or year, got '" + name + "'");
}

std::string SplitByName(SplitBy s) {
  switch (s) {
    case SplitBy::kDeployment:
      return "deployment";
    case SplitBy::kYear:
      return "year";
    case SplitBy::kNone:
      break;
  }
  return "none";
}

namespace {
std::vector<std::string> PathParts(const std::string& s) {
  std::vector<std::string> parts;
  std::string cur;
  for (char c : s) {
    if (c == '/' || c == '\\') {
      if (!cur.empty()) parts.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) parts.push_back(cur);
  return parts;
}

// Folder-safe: letters, digits, '-', '_' and '.' kept, everything else '_'.
std::string SafeName(const std::string& s) {
  std::string out;
  for (char c : s) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.';
    out += ok ? c : '_';
  }
  while (!out.empty() && out.front() == '.') out.erase(out.begin());
  return out.empty() ? std::string("sequence") : out;
}

int UtcYear(std::int64_t ns) {
  // Civil year from days since the epoch (inverse of DaysFromCivil).
  std::int64_t z = (ns >= 0 ? ns / 1000000000 : (ns - 999999999) / 1000000000);
  z = (z >= 0 ? z / 86400 : (z - 86399) / 86400) + 719468;
  const std::int64_t era = (z >= 0 ? z : z - 146096) / 146097;
  const unsigned doe = static_cast<unsigned>(z - era * 146097);
  const unsigned yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const std::int64_t y = static_cast<std::int64_t>(yoe) + era * 400;
  const unsigned doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const unsigned mp = (5 * doy + 2) / 153;
  const unsigned m = mp < 10 ? mp + 3 : mp - 9;
  return static_cast<int>(y + (m <= 2));
}
}  // namespace

std::vector<SplitSequence> SplitImport(const SquidleImport& import, SplitBy by) {
  const Sequence& all = import.sequence;
  if (by == SplitBy::kNone) return {{SafeName(all.name), all}};
  std::vector<std::string> keys(all.images.size());
  for (std::size_t i = 0; i < all.images.size(); ++i) {
    if (by == SplitBy::kYear) {
      keys[i] = all.images[i].timestamp_ns ? std::to_string(UtcYear(*all.images[i].timestamp_ns))
                                           : std::string("unknown-year");
    } else {
      keys[i] = i < import.deployment.size() ? import.deployment[i] : std::string();
    }
  }
  // Groups in order of their first image (images are in timestamp order).
  std::vector<std::string> order;
  std::map<std::string, std::vector<std::size_t>> members;
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (!members.count(keys[i])) order.push_back(keys[i]);
    members[keys[i]].push_back(i);
  }
  // Deployment folders share a prefix (host, campaign root) and often a suffix ("images"): the
  // name is the part that tells them apart.
  std::vector<std::vector<std::string>> parts;
  for (const auto& k : order) parts.push_back(PathParts(k));
  std::size_t prefix = 0, suffix = 0;
  if (by == SplitBy::kDeployment && order.size() > 1) {
    std::size_t shortest = parts[0].size();
    for (const auto& p : parts) shortest = std::min(shortest, p.size());
    auto all_equal = [&](auto get) {
      for (const auto& p : parts)
        if (get(p) != get(parts[0])) return false;
      return true;
    };
    while (prefix < shortest && all_equal([&](const auto& p) { return p[prefix]; })) ++prefix;
    while (suffix + prefix < shortest &&
           all_equal([&](const auto& p) { return p[p.size() - 1 - suffix]; }))
      ++suffix;
  }
  std::vector<SplitSequence> out;
  std::map<std::string, int> used;
  for (std::size_t g = 0; g < order.size(); ++g) {
    std::string name;
    const auto& p = parts[g];
    for (std::size_t i = prefix; i + suffix < p.size(); ++i)
      name += (name.empty() ? "" : "_") + p[i];
    if (name.empty()) name = order[g].empty() ? all.name : order[g];
    name = SafeName(name);
    if (used[name]++) name += "-" + std::to_string(used[name]);
    SplitSequence part;
    part.key = name;
    part.sequence = all;
    part.sequence.images.clear();
    part.sequence.name = all.name + "_" + name;
    for (std::size_t i : members[order[g]]) part.sequence.images.push_back(all.images[i]);
    out.push_back(std::move(part));
  }
  return out;
}

std::vector<std::string> SummarizeIssues(const std::vector<ImportIssue>& issues,
                                         std::size_t max_rows_listed) {
  std::vector<std::string> kinds;
  std::map<std::string, std::vector<std::size_t>> rows;
  for (const auto& is : issues) {
    const std::string k = is.kind.empty() ? is.reason : is.kind;
    if (!rows.count(k)) kinds.push_back(k);
    rows[k].push_back(is.row);
  }
  std::stable_sort(kinds.begin(), kinds.end(), [&](const std::string& a, const std::string& b) {
    return rows[a].size() > rows[b].size();
  });
  std::vector<std::string> out;
  for (const auto& k : kinds) {
    const auto& r = rows[k];
    std::ostringstream line;
    line << r.size() << " x " << k << " (row" << (r.size() > 1 ? "s " : " ");
    for (std::size_t i = 0; i < r.size() && i < max_rows_listed; ++i)
      line << (i ? ", " : "") << r[i];
    if (r.size() > max_rows_listed) line << ", ...";
    line << ")";
    out.push_back(line.str());
  }
  return out;
}

SquidleImportResult ImportSquidle(const fs::path& csv, const fs::path& out,
                                  const SquidleOptions& options, SplitBy split,
                                  const WriteSequenceOptions& write) {
  SquidleImportResult r;
  r.import = ReadSquidleExport(csv, options);
  const SquidleImport& imp = r.import;
  std::string issues = "row,kind,reason\n";
  for (const auto& is : imp.issues)
    issues += std::to_string(is.row) + "," + CsvEscape(is.kind) + "," + CsvEscape(is.reason) + "\n";
  if (imp.sequence.images.empty()) {
    fs::create_directories(out);
    WriteFileAtomic(out / "import_issues.csv", issues);
    throw SquidleImportError(csv.string() + ": no valid row to import (every row's reason in " +
                                 (out / "import_issues.csv").string() + ")",
                             imp.issues);
  }
  for (const auto& part : SplitImport(imp, split)) {
    const fs::path dir = split == SplitBy::kNone ? out : out / part.key;
    const Sequence written = WriteSequence(part.sequence, dir, write);
    // Provenance: which export row (and media) every image came from.
    std::string map = "path_rgb_0,source_row,source_path\n";
    for (std::size_t i = 0; i < written.images.size(); ++i) {
      const auto& src = part.sequence.images[i];
      map += CsvEscape(written.images[i].name) + "," + std::to_string(src.source_row) + "," +
             CsvEscape(src.source.empty() ? src.path.string() : src.source) + "\n";
    }
    WriteFileAtomic(dir / "import_map.csv", map);
    r.sequences.push_back(dir);
    r.images.push_back(written.images.size());
  }
  WriteFileAtomic(out / "import_issues.csv", issues);
  return r;
}

}  // namespace underloc::datasets
