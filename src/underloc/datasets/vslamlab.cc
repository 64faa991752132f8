#include "underloc/datasets/vslamlab.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/input_limits.h"
#include "underloc/core/safe_path.h"
#include "underloc/datasets/csv.h"

namespace underloc::datasets {
namespace fs = std::filesystem;

namespace {

std::int64_t SecondsToNs(double s) { return static_cast<std::int64_t>(std::llround(s * 1e9)); }

struct TruthRow {
  std::int64_t ts_ns = 0;
  double v[7] = {0, 0, 0, 0, 0, 0, 1};
  std::optional<double> depth, altitude, heading, pitch, roll;
};

double NeedNumber(const CsvTable& t, const CsvRow& row, int col) {
  const std::string& f = t.Field(row, col);
  const auto v = ParseFiniteDouble(f);
  if (!v) {
    throw Error(t.Where(row) + ": column '" + t.header[col] + "' is not a finite number: '" + f +
                "'");
  }
  return *v;
}

// The optional navigation columns of groundtruth.csv and nav.csv.
struct NavColumns {
  int depth = -1, altitude = -1, heading = -1, pitch = -1, roll = -1;
  explicit NavColumns(const CsvTable& t)
      : depth(t.Column("depth (m)")),
        altitude(t.Column("altitude (m)")),
        heading(t.Column("heading (rad)")),
        pitch(t.Column("pitch (rad)")),
        roll(t.Column("roll (rad)")) {}
  // Checks the row's field count and reads the columns there are into r.
  void Read(const CsvTable& t, const CsvRow& row, TruthRow& r) const {
    if (row.fields.size() != t.header.size()) {
      throw Error(t.Where(row) + ": " + std::to_string(row.fields.size()) + " fields, header has " +
                  std::to_string(t.header.size()));
    }
    const auto get = [&](int c) {
      return c >= 0 ? ParseFiniteDouble(t.Field(row, c)) : std::optional<double>();
    };
    r.depth = get(depth);
    r.altitude = get(altitude);
    r.heading = get(heading);
    r.pitch = get(pitch);
    r.roll = get(roll);
  }
};

std::vector<TruthRow> ReadTruthCsv(const fs::path& path) {
  const CsvTable t = ReadCsv(path);
  // Current header has units "(ns)"/"(m)"; legacy has plain names and seconds.
  const bool ns = t.Column("ts (ns)") >= 0;
  const char* cur[] = {"tx (m)", "ty (m)", "tz (m)", "qx", "qy", "qz", "qw"};
  const char* leg[] = {"tx", "ty", "tz", "qx", "qy", "qz", "qw"};
  const int ts_col = t.RequireColumn(ns ? "ts (ns)" : "ts");
  int cols[7];
  for (int i = 0; i < 7; ++i) cols[i] = t.RequireColumn(ns ? cur[i] : leg[i]);
  const NavColumns nav(t);
  std::vector<TruthRow> out;
  for (const CsvRow& row : t.rows) {
    TruthRow r;
    nav.Read(t, row, r);
    if (ns) {
      const auto v = ParseInt64(t.Field(row, ts_col));
      if (!v)
        throw Error(t.Where(row) + ": 'ts (ns)' is not an integer: '" + t.Field(row, ts_col) + "'");
      r.ts_ns = *v;
    } else {
      r.ts_ns = SecondsToNs(NeedNumber(t, row, ts_col));
    }
    for (int i = 0; i < 7; ++i) r.v[i] = NeedNumber(t, row, cols[i]);
    out.push_back(r);
  }
  return out;
}

// nav.csv: `ts (ns)` and any of `heading (rad)`, `altitude (m)` (what views use; other columns,
// e.g. the navigation position or pitch and roll, are checked for their count only).
std::vector<TruthRow> ReadNavCsv(const fs::path& path) {
  const CsvTable t = ReadCsv(path);
  const int ts_col = t.RequireColumn("ts (ns)");
  const NavColumns nav(t);
  std::vector<TruthRow> out;
  for (const CsvRow& row : t.rows) {
    TruthRow r;
    nav.Read(t, row, r);
    const auto v = ParseInt64(t.Field(row, ts_col));
    if (!v)
      throw Error(t.Where(row) + ": 'ts (ns)' is not an integer: '" + t.Field(row, ts_col) + "'");
    r.ts_ns = *v;
    out.push_back(r);
  }
  return out;
}

std::vector<TruthRow> ReadTumTxt(const fs::path& path) {
  std::istringstream in(ReadFileToString(path));
  std::string line;
  std::vector<TruthRow> out;
  for (std::size_t n = 1; std::getline(in, line); ++n) {
    if (n == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    const auto f = SplitWhitespace(t);
    if (f.size() < 8) {
      throw Error(path.string() + ":" + std::to_string(n) +
                  ": expected 8 fields 'ts tx ty tz qx qy qz qw', got " + std::to_string(f.size()));
    }
    TruthRow r;
    double vals[8];
    for (int i = 0; i < 8; ++i) {
      const auto v = ParseFiniteDouble(f[i]);
      if (!v)
        throw Error(path.string() + ":" + std::to_string(n) + ": field " + std::to_string(i + 1) +
                    " is not a finite number: '" + f[i] + "'");
      vals[i] = *v;
    }
    r.ts_ns = SecondsToNs(vals[0]);
    for (int i = 0; i < 7; ++i) r.v[i] = vals[i + 1];
    out.push_back(r);
  }
  return out;
}

// Gives each image the row with the nearest timestamp within the tolerance (apply(image, row));
// a warning says how many images have none.
template <typename Apply>
void AssociateRows(const std::vector<TruthRow>& rows, const std::vector<std::int64_t>& image_ts,
                   std::int64_t tolerance_ns, const std::string& what, Sequence& seq, Apply apply) {
  std::vector<std::int64_t> ts;
  for (const auto& r : rows) ts.push_back(r.ts_ns);
  const auto assoc = AssociateByTimestamp(image_ts, ts, tolerance_ns);
  std::size_t missing = 0;
  for (std::size_t i = 0; i < seq.images.size(); ++i) {
    if (assoc[i] < 0)
      ++missing;
    else
      apply(seq.images[i], rows[assoc[i]]);
  }
  if (missing) {
    seq.warnings.push_back(std::to_string(missing) + " of " + std::to_string(seq.images.size()) +
                           " images have no " + what + " within " + std::to_string(tolerance_ns) +
                           " ns");
  }
}

std::vector<double> YamlVector(const YAML::Node& n, const fs::path& path, const std::string& key) {
  std::vector<double> out;
  if (!n) return out;
  if (!n.IsSequence()) throw Error(path.string() + ": key '" + key + "' must be a list");
  for (const auto& e : n) {
    try {
      out.push_back(e.as<double>());
    } catch (const YAML::Exception&) {
      throw Error(path.string() + ": key '" + key + "' holds a non-number");
    }
  }
  return out;
}

}  // namespace

void VslamLabOptions::Check() const {
  if (association_tolerance_ns < 0) {
    throw OptionError("vslamlab: association_tolerance_ns must be >= 0");
  }
}

bool IsVslamLabSequence(const fs::path& dir) {
  return fs::is_regular_file(dir / "rgb.csv") || fs::is_regular_file(dir / "rgb.txt");
}

std::optional<PinholeCalibration> ReadCalibrationYaml(const fs::path& path) {
  if (!fs::exists(path)) return std::nullopt;
  std::string text = ReadFileToString(path);
  // OpenCV FileStorage writes "%YAML:1.0", which yaml-cpp rejects: drop that directive line.
  if (text.rfind("%YAML:", 0) == 0) {
    const auto nl = text.find('\n');
    text = nl == std::string::npos ? std::string() : text.substr(nl + 1);
  }
  CheckInputLimits(text, path, {.max_bytes = std::size_t{16} << 20, .max_depth = 64});
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw Error(path.string() + ": invalid YAML: " + e.what());
  }
  PinholeCalibration k;
  // An image width or height: 0 (unknown) or a whole number of pixels up to 2^20, so that the
  // conversion to int is defined.
  auto side = [&](double v, const std::string& key) -> int {
    if (!(v >= 0 && v <= (1 << 20) && v == std::floor(v)))
      throw Error(path.string() + ": key '" + key + "' is not an image size in pixels");
    return static_cast<int>(v);
  };
  auto num = [&](const YAML::Node& n, const std::string& key, bool required) -> double {
    if (!n) {
      if (required) throw Error(path.string() + ": missing key '" + key + "'");
      return 0.0;
    }
    try {
      return n.as<double>();
    } catch (const YAML::Exception&) {
      throw Error(path.string() + ": key '" + key + "' is not a number");
    }
  };
  if (root["cameras"]) {
    const YAML::Node cams = root["cameras"];
    if (!cams.IsSequence() || cams.size() == 0) {
      throw Error(path.string() + ": 'cameras' must be a non-empty list");
    }
    std::size_t pick = 0;  // the camera named rgb_0, else the first
    for (std::size_t i = 0; i < cams.size(); ++i) {
      if (cams[i]["cam_name"] && cams[i]["cam_name"].as<std::string>() == "rgb_0") pick = i;
    }
    const YAML::Node cam = cams[pick];
    const auto f = YamlVector(cam["focal_length"], path, "focal_length");
    const auto pp = YamlVector(cam["principal_point"], path, "principal_point");
    if (f.size() != 2) throw Error(path.string() + ": 'focal_length' must be [fx, fy]");
    if (pp.size() != 2) throw Error(path.string() + ": 'principal_point' must be [cx, cy]");
    k.fx = f[0];
    k.fy = f[1];
    k.cx = pp[0];
    k.cy = pp[1];
    const std::string model = cam["cam_model"] ? cam["cam_model"].as<std::string>() : "pinhole";
    if (model != "pinhole") {
      throw Error(path.string() + ": cam_model '" + model + "' is not supported (pinhole only)");
    }
    const std::string dt = cam["distortion_type"] ? cam["distortion_type"].as<std::string>() : "";
    const auto d = YamlVector(cam["distortion_coefficients"], path, "distortion_coefficients");
    if (!d.empty() && dt.rfind("radtan", 0) != 0 && !dt.empty()) {
      throw Error(path.string() + ": distortion_type '" + dt +
                  "' is not supported (radtan4/radtan5 = OpenCV k1 k2 p1 p2 [k3])");
    }
    double* dst[] = {&k.k1, &k.k2, &k.p1, &k.p2, &k.k3};
    if (d.size() > 5) throw Error(path.string() + ": more than 5 distortion coefficients");
    for (std::size_t i = 0; i < d.size(); ++i) *dst[i] = d[i];
    const auto dim = YamlVector(cam["image_dimension"], path, "image_dimension");
    if (dim.size() == 2) {
      k.width = side(dim[0], "image_dimension");
      k.height = side(dim[1], "image_dimension");
    }
    k.fps = num(cam["fps"], "fps", false);
    return k;
  }
  if (root["Camera.fx"]) {
    k.fx = num(root["Camera.fx"], "Camera.fx", true);
    k.fy = num(root["Camera.fy"], "Camera.fy", true);
    k.cx = num(root["Camera.cx"], "Camera.cx", true);
    k.cy = num(root["Camera.cy"], "Camera.cy", true);
    k.k1 = num(root["Camera.k1"], "Camera.k1", false);
    k.k2 = num(root["Camera.k2"], "Camera.k2", false);
    k.p1 = num(root["Camera.p1"], "Camera.p1", false);
    k.p2 = num(root["Camera.p2"], "Camera.p2", false);
    k.k3 = num(root["Camera.k3"], "Camera.k3", false);
    k.width =
        side(num(root["Camera.w"] ? root["Camera.w"] : root["Camera.width"], "Camera.w", false),
             "Camera.w");
    k.height =
        side(num(root["Camera.h"] ? root["Camera.h"] : root["Camera.height"], "Camera.h", false),
             "Camera.h");
    k.fps = num(root["Camera.fps"], "Camera.fps", false);
    return k;
  }
  throw Error(path.string() + ": neither a 'cameras:' list nor 'Camera.fx' keys");
}

Sequence ReadVslamLab(const fs::path& dir_in, const VslamLabOptions& options) {
  options.Check();
  const fs::path dir = fs::absolute(dir_in);
  Sequence seq;
  seq.root = dir;
  seq.name =
      dir.filename().empty() ? dir.parent_path().filename().string() : dir.filename().string();
  std::vector<std::int64_t> image_ts;
  if (fs::is_regular_file(dir / "rgb.csv")) {
    seq.format = "vslamlab";
    const CsvTable t = ReadCsv(dir / "rgb.csv");
    const int ts = t.RequireColumn("ts_rgb_0 (ns)");
    const int path = t.RequireColumn("path_rgb_0");
    for (const CsvRow& row : t.rows) {
      const auto v = ParseInt64(t.Field(row, ts));
      if (!v) {
        throw Error(t.Where(row) + ": 'ts_rgb_0 (ns)' is not an integer: '" + t.Field(row, ts) +
                    "'");
      }
      const std::string& p = t.Field(row, path);
      if (p.empty()) throw Error(t.Where(row) + ": empty 'path_rgb_0'");
      RequireSafeName(p, PathShape::kSubfolders, t.Where(row));
      SequenceImage im;
      im.path = dir / p;
      im.name = p;
      im.timestamp_ns = *v;
      im.source_row = row.line;
      seq.images.push_back(im);
      image_ts.push_back(*v);
    }
  } else if (fs::is_regular_file(dir / "rgb.txt")) {
    seq.format = "vslamlab-legacy";
    const fs::path file = dir / "rgb.txt";
    std::istringstream in(ReadFileToString(file));
    std::string line;
    for (std::size_t n = 1; std::getline(in, line); ++n) {
      if (n == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
      const std::string tl = Trim(line);
      if (tl.empty() || tl[0] == '#') continue;
      const auto f = SplitWhitespace(tl);
      const auto s = f.size() >= 2 ? ParseFiniteDouble(f[0]) : std::nullopt;
      if (!s) {
        throw Error(file.string() + ":" + std::to_string(n) +
                    ": expected '<timestamp_s> rgb/<file>', got '" + tl + "'");
      }
      RequireSafeName(f[1], PathShape::kSubfolders, file.string() + ":" + std::to_string(n));
      SequenceImage im;
      im.path = dir / f[1];
      im.name = f[1];
      im.timestamp_ns = SecondsToNs(*s);
      im.source_row = n;
      seq.images.push_back(im);
      image_ts.push_back(*im.timestamp_ns);
    }
  } else {
    throw Error(dir.string() + ": not a VSLAM-LAB sequence (no rgb.csv or rgb.txt)");
  }
  nlohmann::json meta;
  if (fs::is_regular_file(dir / "underloc_sequence.json")) {
    meta = ReadJsonFile(dir / "underloc_sequence.json");
    seq.positions_only = meta.value("positions_only", false);
  }
  if (options.require_images_exist && !seq.positions_only) {
    for (const auto& im : seq.images) {
      if (!fs::exists(im.path)) {
        throw Error(dir.string() + ": image listed on row " + std::to_string(im.source_row) +
                    " does not exist: " + im.path.string());
      }
    }
  }
  std::vector<TruthRow> truth;
  if (fs::is_regular_file(dir / "groundtruth.csv")) {
    truth = ReadTruthCsv(dir / "groundtruth.csv");
  } else if (fs::is_regular_file(dir / "groundtruth.txt")) {
    truth = ReadTumTxt(dir / "groundtruth.txt");
  } else {
    seq.warnings.push_back("no groundtruth.csv / groundtruth.txt: images have no positions");
  }
  if (!truth.empty()) {
    AssociateRows(truth, image_ts, options.association_tolerance_ns, "ground truth", seq,
                  [](SequenceImage& im, const TruthRow& r) {
                    im.position = Position{r.v[0], r.v[1], r.v[2]};
                    im.orientation_xyzw = std::array<double, 4>{r.v[3], r.v[4], r.v[5], r.v[6]};
                    im.depth_m = r.depth;
                    im.altitude_m = r.altitude;
                    im.heading_rad = r.heading;
                    im.pitch_rad = r.pitch;
                    im.roll_rad = r.roll;
                  });
  }
  // Navigation (what the vehicle measured) is kept apart from the ground truth: views use it,
  // evaluation (footprints) keeps the truth.
  if (fs::is_regular_file(dir / "nav.csv")) {
    AssociateRows(ReadNavCsv(dir / "nav.csv"), image_ts, options.association_tolerance_ns,
                  "navigation in nav.csv", seq, [](SequenceImage& im, const TruthRow& r) {
                    if (r.heading || r.altitude) im.navigation = ImageNav{r.heading, r.altitude};
                  });
  }
  seq.calibration = ReadCalibrationYaml(dir / "calibration.yaml");
  if (!meta.is_null()) {
    seq.utm_zone = meta.value("utm_zone", "");
    if (meta.contains("origin_m") && meta["origin_m"].size() == 2) {
      seq.origin_m = {meta["origin_m"][0].get<double>(), meta["origin_m"][1].get<double>()};
    }
    if (!meta.value("name", "").empty()) seq.name = meta.value("name", "");
  }
  return seq;
}

}  // namespace underloc::datasets
