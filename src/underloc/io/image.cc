#include "underloc/io/image.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"

namespace underloc {
namespace fs = std::filesystem;

bool HasImageExtension(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".tif" || ext == ".tiff" ||
         ext == ".bmp" || ext == ".webp";
}

ImageListing ListImages(const fs::path& dir, const ListImagesOptions& options) {
  if (!fs::is_directory(dir)) throw Error("not a folder: " + dir.string());
  ImageListing out;
  const auto hidden = [](const fs::path& p) {
    const std::string name = p.filename().string();
    return !name.empty() && name[0] == '.';
  };
  const auto add = [&](const fs::directory_entry& e) {
    if (!e.is_regular_file() || hidden(e.path())) return;
    (HasImageExtension(e.path()) ? out.images : out.skipped).push_back(e.path());
  };
  if (options.recursive) {
    for (auto it =
             fs::recursive_directory_iterator(dir, fs::directory_options::follow_directory_symlink);
         it != fs::recursive_directory_iterator(); ++it) {
      if (it->is_directory() && hidden(it->path())) {
        it.disable_recursion_pending();
        continue;
      }
      add(*it);
    }
  } else {
    for (const auto& e : fs::directory_iterator(dir)) add(e);
  }
  std::sort(out.images.begin(), out.images.end());
  std::sort(out.skipped.begin(), out.skipped.end());
  if (out.images.empty() && !options.allow_empty)
    throw Error("no images (jpg/png/tif/bmp/webp) in folder: " + dir.string());
  return out;
}

namespace {
// Cheap truncation check for the two formats whose decoders silently accept truncated files.
void CheckNotTruncated(const fs::path& path, const std::string& bytes) {
  const auto u = [&](std::size_t i) { return static_cast<unsigned char>(bytes[i]); };
  if (bytes.size() >= 3 && u(0) == 0xFF && u(1) == 0xD8 && u(2) == 0xFF) {
    // JPEG: end-of-image marker FFD9 must appear near the end (trailing padding allowed).
    const std::size_t from = bytes.size() > 4096 ? bytes.size() - 4096 : 0;
    if (bytes.rfind("\xFF\xD9", std::string::npos) == std::string::npos ||
        bytes.rfind("\xFF\xD9") < from)
      throw Error("truncated JPEG (no end-of-image marker): " + path.string());
  } else if (bytes.size() >= 8 && bytes.compare(1, 3, "PNG") == 0) {
    if (bytes.find("IEND", bytes.size() > 64 ? bytes.size() - 64 : 0) == std::string::npos)
      throw Error("truncated PNG (no IEND chunk): " + path.string());
  }
}
}  // namespace

uint64_t Fnv1a64(std::string_view bytes) {
  uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ULL;
  return h;
}

uint64_t FileContentHash(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot read file: " + path.string());
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return Fnv1a64(bytes);
}

cv::Mat LoadImageBgr(const fs::path& path, uint64_t* content_hash) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw Error("image not found: " + path.string());
  const auto size = fs::file_size(path, ec);
  if (ec || size == 0) throw Error("empty image file (0 bytes): " + path.string());
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.size() != size) throw Error("cannot read image: " + path.string());
  if (content_hash) *content_hash = Fnv1a64(bytes);
  CheckNotTruncated(path, bytes);
  cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8U, bytes.data());
  cv::Mat img = cv::imdecode(buf, cv::IMREAD_COLOR);
  if (img.empty()) throw Error("cannot decode image (not an image or corrupt): " + path.string());
  return img;
}

namespace {
// PinholeCalibration::FromJson with the owner named in messages (nested: "preprocess.calibration").
PinholeCalibration CalibrationFromJson(const nlohmann::json& j, const std::string& owner) {
  const JsonFields f(j, owner);
  PinholeCalibration c;
  f.Get("fx", c.fx);
  f.Get("fy", c.fy);
  f.Get("cx", c.cx);
  f.Get("cy", c.cy);
  f.Get("k1", c.k1);
  f.Get("k2", c.k2);
  f.Get("p1", c.p1);
  f.Get("p2", c.p2);
  f.Get("k3", c.k3);
  f.Get("width", c.width);
  f.Get("height", c.height);
  f.Get("fps", c.fps);
  return c;
}
}  // namespace

nlohmann::json PinholeCalibration::ToJson() const {
  return {{"fx", fx}, {"fy", fy}, {"cx", cx}, {"cy", cy},       {"k1", k1},         {"k2", k2},
          {"p1", p1}, {"p2", p2}, {"k3", k3}, {"width", width}, {"height", height}, {"fps", fps}};
}

