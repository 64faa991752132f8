#pragma once
// The common in-memory form of every dataset UnderLoc reads: an ordered list of images with
// absolute paths, timestamps and (optionally) positions, plus an optional pinhole calibration.
//
// Conventions: positions are metres in one planar frame per dataset (local, or UTM with the zone
// in `utm_zone`), x = east, y = north, z = up (SQUIDLE+ imports store z = −depth). Timestamps are
// integer nanoseconds (VSLAM-LAB's current layout); readers of second-based files round to ns.
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "underloc/eval/ground_truth.h"
#include "underloc/io/image.h"

namespace underloc::datasets {

// Pinhole camera with OpenCV's radial-tangential distortion: the one type of io/image.h, which
// preprocessing uses to undistort.
using PinholeCalibration = ::underloc::PinholeCalibration;

struct Position {
  double x_m = 0.0;           // east (or model x)
  double y_m = 0.0;           // north (or model y)
  std::optional<double> z_m;  // up (or model z)
};

struct SequenceImage {
  std::filesystem::path path;  // absolute path of the image file
  std::string name;            // identifier, unique in the sequence (relative path or file name)
  std::optional<std::int64_t> timestamp_ns;
  std::optional<Position> position;
  std::optional<std::array<double, 4>> orientation_xyzw;  // camera-to-world quaternion
  std::optional<double> depth_m;                          // below the sea surface, positive down
  std::optional<double> altitude_m;                       // above the seabed
  std::size_t source_row = 0;  // row/line in the source file (0 = unknown), for messages
  // Vehicle attitude from navigation, radians: heading clockwise from north (yaw), pitch
  // positive nose up, roll positive starboard down (SQUIDLE+ `pose.data.heading/pitch/roll`).
  std::optional<double> heading_rad = std::nullopt, pitch_rad = std::nullopt,
                        roll_rad = std::nullopt;
  std::string source = {};  // where the image came from (export URL or path), if known
  // The vehicle's own navigation when the dataset has it apart from the ground truth (VSLAM-LAB
  // nav.csv, e.g. the simulator's noisy compass): what a survey knows at query time.
  std::optional<ImageNav> navigation = std::nullopt;
  // Heading and altitude for navigation-normalised views: `navigation`'s, each completed by the
  // ground truth's heading_rad / altitude_m; nullopt when there is neither.
  std::optional<ImageNav> Nav() const;
};

struct Sequence {
  std::string name;            // dataset name (folder name by default)
  std::filesystem::path root;  // folder the sequence was read from
  std::string format;          // "vslamlab", "vslamlab-legacy", "squidle", "vpr-folder", ...
  std::vector<SequenceImage> images;
  std::optional<PinholeCalibration> calibration;
  std::string utm_zone;  // e.g. "52N" when positions are UTM; empty otherwise
  std::array<double, 2> origin_m = {0.0, 0.0};  // subtracted from UTM east/north (import option)
  std::vector<std::string> warnings;            // non-fatal problems found while reading
  // Positions and navigation only: the image files are not there (yet). Methods that need
  // pixels cannot run on it; ground truth, the random guesser and planning can.
  bool positions_only = false;

  std::size_t NumWithPosition() const;
  // Planar positions of the images that have one, and the indices of those images.
  std::vector<eval::Point2> PlanarPositions(
      std::vector<std::size_t>* image_indices = nullptr) const;
};

// For each image timestamp the index of the ground-truth timestamp (sorted or not) that is
// nearest, or −1 when none is within tolerance_ns (0 = exact match only).
std::vector<int> AssociateByTimestamp(const std::vector<std::int64_t>& image_ns,
                                      const std::vector<std::int64_t>& truth_ns,
                                      std::int64_t tolerance_ns);

// How WriteSequence places image files into rgb_0/.
enum class ImageCopyMode { kCopy, kSymlink, kHardlink };
// "copy" | "symlink" | "hardlink"; Parse throws OptionError for any other name.
ImageCopyMode ParseImageCopyMode(const std::string& name);
std::string ImageCopyModeName(ImageCopyMode mode);

struct WriteSequenceOptions {
  ImageCopyMode copy_mode = ImageCopyMode::kCopy;  // how images reach rgb_0/
  bool undistort = false;    // remove lens distortion with the calibration first (re-encodes;
                             // same K, distortion written as zero); needs a calibration
  int crop_px = 0;           // pixels cut from every side before resizing (re-encodes the image)
  int max_long_side_px = 0;  // > 0: downscale so the long side is at most this (re-encodes)
  bool overwrite = false;    // allow writing into a non-empty folder
  // Write rgb.csv / groundtruth.csv / underloc_sequence.json only, listing every image at the
  // place in rgb_0/ a later download puts it (also implied by Sequence::positions_only).
  bool positions_only = false;
  void Check() const;
};

// Writes the current VSLAM-LAB layout into `out_dir`: rgb_0/<image files>, rgb.csv
// (`ts_rgb_0 (ns),path_rgb_0`), groundtruth.csv (`ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw`, plus
// `depth (m),altitude (m)` when any image has them and `heading (rad),pitch (rad),roll (rad)` when
// any image has an attitude; rows only for images with a position; a missing orientation is
// written as identity) and calibration.yaml (YAML 1.2 `cameras:` list) when the
// sequence has a calibration, and underloc_sequence.json (format, UTM zone, origin, source).
// Image processing order: undistort, crop, downscale; the calibration is updated to match.
// Images without a timestamp get their index in ns. File names are made unique. Returns the
// sequence as it now lies in out_dir (paths point at the copies).
Sequence WriteSequence(const Sequence& seq, const std::filesystem::path& out_dir,
                       const WriteSequenceOptions& options = {});

}  // namespace underloc::datasets
