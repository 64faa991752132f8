#pragma once
// Image listing, loading and preprocessing.
//
// Coordinate convention (project-wide): pixel centres at integer coordinates, the centre of the
// top-left pixel is (0, 0). Resizing by per-axis factors (sx, sy) maps an original coordinate u to
// the working image as u_w = (u + 0.5) * s - 0.5 (the convention cv::resize uses), see
// ImageFrame::ToOriginal / ToWorking.
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace underloc {

// True for file names with an image extension UnderLoc reads (jpg, jpeg, png, tif, tiff, bmp,
// webp).
bool HasImageExtension(const std::filesystem::path& p);

struct ImageListing {
  std::vector<std::filesystem::path> images;   // sorted by path
  std::vector<std::filesystem::path> skipped;  // non-image files found (reported, not fatal)
};
struct ListImagesOptions {
  bool recursive = false;    // also every sub-folder (symlinked folders followed)
  bool allow_empty = false;  // a folder without images gives an empty listing instead of Error
};
// Lists the image files (HasImageExtension) inside `dir`, the one project-wide image lister.
// Names starting with '.' (hidden files and, when recursive, hidden folders) are left out.
// Throws Error when `dir` is not a folder or, unless allow_empty, holds no image at all.
ImageListing ListImages(const std::filesystem::path& dir, const ListImagesOptions& options = {});

// 64-bit FNV-1a of bytes: content hashes (identical-image detection) and stable file names.
uint64_t Fnv1a64(std::string_view bytes);
// FNV-1a of a file's bytes; throws Error naming the file when it cannot be read.
uint64_t FileContentHash(const std::filesystem::path& path);

// Loads an image as 8-bit BGR. Throws Error naming the file when it is missing, empty (zero bytes),
// truncated (JPEG without end marker, PNG without IEND) or cannot be decoded. When `content_hash`
// is given it receives Fnv1a64 of the file's bytes (read once for both).
cv::Mat LoadImageBgr(const std::filesystem::path& path, uint64_t* content_hash = nullptr);

// Pinhole calibration with OpenCV's distortion model (k1, k2, p1, p2, k3), in original pixels.
struct PinholeCalibration {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
  int width = 0, height = 0;  // image size, px (0 = unknown)
  double fps = 0.0;           // frame rate (0 = unknown)
  bool HasDistortion() const { return k1 != 0 || k2 != 0 || p1 != 0 || p2 != 0 || k3 != 0; }
  // {fx, fy, cx, cy, k1, k2, p1, p2, k3, width, height, fps}.
  nlohmann::json ToJson() const;
  // Inverse of ToJson: missing keys keep the defaults (0), a key of the wrong type throws Error
  // naming "calibration.<key>", unknown keys are ignored.
  static PinholeCalibration FromJson(const nlohmann::json& j);
  bool operator==(const PinholeCalibration&) const = default;
};

// Navigation of one image, what a navigation-normalised view needs (PreprocessOptions::normalize).
struct ImageNav {
  // Compass heading of the vehicle, radians clockwise from north. The image's "up" direction
  // points along heading + PreprocessOptions::normalize_heading_offset_deg.
  std::optional<double> heading_rad;
  std::optional<double> altitude_m;  // camera above the seabed, metres
  bool operator==(const ImageNav&) const = default;
};

struct PreprocessOptions {
  int max_long_side = 640;     // working image fits in max_long_side x max_short_side (aspect kept)
  int max_short_side = 480;    //
  bool allow_upscale = false;  // smaller images are used as they are unless true
  // "fit": scale (aspect kept) to fit max_long_side x max_short_side, INTER_AREA when shrinking;
  // "area": keep the pixel area of max_long_side x max_short_side at the image's own aspect
  // (height int(sqrt(h/w·A)), width int(A/height); the authors' SQUIDLE+ import), Lanczos.
  std::string resize = "fit";
  // Contrast normalisation of the grey image the features see: "none", "clahe" (contrast-limited
  // adaptive histogram equalisation) or "auto" (CLAHE only on images whose local contrast,
  // LocalContrast, is below contrast_auto_below grey levels). `clahe` = true is the older
  // spelling of contrast "clahe" and wins over `contrast`.
  std::string contrast = "none";
  double contrast_auto_below = 6.0;  // auto: grey levels (> 0)
  bool clahe = false;
  double clahe_clip = 2.0;                        // CLAHE clip limit (> 0)
  int clahe_tiles = 8;                            // CLAHE tile grid (tiles per side, >= 1)
  std::optional<PinholeCalibration> calibration;  // undistort first when set and distorted
  // Navigation-normalised views: "nav" rotates every working image with a heading to north-up
  // and rescales it by altitude to the common altitude below before features are extracted;
  // "auto" is resolved by the index to "nav" when its database has headings, else "none";
  // "none" leaves images as they are. Images without a heading (or altitude) are not rotated
  // (or rescaled). Keypoints are mapped back to the working image, so every output stays in
  // original pixels. Rescaling assumes database and queries share the camera's field of view.
  std::string normalize = "none";
  // Altitude the views are rescaled to (m): a view pixel then covers what a working pixel covers
  // from this altitude. 0: the database's median altitude, resolved when the index is built;
  // < 0: views are rotated only.
  double normalize_altitude_m = 0;
  // Image-up direction minus the vehicle heading (camera mount yaw), degrees clockwise.
  double normalize_heading_offset_deg = 0;
  // North-up views are described by upright SIFT (orientation fixed to the image's up): more
  // distinctive than rotation-invariant descriptors when the heading is known to a few degrees.
  bool normalize_upright = true;

  // "clahe" when clahe is set, else contrast.
  std::string ContrastMode() const { return clahe ? "clahe" : contrast; }
  void Check() const;
  // Stable text tag of every setting that changes pixels; stored in artefacts so mixing is refused.
  std::string Tag() const;
  // Every field ("calibration": the full PinholeCalibration or null), plus the derived keys
  // "undistort" (a calibration with distortion is set) and "tag" for readers of artefacts.
  nlohmann::json ToJson() const;
  // Inverse of ToJson, FromJson(o.ToJson()) == o: missing keys keep the in-class defaults, a key
  // of the wrong type throws Error naming "preprocess.<key>", unknown keys and the derived
  // "undistort" and "tag" are ignored (JSON with "undistort" true but no "calibration" gives
  // options without one, whose Tag() then differs from the stored "tag"); OptionError when
  // Check() refuses the values.
  static PreprocessOptions FromJson(const nlohmann::json& j);
  bool operator==(const PreprocessOptions&) const = default;
};

// Geometry of the working image relative to the original.
struct ImageFrame {
  int orig_width = 0, orig_height = 0;
  int work_width = 0, work_height = 0;
  double sx = 1.0, sy = 1.0;  // work / orig, per axis

  cv::Point2d ToOriginal(cv::Point2d w) const {
    return {(w.x + 0.5) / sx - 0.5, (w.y + 0.5) / sy - 0.5};
  }
  cv::Point2d ToWorking(cv::Point2d o) const {
    return {(o.x + 0.5) * sx - 0.5, (o.y + 0.5) * sy - 0.5};
  }
  // 3x3 affine matrix mapping original pixel coordinates to working ones (and its inverse).
  cv::Matx33d OriginalToWorking() const;
  cv::Matx33d WorkingToOriginal() const;
  nlohmann::json ToJson() const;
  static ImageFrame FromJson(const nlohmann::json& j);
};

// The image the features see. Without view normalisation bgr and gray are the working image
// (after undistortion / resize); with it they are the navigation-normalised view of the working
// image: view = view_from_working · working (a similarity), on a canvas that holds all of it,
// with `mask` marking the pixels the working image covers. Extractors report keypoints in the
// pixels of bgr/gray; features/features.h ExtractFeatures maps them back to working pixels.
struct PreparedImage {
  cv::Mat bgr;       // colour image the features see
  cv::Mat gray;      // grey image the features see (after CLAHE when applied)
  ImageFrame frame;  // working <-> original geometry
  cv::Matx33d view_from_working = cv::Matx33d::eye();
  cv::Mat mask;                // CV_8U, 255 where keypoints may be detected; empty = everywhere
  bool rotated = false;        // view rotated north-up by the heading
  bool rescaled = false;       // view rescaled by altitude
  bool upright = false;        // describe keypoints with the view's up as orientation (SIFT kinds)
  bool clahe_applied = false;  // CLAHE was applied to gray (contrast clahe, or auto and low)
  double local_contrast = 0;   // LocalContrast of the grey image before CLAHE (auto only)
  bool is_view() const { return rotated || rescaled; }
};

// Undistorts, resizes and (contrast) normalises one 8-bit BGR image; with `nav` and
// opt.normalize "nav" or "auto" also makes its navigation-normalised view.
PreparedImage Preprocess(const cv::Mat& bgr, const PreprocessOptions& opt,
                         const std::optional<ImageNav>& nav = std::nullopt);

// The navigation-normalised view of an image Preprocess made without navigation: the same as
// Preprocess(bgr, opt, nav) without preparing the working image again (e.g. one query tried at
// several headings). An image that is already a view is returned as it is.
PreparedImage ViewOf(const PreparedImage& working, const ImageNav& nav,
                     const PreprocessOptions& opt);

// The similarity from working pixels to the navigation-normalised view of a working image of
// `size`, before the translation onto the view's canvas: rotation about the image centre by
// `heading_rad` (+ the mount offset) so that north is up, scale `scale`. In image coordinates
// (y down), content is turned clockwise by the heading.
cv::Matx33d NorthUpRotation(cv::Size size, double heading_rad, double scale);

// Local contrast of an 8-bit grey image: the RMS difference, in grey levels, between the image
// and its Gaussian blur (sigma 2 px) on a copy shrunk to fit 320 px (not enlarged), so vignetting
// and uniform haze do not count, texture does.
double LocalContrast(const cv::Mat& gray);

}  // namespace underloc