PinholeCalibration PinholeCalibration::FromJson(const nlohmann::json& j) {
  return CalibrationFromJson(j, "calibration");
}

void PreprocessOptions::Check() const {
  if (max_long_side < 16 || max_long_side > 16384)
    throw OptionError("preprocess.max_long_side must be in [16, 16384], got " +
                      std::to_string(max_long_side));
  if (max_short_side < 16 || max_short_side > max_long_side)
    throw OptionError("preprocess.max_short_side must be in [16, max_long_side], got " +
                      std::to_string(max_short_side));
  if (resize != "fit" && resize != "area")
    throw OptionError("preprocess.resize must be fit or area, got '" + resize + "'");
  if (contrast != "none" && contrast != "clahe" && contrast != "auto")
    throw OptionError("preprocess.contrast must be none, clahe or auto, got '" + contrast + "'");
  if (!(contrast_auto_below > 0)) throw OptionError("preprocess.contrast_auto_below must be > 0");
  const bool uses_clahe = ContrastMode() != "none";
  if (uses_clahe && !(clahe_clip > 0)) throw OptionError("preprocess.clahe_clip must be > 0");
  if (uses_clahe && (clahe_tiles < 1 || clahe_tiles > 64))
    throw OptionError("preprocess.clahe_tiles must be in [1, 64]");
  if (normalize != "none" && normalize != "nav" && normalize != "auto")
    throw OptionError("preprocess.normalize must be none, nav or auto, got '" + normalize + "'");
  if (!std::isfinite(normalize_altitude_m) || normalize_altitude_m > 10000)
    throw OptionError("preprocess.normalize_altitude_m must be finite and at most 10000 m");
  if (!std::isfinite(normalize_heading_offset_deg) || std::abs(normalize_heading_offset_deg) > 360)
    throw OptionError("preprocess.normalize_heading_offset_deg must be in [-360, 360]");
}

std::string PreprocessOptions::Tag() const {
  std::ostringstream s;
  s << resize << max_long_side << "x" << max_short_side << (allow_upscale ? "+up" : "");
  const std::string mode = ContrastMode();
  if (mode == "clahe") s << ",clahe" << clahe_clip << "/" << clahe_tiles;
  if (mode == "auto")
    s << ",contrast-auto<" << contrast_auto_below << ",clahe" << clahe_clip << "/" << clahe_tiles;
  if (calibration && calibration->HasDistortion()) s << ",undistort";
  if (normalize != "none") {
    s << ",view-" << normalize;
    if (normalize_altitude_m > 0) s << ",alt" << normalize_altitude_m;
    if (normalize_altitude_m < 0) s << ",noscale";
    if (normalize_heading_offset_deg != 0) s << ",mount" << normalize_heading_offset_deg;
    if (normalize_upright) s << ",upright";
  }
  return s.str();
}

nlohmann::json PreprocessOptions::ToJson() const {
  return {{"max_long_side", max_long_side},
          {"max_short_side", max_short_side},
          {"allow_upscale", allow_upscale},
          {"resize", resize},
          {"contrast", contrast},
          {"contrast_auto_below", contrast_auto_below},
          {"clahe", clahe},
          {"clahe_clip", clahe_clip},
          {"clahe_tiles", clahe_tiles},
          {"calibration", calibration ? calibration->ToJson() : nlohmann::json(nullptr)},
          {"normalize", normalize},
          {"normalize_altitude_m", normalize_altitude_m},
          {"normalize_heading_offset_deg", normalize_heading_offset_deg},
          {"normalize_upright", normalize_upright},
          {"undistort", calibration.has_value() && calibration->HasDistortion()},
          {"tag", Tag()}};
}

PreprocessOptions PreprocessOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "preprocess");
  PreprocessOptions o;
  f.Get("max_long_side", o.max_long_side);
  f.Get("max_short_side", o.max_short_side);
  f.Get("allow_upscale", o.allow_upscale);
  f.Get("resize", o.resize);
  f.Get("contrast", o.contrast);
  f.Get("contrast_auto_below", o.contrast_auto_below);
  f.Get("clahe", o.clahe);
  f.Get("clahe_clip", o.clahe_clip);
  f.Get("clahe_tiles", o.clahe_tiles);
  f.Get("normalize", o.normalize);
  f.Get("normalize_altitude_m", o.normalize_altitude_m);
  f.Get("normalize_heading_offset_deg", o.normalize_heading_offset_deg);
  f.Get("normalize_upright", o.normalize_upright);
  if (const nlohmann::json* c = f.Find("calibration"); c && !c->is_null())
    o.calibration = CalibrationFromJson(*c, f.Name("calibration"));
  o.Check();
  return o;
}

