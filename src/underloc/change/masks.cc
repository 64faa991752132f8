#include "underloc/change/masks.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::change {
namespace fs = std::filesystem;

namespace {

std::string Trim(std::string s) {
  const auto not_space = [](unsigned char c) { return !std::isspace(c); };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') s = s.substr(1, s.size() - 2);
  return s;
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool quoted = false;
  for (char c : line) {
    if (c == '"') {
      quoted = !quoted;
      cur += c;
    } else if (c == ',' && !quoted) {
      out.push_back(Trim(cur));
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(Trim(cur));
  return out;
}

int ParseInt(const std::string& s, const std::string& where) {
  try {
    std::size_t pos = 0;
    const long v = std::stol(s, &pos);
    if (pos != s.size()) throw std::invalid_argument(s);
    return static_cast<int>(v);
  } catch (const std::exception&) {
    throw Error(where + ": not an integer: '" + s + "'");
  }
}

bool ParseBool(const std::string& s, const std::string& where) {
  std::string l = s;
  std::transform(l.begin(), l.end(), l.begin(), [](unsigned char c) { return std::tolower(c); });
  if (l == "1" || l == "true" || l == "yes") return true;
  if (l == "0" || l == "false" || l == "no" || l.empty()) return false;
  throw Error(where + ": not a boolean: '" + s + "'");
}

cv::Vec3b Rgb(int r, int g, int b, const std::string& where) {
  for (int v : {r, g, b}) {
    if (v < 0 || v > 255)
      throw Error(where + ": colour component out of 0..255: " + std::to_string(v));
  }
  return cv::Vec3b(static_cast<uchar>(b), static_cast<uchar>(g), static_cast<uchar>(r));
}

ClassTable ReadClassTableCsv(const fs::path& path) {
  std::istringstream in(ReadFileToString(path));
  std::string line;
  std::vector<std::string> header;
  ClassTable table;
  bool have_background = false;
  int row = 0;
  while (std::getline(in, line)) {
    ++row;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (Trim(line).empty() || Trim(line)[0] == '#') continue;
    auto fields = SplitCsv(line);
    if (header.empty()) {
      header = fields;
      for (auto& h : header) {
        std::transform(h.begin(), h.end(), h.begin(),
                       [](unsigned char c) { return std::tolower(c); });
      }
      for (const char* need : {"id", "name", "r", "g", "b"}) {
        if (std::find(header.begin(), header.end(), need) == header.end()) {
          throw Error(path.string() + ": class table header lacks column '" + need +
                      "' (expected id,name,r,g,b[,background])");
        }
      }
      continue;
    }
    const std::string where = path.string() + " row " + std::to_string(row);
    if (fields.size() != header.size()) {
      throw Error(where + ": " + std::to_string(fields.size()) + " fields, header has " +
                  std::to_string(header.size()));
    }
    auto col = [&](const char* name) -> const std::string* {
      auto it = std::find(header.begin(), header.end(), name);
      return it == header.end() ? nullptr : &fields[it - header.begin()];
    };
    ClassInfo c;
    c.id = ParseInt(*col("id"), where + " column id");
    c.name = *col("name");
    c.colour_bgr =
        Rgb(ParseInt(*col("r"), where + " column r"), ParseInt(*col("g"), where + " column g"),
            ParseInt(*col("b"), where + " column b"), where);
    if (const std::string* bg = col("background");
        bg && ParseBool(*bg, where + " column background")) {
      if (have_background) throw Error(where + ": a second class is marked background");
      table.background_id = c.id;
      have_background = true;
    }
    table.classes.push_back(c);
  }
  if (header.empty()) throw Error(path.string() + ": empty class table");
  table.Validate(path.string());
  return table;
}

ClassTable ReadClassTableYaml(const fs::path& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path.string());
  } catch (const YAML::Exception& e) {
    throw Error(path.string() + ": invalid YAML: " + e.what());
  }
  const YAML::Node list = root["classes"];
  if (!list || !list.IsSequence()) throw Error(path.string() + ": needs a 'classes:' list");
  ClassTable table;
  bool have_background = false;
  try {
    for (std::size_t i = 0; i < list.size(); ++i) {
      const YAML::Node n = list[i];
      const std::string where = path.string() + " classes[" + std::to_string(i) + "]";
      if (!n["id"] || !n["name"]) throw Error(where + ": needs keys 'id' and 'name'");
      ClassInfo c;
      c.id = n["id"].as<int>();
      c.name = n["name"].as<std::string>();
      if (const YAML::Node col = n["colour"] ? n["colour"] : n["color"]; col) {
        if (!col.IsSequence() || col.size() != 3) throw Error(where + ": colour must be [r, g, b]");
        c.colour_bgr = Rgb(col[0].as<int>(), col[1].as<int>(), col[2].as<int>(), where);
      }
      if (n["background"] && n["background"].as<bool>()) {
        if (have_background) throw Error(where + ": a second class is marked background");
        table.background_id = c.id;
        have_background = true;
      }
      table.classes.push_back(c);
    }
  } catch (const YAML::Exception& e) {
    throw Error(path.string() + ": bad class entry: " + e.what());
  }
  table.Validate(path.string());
  return table;
}

void CheckSingleChannel(const cv::Mat& m, const std::string& what, const char* kind) {
  if (m.channels() != 1) {
    throw Error(what + ": " + kind + " mask must have 1 channel, has " +
                std::to_string(m.channels()));
  }
}

}  // namespace

