#include "underloc/datasets/sequence.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "underloc/core/atomic_file.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/safe_path.h"
#include "underloc/core/version.h"

namespace underloc::datasets {
namespace fs = std::filesystem;

namespace {
std::string Num(double v) {
  std::ostringstream ss;
  ss.precision(15);
  ss << v;
  return ss.str();
}
}  // namespace

std::optional<ImageNav> SequenceImage::Nav() const {
  ImageNav n = navigation.value_or(ImageNav{});
  if (!n.heading_rad) n.heading_rad = heading_rad;
  if (!n.altitude_m) n.altitude_m = altitude_m;
  if (!n.heading_rad && !n.altitude_m) return std::nullopt;
  return n;
}

std::size_t Sequence::NumWithPosition() const {
  std::size_t n = 0;
  for (const auto& im : images) n += im.position ? 1 : 0;
  return n;
}

std::vector<eval::Point2> Sequence::PlanarPositions(std::vector<std::size_t>* image_indices) const {
  std::vector<eval::Point2> out;
  if (image_indices) image_indices->clear();
  for (std::size_t i = 0; i < images.size(); ++i) {
    if (!images[i].position) continue;
    out.push_back({images[i].position->x_m, images[i].position->y_m});
    if (image_indices) image_indices->push_back(i);
  }
  return out;
}

std::vector<int> AssociateByTimestamp(const std::vector<std::int64_t>& image_ns,
                                      const std::vector<std::int64_t>& truth_ns,
                                      std::int64_t tolerance_ns) {
  std::vector<std::pair<std::int64_t, int>> sorted(truth_ns.size());
  for (std::size_t i = 0; i < truth_ns.size(); ++i) sorted[i] = {truth_ns[i], static_cast<int>(i)};
  std::sort(sorted.begin(), sorted.end());
  std::vector<int> out(image_ns.size(), -1);
  for (std::size_t i = 0; i < image_ns.size(); ++i) {
    const std::int64_t t = image_ns[i];
    auto it = std::lower_bound(sorted.begin(), sorted.end(),
                               std::make_pair(t, std::numeric_limits<int>::min()));
    // Distances in unsigned arithmetic: the difference of any two int64 values fits in uint64
    // (timestamps from a file may lie anywhere in the int64 range).
    std::uint64_t best = std::numeric_limits<std::uint64_t>::max();
    int best_idx = -1;
    for (auto cand : {it, it == sorted.begin() ? sorted.end() : std::prev(it)}) {
      if (cand == sorted.end()) continue;
      const auto a = static_cast<std::uint64_t>(cand->first), b = static_cast<std::uint64_t>(t);
      const std::uint64_t d = cand->first > t ? a - b : b - a;
      if (d < best) {
        best = d;
        best_idx = cand->second;
      }
    }
    if (best_idx >= 0 && tolerance_ns >= 0 && best <= static_cast<std::uint64_t>(tolerance_ns))
      out[i] = best_idx;
  }
  return out;
}

ImageCopyMode ParseImageCopyMode(const std::string& name) {
  if (name == "copy") return ImageCopyMode::kCopy;
  if (name == "symlink") return ImageCopyMode::kSymlink;
  if (name == "hardlink") return ImageCopyMode::kHardlink;
  throw OptionError("image placement must be copy, symlink or hardlink, got '" + name + "'");
}

std::string ImageCopyModeName(ImageCopyMode mode) {
  switch (mode) {
    case ImageCopyMode::kSymlink:
      return "symlink";
    case ImageCopyMode::kHardlink:
      return "hardlink";
    case ImageCopyMode::kCopy:
      break;
  }
  return "copy";
}

void WriteSequenceOptions::Check() const {
  if (crop_px < 0) throw OptionError("write sequence: crop_px must be >= 0");
  if (max_long_side_px < 0) throw OptionError("write sequence: max_long_side_px must be >= 0");
}

Sequence WriteSequence(const Sequence& seq, const fs::path& out_dir,
                       const WriteSequenceOptions& options) {
  options.Check();
  if (fs::exists(out_dir) && !fs::is_empty(out_dir) && !options.overwrite) {
    throw Error("output folder is not empty: " + out_dir.string() + " (use overwrite)");
  }
  // A symbolic link at rgb_0 would take every image write outside the output folder.
  const fs::path rgb_dir = SafeJoinForWriting(out_dir, "rgb_0", PathShape::kSubfolders);
  fs::create_directories(rgb_dir);
  Sequence out = seq;
  out.root = fs::absolute(out_dir);
  out.format = "vslamlab";
  const bool undistort = options.undistort && seq.calibration && seq.calibration->HasDistortion();
  if (options.undistort && !seq.calibration) {
    throw Error("write sequence: undistort requested but the sequence has no calibration");
  }
  const bool positions_only = options.positions_only || seq.positions_only;
  const bool reencode =
      !positions_only && (undistort || options.crop_px > 0 || options.max_long_side_px > 0);
  cv::Mat K, dist;
  if (undistort) {
    const PinholeCalibration& c = *seq.calibration;
    K = (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
    dist = (cv::Mat_<double>(1, 5) << c.k1, c.k2, c.p1, c.p2, c.k3);
  }
  std::optional<double> scale_used;
  std::set<std::string> used;
  bool any_depth = false;
  bool any_attitude = false;
  for (const auto& im : seq.images) {
    any_depth |= im.depth_m.has_value() || im.altitude_m.has_value();
    any_attitude |=
        im.heading_rad.has_value() || im.pitch_rad.has_value() || im.roll_rad.has_value();
  }

  std::string rgb = "ts_rgb_0 (ns),path_rgb_0\n";
  std::string gt = "ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw";
  if (any_depth) gt += ",depth (m),altitude (m)";
  if (any_attitude) gt += ",heading (rad),pitch (rad),roll (rad)";
  gt += "\n";
  auto optional_field = [](const std::optional<double>& v) {
    std::string f(1, ',');
    if (v) f.append(Num(*v));
    return f;
  };
  for (std::size_t i = 0; i < seq.images.size(); ++i) {
    const SequenceImage& im = seq.images[i];
    std::string file = im.path.filename().string();
    if (file.empty()) throw Error("write sequence: image " + std::to_string(i) + " has no path");
    if (const std::string why = UnsafePathReason(file, PathShape::kFlat); !why.empty())
      throw UnsafePathError("write sequence: image " + std::to_string(i) + ": " + why);
    if (used.count(file)) file = std::to_string(i) + "_" + file;
    used.insert(file);
    const fs::path dst = rgb_dir / file;
    if (positions_only) {
      // Nothing to place: the file arrives with a later download.
    } else if (reencode) {
      cv::Mat img = cv::imread(im.path.string(), cv::IMREAD_UNCHANGED);
      if (img.empty()) throw Error("cannot read image " + im.path.string());
      if (undistort) {
        cv::Mat u;
        cv::undistort(img, u, K, dist, K);
        img = u;
      }
      const int c = options.crop_px;
      if (2 * c >= img.cols || 2 * c >= img.rows) {
        throw Error("crop of " + std::to_string(c) + " px per side leaves nothing of " +
                    im.path.string());
      }
      img = img(cv::Rect(c, c, img.cols - 2 * c, img.rows - 2 * c)).clone();
      double s = 1.0;
      const int long_side = std::max(img.cols, img.rows);
      if (options.max_long_side_px > 0 && long_side > options.max_long_side_px) {
        s = static_cast<double>(options.max_long_side_px) / long_side;
        cv::resize(img, img,
                   cv::Size(std::max(1, static_cast<int>(std::lround(img.cols * s))),
                            std::max(1, static_cast<int>(std::lround(img.rows * s)))),
                   0, 0, cv::INTER_AREA);
      }
      if (!scale_used) scale_used = s;
      std::vector<uchar> buf;
      std::string ext = dst.extension().string();
      if (ext.empty()) ext = ".png";
      if (!cv::imencode(ext, img, buf)) throw Error("cannot encode image " + dst.string());
      WriteFileAtomic(dst, std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
    } else {
      std::error_code ec;
      fs::remove(dst, ec);
      switch (options.copy_mode) {
        case ImageCopyMode::kCopy:
          CopyFileAtomic(im.path, dst);
          break;
        case ImageCopyMode::kSymlink:
          fs::create_symlink(fs::absolute(im.path), dst, ec);
          break;
        case ImageCopyMode::kHardlink:
          fs::create_hard_link(im.path, dst, ec);
          break;
      }
      if (ec) {
        throw Error("cannot place image " + im.path.string() + " at " + dst.string() + ": " +
                    ec.message());
      }
    }
    const std::int64_t ts = im.timestamp_ns.value_or(static_cast<std::int64_t>(i));
    rgb += std::to_string(ts) + "," + CsvEscape("rgb_0/" + file) + "\n";
    if (im.position) {
      const auto q = im.orientation_xyzw.value_or(std::array<double, 4>{0, 0, 0, 1});
      gt += std::to_string(ts) + "," + Num(im.position->x_m) + "," + Num(im.position->y_m) + "," +
            Num(im.position->z_m.value_or(0.0)) + "," + Num(q[0]) + "," + Num(q[1]) + "," +
            Num(q[2]) + "," + Num(q[3]);
      if (any_depth) gt += optional_field(im.depth_m) + optional_field(im.altitude_m);
      if (any_attitude) {
        gt += optional_field(im.heading_rad) + optional_field(im.pitch_rad) +
              optional_field(im.roll_rad);
      }
      gt += "\n";
    }
    SequenceImage& o = out.images[i];
    o.path = fs::absolute(dst);
    o.name = "rgb_0/" + file;
    o.timestamp_ns = ts;
  }
  WriteFileAtomic(out_dir / "rgb.csv", rgb);
  WriteFileAtomic(out_dir / "groundtruth.csv", gt);
  if (out.calibration) {
    PinholeCalibration& k = *out.calibration;
    if (undistort) k.k1 = k.k2 = k.p1 = k.p2 = k.k3 = 0.0;
    if (reencode) {
      const double s = scale_used.value_or(1.0);
      k.cx = (k.cx - options.crop_px + 0.5) * s - 0.5;  // pixel centres at integers
      k.cy = (k.cy - options.crop_px + 0.5) * s - 0.5;
      k.fx *= s;
      k.fy *= s;
      if (k.width > 0) k.width = static_cast<int>(std::lround((k.width - 2 * options.crop_px) * s));
      if (k.height > 0) {
        k.height = static_cast<int>(std::lround((k.height - 2 * options.crop_px) * s));
      }
    }
    std::string y = "%YAML 1.2\n---\ncameras:\n  - cam_name: rgb_0\n    cam_type: rgb\n";
    y += "    cam_model: pinhole\n";
    y += "    focal_length: [" + Num(k.fx) + ", " + Num(k.fy) + "]\n";
    y += "    principal_point: [" + Num(k.cx) + ", " + Num(k.cy) + "]\n";
    y += "    distortion_type: radtan5\n";
    y += "    distortion_coefficients: [" + Num(k.k1) + ", " + Num(k.k2) + ", " + Num(k.p1) + ", " +
         Num(k.p2) + ", " + Num(k.k3) + "]\n";
    y += "    image_dimension: [" + std::to_string(k.width) + ", " + std::to_string(k.height) +
         "]\n";
    y += "    fps: " + Num(k.fps) + "\n";
    WriteFileAtomic(out_dir / "calibration.yaml", y);
  }
  nlohmann::json meta = {{"schema", "underloc.sequence/1"},
                         {"name", seq.name},
                         {"source_format", seq.format},
                         {"source_root", seq.root.string()},
                         {"utm_zone", seq.utm_zone},
                         {"origin_m", {seq.origin_m[0], seq.origin_m[1]}},
                         {"num_images", seq.images.size()},
                         {"num_with_position", seq.NumWithPosition()},
                         {"undistorted", undistort},
                         {"crop_px", options.crop_px},
                         {"max_long_side_px", options.max_long_side_px},
                         {"positions_only", positions_only},
                         {"written_by", "underloc " + Version() + " (git " + GitRevision() + ")"}};
  WriteJsonAtomic(out_dir / "underloc_sequence.json", meta);
  out.positions_only = positions_only;
  return out;
}

}  // namespace underloc::datasets