cv::Matx33d ImageFrame::OriginalToWorking() const {
  return {sx, 0, 0.5 * sx - 0.5, 0, sy, 0.5 * sy - 0.5, 0, 0, 1};
}
cv::Matx33d ImageFrame::WorkingToOriginal() const {
  return {1 / sx, 0, 0.5 / sx - 0.5, 0, 1 / sy, 0.5 / sy - 0.5, 0, 0, 1};
}

nlohmann::json ImageFrame::ToJson() const {
  return {{"orig_width", orig_width},
          {"orig_height", orig_height},
          {"work_width", work_width},
          {"work_height", work_height},
          {"sx", sx},
          {"sy", sy}};
}
ImageFrame ImageFrame::FromJson(const nlohmann::json& j) {
  ImageFrame f;
  f.orig_width = j.at("orig_width");
  f.orig_height = j.at("orig_height");
  f.work_width = j.at("work_width");
  f.work_height = j.at("work_height");
  f.sx = j.at("sx");
  f.sy = j.at("sy");
  return f;
}

cv::Matx33d NorthUpRotation(cv::Size size, double heading_rad, double scale) {
  const double c = std::cos(heading_rad) * scale, s = std::sin(heading_rad) * scale;
  const double cx = (size.width - 1) / 2.0, cy = (size.height - 1) / 2.0;
  // p' = S·R·(p − centre): R = [c −s; s c] turns image content clockwise on screen (y down).
  return {c, -s, -(c * cx - s * cy), s, c, -(s * cx + c * cy), 0, 0, 1};
}

namespace {

// Views are rescaled by at most this factor either way: an altitude far from the reference (or
// a wrong one) must not blow the canvas up or shrink the image to nothing.
constexpr double kMaxViewScale = 2.0;
// Keypoints are kept this far (px) from the edge of the working image inside the view, as SIFT
// keeps them from an image border.
constexpr int kViewEdgePx = 5;

// Turns `out` (the working image) into its navigation-normalised view.
void MakeView(PreparedImage& out, const ImageNav& nav, const PreprocessOptions& opt) {
  const bool rotate = nav.heading_rad.has_value() && std::isfinite(*nav.heading_rad);
  const bool rescale = opt.normalize_altitude_m > 0 && nav.altitude_m.has_value() &&
                       std::isfinite(*nav.altitude_m) && *nav.altitude_m > 0;
  if (!rotate && !rescale) return;
  const double heading =
      rotate ? *nav.heading_rad + opt.normalize_heading_offset_deg * (CV_PI / 180.0) : 0.0;
  const double scale = rescale ? std::clamp(*nav.altitude_m / opt.normalize_altitude_m,
                                            1 / kMaxViewScale, kMaxViewScale)
                               : 1.0;
  const cv::Size work = out.gray.size();
  cv::Matx33d m = NorthUpRotation(work, heading, scale);
  // The canvas: the bounding box of the working image's pixel area in the view.
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const cv::Point2d p :
       {cv::Point2d(-0.5, -0.5), cv::Point2d(work.width - 0.5, -0.5),
        cv::Point2d(-0.5, work.height - 0.5), cv::Point2d(work.width - 0.5, work.height - 0.5)}) {
    const double x = m(0, 0) * p.x + m(0, 1) * p.y + m(0, 2);
    const double y = m(1, 0) * p.x + m(1, 1) * p.y + m(1, 2);
    x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  }
  const cv::Size canvas(std::max(1, static_cast<int>(std::ceil(x1 - x0))),
                        std::max(1, static_cast<int>(std::ceil(y1 - y0))));
  // Pixel centres: the canvas pixel (0, 0) covers [x0, x0 + 1) x [y0, y0 + 1).
  m = cv::Matx33d(1, 0, -x0 - 0.5, 0, 1, -y0 - 0.5, 0, 0, 1) * m;
  const cv::Matx23d a(m(0, 0), m(0, 1), m(0, 2), m(1, 0), m(1, 1), m(1, 2));
  cv::Mat bgr, gray, mask;
  cv::warpAffine(out.bgr, bgr, a, canvas, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::warpAffine(out.gray, gray, a, canvas, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::warpAffine(cv::Mat(work, CV_8U, cv::Scalar(255)), mask, a, canvas, cv::INTER_NEAREST,
                 cv::BORDER_CONSTANT);
  // Outside the canvas counts as outside the image.
  cv::erode(
      mask, mask,
      cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * kViewEdgePx + 1, 2 * kViewEdgePx + 1)),
      cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  out.bgr = bgr;
  out.gray = gray;
  out.mask = mask;
  out.view_from_working = m;
  out.rotated = rotate;
  out.rescaled = rescale;
  out.upright = rotate && opt.normalize_upright;
}

}  // namespace

