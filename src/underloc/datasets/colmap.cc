#include "underloc/datasets/colmap.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/safe_path.h"
#include "underloc/datasets/csv.h"

namespace underloc::datasets {
namespace fs = std::filesystem;

fs::path FindColmapModel(const fs::path& dir) {
  for (const fs::path& d : {dir, dir / "sparse" / "0", dir / "sparse"}) {
    if (fs::is_regular_file(d / "cameras.txt") && fs::is_regular_file(d / "images.txt")) return d;
  }
  return {};
}

namespace {
struct Lines {
  std::vector<std::pair<std::size_t, std::string>> lines;  // (line number, text), comments dropped
};
// Keeps empty lines: in images.txt the POINTS2D line of an image may be empty.
Lines ReadLines(const fs::path& p, bool keep_empty) {
  std::istringstream in(ReadFileToString(p));
  Lines out;
  std::string line;
  for (std::size_t n = 1; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (!line.empty() && line[0] == '#') continue;
    if (!keep_empty && Trim(line).empty()) continue;
    out.lines.emplace_back(n, line);
  }
  return out;
}

std::optional<PinholeCalibration> ToPinhole(const std::string& model, int w, int h,
                                            const std::vector<double>& p) {
  PinholeCalibration k;
  k.width = w;
  k.height = h;
  if (model == "SIMPLE_PINHOLE" && p.size() == 3) {
    k.fx = k.fy = p[0];
    k.cx = p[1];
    k.cy = p[2];
  } else if (model == "PINHOLE" && p.size() == 4) {
    k.fx = p[0], k.fy = p[1], k.cx = p[2], k.cy = p[3];
  } else if (model == "SIMPLE_RADIAL" && p.size() == 4) {
    k.fx = k.fy = p[0], k.cx = p[1], k.cy = p[2], k.k1 = p[3];
  } else if (model == "RADIAL" && p.size() == 5) {
    k.fx = k.fy = p[0], k.cx = p[1], k.cy = p[2], k.k1 = p[3], k.k2 = p[4];
  } else if (model == "OPENCV" && p.size() == 8) {
    k.fx = p[0], k.fy = p[1], k.cx = p[2], k.cy = p[3];
    k.k1 = p[4], k.k2 = p[5], k.p1 = p[6], k.p2 = p[7];
  } else {
    return std::nullopt;
  }
  // COLMAP puts the centre of the top-left pixel at (0.5, 0.5); UnderLoc at (0, 0).
  k.cx -= 0.5;
  k.cy -= 0.5;
  return k;
}
}  // namespace

Sequence ReadColmapText(const fs::path& dir_in, const ColmapOptions& options) {
  const fs::path model = FindColmapModel(fs::absolute(dir_in));
  if (model.empty()) {
    throw Error(dir_in.string() + ": no COLMAP text model (cameras.txt + images.txt) in it, " +
                "sparse/0 or sparse");
  }
  std::map<long long, std::optional<PinholeCalibration>> cameras;
  std::map<long long, std::string> camera_models;
  for (const auto& [n, line] : ReadLines(model / "cameras.txt", false).lines) {
    const auto f = SplitWhitespace(line);
    const std::string where = (model / "cameras.txt").string() + ":" + std::to_string(n);
    if (f.size() < 4) throw Error(where + ": expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...'");
    const auto id = ParseInt64(f[0]);
    const auto w = ParseInt64(f[2]);
    const auto h = ParseInt64(f[3]);
    if (!id || !w || !h) throw Error(where + ": bad camera id or size");
    std::vector<double> params;
    for (std::size_t i = 4; i < f.size(); ++i) {
      const auto v = ParseFiniteDouble(f[i]);
      if (!v) throw Error(where + ": parameter '" + f[i] + "' is not a number");
      params.push_back(*v);
    }
    cameras[*id] = ToPinhole(f[1], static_cast<int>(*w), static_cast<int>(*h), params);
    camera_models[*id] = f[1];
  }
  Sequence seq;
  seq.format = "colmap";
  seq.root = model;
  seq.name = fs::absolute(dir_in).filename().string();
  const fs::path images_file = model / "images.txt";
  const auto lines = ReadLines(images_file, true).lines;
  std::vector<long long> cam_of_image;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const auto& [n, line] = lines[i];
    if (Trim(line).empty()) continue;  // tolerate blank lines between records
    const auto f = SplitWhitespace(line);
    const std::string where = images_file.string() + ":" + std::to_string(n);
    if (f.size() < 10) {
      throw Error(where + ": expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'");
    }
    double v[7];
    for (int j = 0; j < 7; ++j) {
      const auto x = ParseFiniteDouble(f[1 + j]);
      if (!x) throw Error(where + ": pose value '" + f[1 + j] + "' is not a number");
      v[j] = *x;
    }
    const auto cam = ParseInt64(f[8]);
    if (!cam || !cameras.count(*cam)) throw Error(where + ": unknown camera id '" + f[8] + "'");
    // Names may contain spaces: the rest of the line.
    std::string name = f[9];
    for (std::size_t j = 10; j < f.size(); ++j) name += " " + f[j];
    RequireSafeName(name, PathShape::kSubfolders, where);
    double qw = v[0], qx = v[1], qy = v[2], qz = v[3];
    const double norm = std::sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
    if (norm < 1e-12) throw Error(where + ": zero quaternion");
    qw /= norm, qx /= norm, qy /= norm, qz /= norm;
    const double R[3][3] = {
        {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)},
        {2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)},
        {2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)}};
    const double t[3] = {v[4], v[5], v[6]};
    double c[3];
    for (int r = 0; r < 3; ++r) c[r] = -(R[0][r] * t[0] + R[1][r] * t[1] + R[2][r] * t[2]);
    SequenceImage im;
    im.name = name;
    im.source_row = n;
    im.position = Position{c[0], c[1], c[2]};
    // Camera-to-world rotation is Rᵀ: quaternion conjugate.
    im.orientation_xyzw = std::array<double, 4>{-qx, -qy, -qz, qw};
    seq.images.push_back(im);
    cam_of_image.push_back(*cam);
    ++i;  // skip the POINTS2D line (possibly empty)
  }
  if (seq.images.empty()) throw Error(images_file.string() + ": no images");
  fs::path root = options.images_dir;
  if (root.empty()) {
    root = model.parent_path().parent_path();
    for (const fs::path& cand : {model, model.parent_path(), model.parent_path().parent_path()}) {
      if (fs::exists(cand / seq.images.front().name)) {
        root = cand;
        break;
      }
    }
  }
  for (auto& im : seq.images) {
    im.path = fs::absolute(root / im.name);
    if (options.require_images_exist && !fs::exists(im.path)) {
      throw Error(images_file.string() + ":" + std::to_string(im.source_row) +
                  ": image does not exist: " + im.path.string());
    }
  }
  seq.calibration = cameras[cam_of_image.front()];
  if (!seq.calibration) {
    seq.warnings.push_back("camera model " + camera_models[cam_of_image.front()] +
                           " is not pinhole-like: no calibration");
  }
  if (std::any_of(cam_of_image.begin(), cam_of_image.end(),
                  [&](long long c) { return c != cam_of_image.front(); })) {
    seq.warnings.push_back("several cameras in the model; calibration is the first image's");
  }
  std::sort(seq.images.begin(), seq.images.end(),
            [](const SequenceImage& a, const SequenceImage& b) { return a.name < b.name; });
  return seq;
}

std::pair<Sequence, Sequence> SplitByPrefix(const Sequence& seq, const std::string& prefix) {
  Sequence a = seq, b = seq;
  a.images.clear();
  b.images.clear();
  for (const auto& im : seq.images) (im.name.rfind(prefix, 0) == 0 ? a : b).images.push_back(im);
  return {a, b};
}

}  // namespace underloc::datasets