int ClassTable::IndexOf(int id) const {
  for (std::size_t i = 0; i < classes.size(); ++i) {
    if (classes[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

int ClassTable::IndexOfColour(const cv::Vec3b& colour_bgr) const {
  for (std::size_t i = 0; i < classes.size(); ++i) {
    if (classes[i].colour_bgr == colour_bgr) return static_cast<int>(i);
  }
  return -1;
}

void ClassTable::Validate(const std::string& origin) const {
  if (classes.empty()) throw Error(origin + ": class table has no classes");
  std::set<int> ids;
  for (const auto& c : classes) {
    if (c.id < 0 || c.id > 65535) {
      throw Error(origin + ": class id " + std::to_string(c.id) + " outside 0..65535");
    }
    if (!ids.insert(c.id).second) {
      throw Error(origin + ": duplicate class id " + std::to_string(c.id));
    }
  }
  if (IndexOf(background_id) < 0) {
    throw Error(origin + ": background class id " + std::to_string(background_id) +
                " is not in the table (mark one class background, or define id 0)");
  }
}

ClassTable ReadClassTable(const fs::path& path) {
  if (!fs::exists(path)) throw Error("class table not found: " + path.string());
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext == ".yaml" || ext == ".yml") return ReadClassTableYaml(path);
  if (ext == ".csv") return ReadClassTableCsv(path);
  throw Error(path.string() + ": class table must be .csv or .yaml/.yml");
}

MaskKind ParseMaskKind(const std::string& name) {
  if (name == "binary") return MaskKind::kBinary;
  if (name == "instance" || name == "instances") return MaskKind::kInstance;
  if (name == "labels" || name == "label") return MaskKind::kLabels;
  throw OptionError("mask kind '" + name + "' unknown; allowed: binary, instance, labels");
}

std::string MaskKindName(MaskKind kind) {
  switch (kind) {
    case MaskKind::kBinary:
      return "binary";
    case MaskKind::kInstance:
      return "instance";
    case MaskKind::kLabels:
      return "labels";
  }
  return "?";
}

ImageMasks MasksFromBinary(const cv::Mat& binary, const std::string& what) {
  if (binary.empty()) throw Error(what + ": empty mask");
  CheckSingleChannel(binary, what, "binary");
  if (binary.depth() != CV_8U) {
    throw Error(what + ": binary mask must be 8-bit (found depth " +
                std::to_string(binary.depth()) + "); use --mask-kind instance for 16-bit id maps");
  }
  ImageMasks m;
  m.merged = (binary != 0);
  m.source = "binary";
  return m;
}

ImageMasks MasksFromInstances(const cv::Mat& ids, const std::string& what) {
  if (ids.empty()) throw Error(what + ": empty mask");
  CheckSingleChannel(ids, what, "instance");
  if (ids.depth() != CV_8U && ids.depth() != CV_16U) {
    throw Error(what + ": instance mask must be 8- or 16-bit unsigned (found depth " +
                std::to_string(ids.depth()) + ")");
  }
  ImageMasks m;
  ids.convertTo(m.instances, CV_16U);
  m.merged = (m.instances != 0);
  m.source = "instance";
  return m;
}

ImageMasks MasksFromLabels(const cv::Mat& labels, const ClassTable& table,
                           const std::string& what) {
  if (labels.empty()) throw Error(what + ": empty label map");
  ImageMasks m;
  if (labels.channels() == 3 || labels.channels() == 4) {
    if (labels.depth() != CV_8U) throw Error(what + ": colour label map must be 8-bit");
    m.labels.create(labels.size(), CV_16U);
    cv::Vec3b last_colour;
    int last_index = -1;
    for (int y = 0; y < labels.rows; ++y) {
      const uchar* src = labels.ptr<uchar>(y);
      auto* dst = m.labels.ptr<uint16_t>(y);
      for (int x = 0; x < labels.cols; ++x) {
        const cv::Vec3b c(src[x * labels.channels()], src[x * labels.channels() + 1],
                          src[x * labels.channels() + 2]);
        if (last_index < 0 || c != last_colour) {
          last_index = table.IndexOfColour(c);
          last_colour = c;
          if (last_index < 0) {
            throw Error(what + ": pixel (" + std::to_string(x) + ", " + std::to_string(y) +
                        ") has colour rgb(" + std::to_string(c[2]) + ", " + std::to_string(c[1]) +
                        ", " + std::to_string(c[0]) + ") which is not in the class table");
          }
        }
        dst[x] = static_cast<uint16_t>(table.classes[last_index].id);
      }
    }
  } else if (labels.channels() == 1) {
    if (labels.depth() != CV_8U && labels.depth() != CV_16U) {
      throw Error(what + ": label map must be 8- or 16-bit unsigned (found depth " +
                  std::to_string(labels.depth()) + ")");
    }
    labels.convertTo(m.labels, CV_16U);
    std::vector<char> known(65536, 0);
    for (const auto& c : table.classes) known[c.id] = 1;
    for (int y = 0; y < m.labels.rows; ++y) {
      const auto* p = m.labels.ptr<uint16_t>(y);
      for (int x = 0; x < m.labels.cols; ++x) {
        if (!known[p[x]]) {
          throw Error(what + ": pixel (" + std::to_string(x) + ", " + std::to_string(y) +
                      ") has class id " + std::to_string(p[x]) +
                      " which is not in the class table");
        }
      }
    }
  } else {
    throw Error(what + ": label map must have 1 (ids) or 3 (colours) channels, has " +
                std::to_string(labels.channels()));
  }
  m.merged = (m.labels != table.background_id);
  m.class_table = table;
  m.source = "labels";
  return m;
}

ImageMasks ReadMaskFile(const fs::path& path, MaskKind kind, cv::Size expected_size,
                        const ClassTable* table) {
  if (!fs::exists(path)) throw Error("mask file not found: " + path.string());
  if (kind == MaskKind::kLabels && table == nullptr) {
    throw Error(path.string() + ": a label map needs a class table (--classes FILE)");
  }
  cv::Mat raw = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw Error("cannot read mask image: " + path.string());
  if (!expected_size.empty() && raw.size() != expected_size) {
    throw Error(path.string() + ": mask is " + std::to_string(raw.cols) + "x" +
                std::to_string(raw.rows) + " but its image is " +
                std::to_string(expected_size.width) + "x" + std::to_string(expected_size.height));
  }
  const std::string what = path.string();
  ImageMasks m;
  switch (kind) {
    case MaskKind::kBinary:
      m = MasksFromBinary(raw, what);
      break;
    case MaskKind::kInstance:
      m = MasksFromInstances(raw, what);
      break;
    case MaskKind::kLabels:
      m = MasksFromLabels(raw, *table, what);
      break;
  }
  m.source = "files:" + MaskKindName(kind);
  return m;
}

fs::path FindMaskByStem(const fs::path& dir, const fs::path& image_path) {
  if (!fs::is_directory(dir)) throw Error("mask folder not found: " + dir.string());
  const std::string stem = image_path.stem().string();
  std::vector<fs::path> found;
  for (const char* ext : {".png", ".tif", ".tiff", ".pgm", ".pbm", ".PNG", ".TIF", ".TIFF"}) {
    const fs::path p = dir / (stem + ext);
    if (fs::is_regular_file(p)) found.push_back(p);
  }
  // Case-insensitive file systems may report the same file twice.
  std::sort(found.begin(), found.end());
  found.erase(std::unique(found.begin(), found.end(),
                          [](const fs::path& a, const fs::path& b) {
                            std::error_code ec;
                            return fs::equivalent(a, b, ec);
                          }),
              found.end());
  if (found.empty()) {
    throw Error("no mask for image " + image_path.string() + ": expected " +
                (dir / (stem + ".png")).string() + " (or .tif/.tiff/.pgm)");
  }
  if (found.size() > 1) {
    std::string list;
    for (const auto& p : found) {
      list += ' ';
      list += p.string();
    }
    throw Error("several masks match image " + image_path.string() + ":" + list);
  }
  return found.front();
}

void WritePngAtomic(const fs::path& path, const cv::Mat& mask) {
  std::vector<uchar> buf;
  if (!cv::imencode(".png", mask, buf)) throw Error("cannot encode PNG for " + path.string());
  WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
}

int CountInstances(const cv::Mat& ids) {
  if (ids.empty()) return 0;
  CV_Assert(ids.type() == CV_16U);
  std::vector<char> seen(65536, 0);
  int n = 0;
  for (int y = 0; y < ids.rows; ++y) {
    const auto* p = ids.ptr<uint16_t>(y);
    for (int x = 0; x < ids.cols; ++x) {
      if (p[x] != 0 && !seen[p[x]]) {
        seen[p[x]] = 1;
        ++n;
      }
    }
  }
  return n;
}

}  // namespace underloc::change