PreparedImage Preprocess(const cv::Mat& bgr_in, const PreprocessOptions& opt,
                         const std::optional<ImageNav>& nav) {
  if (bgr_in.empty()) throw Error("Preprocess: empty image");
  cv::Mat bgr = bgr_in;
  if (opt.calibration && opt.calibration->HasDistortion()) {
    const auto& c = *opt.calibration;
    const cv::Matx33d K(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
    const cv::Vec<double, 5> d(c.k1, c.k2, c.p1, c.p2, c.k3);
    cv::Mat und;
    cv::undistort(bgr, und, K, d, K);
    bgr = und;
  }
  PreparedImage out;
  const int w = bgr.cols, h = bgr.rows;
  const int lo = std::max(w, h), sh = std::min(w, h);
  int ww = w, wh = h;
  int interpolation = cv::INTER_LINEAR;
  if (opt.resize == "area") {
    const double area = static_cast<double>(opt.max_long_side) * opt.max_short_side;
    if (opt.allow_upscale || area < static_cast<double>(w) * h) {
      wh = std::max(1, static_cast<int>(std::sqrt(static_cast<double>(h) / w * area)));
      ww = std::max(1, static_cast<int>(area / wh));
    }
    interpolation = cv::INTER_LANCZOS4;
  } else {
    double s = std::min(static_cast<double>(opt.max_long_side) / lo,
                        static_cast<double>(opt.max_short_side) / sh);
    if (!opt.allow_upscale) s = std::min(s, 1.0);
    ww = std::max(1, static_cast<int>(std::lround(w * s)));
    wh = std::max(1, static_cast<int>(std::lround(h * s)));
    if (s < 1) interpolation = cv::INTER_AREA;
  }
  if (ww != w || wh != h) {
    cv::resize(bgr, out.bgr, cv::Size(ww, wh), 0, 0, interpolation);
  } else {
    out.bgr = bgr.clone();
  }
  out.frame = {w, h, ww, wh, static_cast<double>(ww) / w, static_cast<double>(wh) / h};
  cv::cvtColor(out.bgr, out.gray, cv::COLOR_BGR2GRAY);
  const std::string mode = opt.ContrastMode();
  bool apply = mode == "clahe";
  if (mode == "auto") {
    out.local_contrast = LocalContrast(out.gray);
    apply = out.local_contrast < opt.contrast_auto_below;
  }
  if (apply) {
    out.clahe_applied = true;
    auto clahe = cv::createCLAHE(opt.clahe_clip, cv::Size(opt.clahe_tiles, opt.clahe_tiles));
    cv::Mat eq;
    clahe->apply(out.gray, eq);
    out.gray = eq;
  }
  if (nav && opt.normalize != "none") MakeView(out, *nav, opt);
  return out;
}

PreparedImage ViewOf(const PreparedImage& working, const ImageNav& nav,
                     const PreprocessOptions& opt) {
  PreparedImage out = working;  // MakeView replaces the images, never writes into them
  if (!working.is_view() && opt.normalize != "none") MakeView(out, nav, opt);
  return out;
}

double LocalContrast(const cv::Mat& gray) {
  if (gray.empty()) return 0;
  cv::Mat small = gray;
  const double s = std::min(1.0, 320.0 / std::max(gray.cols, gray.rows));
  if (s < 1)
    cv::resize(gray, small,
               cv::Size(std::max(1, static_cast<int>(gray.cols * s)),
                        std::max(1, static_cast<int>(gray.rows * s))),
               0, 0, cv::INTER_AREA);
  cv::Mat f, blur;
  small.convertTo(f, CV_32F);
  cv::GaussianBlur(f, blur, cv::Size(0, 0), 2.0);
  return cv::norm(f, blur, cv::NORM_L2) / std::sqrt(static_cast<double>(f.total()));
}

}  // namespace underloc
