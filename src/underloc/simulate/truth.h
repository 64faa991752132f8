#pragma once
// Reading back the simulator's ground truth (truth/manifest.json, truth/homographies.json).
//
//   SurveyTruth t = LoadSurveyTruth("out/site");
//   for (const TruthImage& im : t.images) { im.name; im.position_m; im.H_map_to_image; }
//   cv::Matx33d H = TrueHomography(t, "visit_2/rgb_0/000010.jpg", "visit_1/rgb_0/000004.jpg");
//   cv::Mat changed = TrueChangeMaskInImage(t, "visit_2/rgb_0/000010.jpg", 2);
//
// Image names are the keys of homographies.json: "visit_<v>/rgb_0/<file>", relative to the survey
// folder. Functions taking a name also accept a path to the image file (absolute or relative to the
// current folder) inside the survey folder.
//
// Pixel frame of all truth: UNDISTORTED pixels, the ideal pinhole image of K. H_map_to_image,
// TrueHomography, TrueChangeMaskInImage and TrueLabelsInImage describe an image after
// cv::undistort(image, K, distortion, K), which is what UnderLoc's preprocessing makes of it with
// the sequence's calibration.yaml. A survey simulated with lens distortion (camera.k1 .. k3) writes
// distorted image files; without distortion the image files are already in this frame.
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace underloc::simulate {

struct TruthImage {
  int visit = 0;               // 1-based visit
  int index = 0;               // 0-based index within the visit (order of rgb.csv)
  std::string name;            // "visit_<v>/rgb_0/<file>"
  std::filesystem::path path;  // root / name
  std::int64_t ts_ns = 0;      // timestamp [ns]
  cv::Point2d position_m;      // true camera centre x, y (world, metres)
  double altitude_m = 0;       // true altitude above the seafloor
  double heading_deg = 0;      // image-up compass heading
  cv::Point2d nav_position_m;  // noisy navigation x, y
  cv::Matx33d H_map_to_image;  // map pixel -> image pixel (exact; third coordinate = depth)
};

struct TruthVisit {
  int visit = 0;
  std::filesystem::path folder;       // root / "visit_<v>"
  std::filesystem::path change_mask;  // 8-bit PNG in map pixels, 255 = changed since visit 1
  std::filesystem::path labels;       // 8-bit PNG in map pixels, Label values (seafloor.h)
  std::filesystem::path objects;      // 16-bit PNG in map pixels, object ids (empty: not written)
};

struct SurveyTruth {
  std::filesystem::path root;
  cv::Matx33d metres_to_map;  // world metres (x, y, 1) -> map pixel
  double metres_per_px = 0;
  cv::Size map_size;
  cv::Size image_size;
  cv::Matx33d K;                   // camera intrinsics (all images)
  cv::Vec<double, 5> distortion;   // lens distortion of the image files, OpenCV k1 k2 p1 p2 k3
  std::vector<TruthVisit> visits;  // visits[v - 1]
  std::vector<TruthImage> images;  // sorted by visit, then index
  nlohmann::json manifest;         // truth/manifest.json as written

  // Image by name or path; throws underloc::Error naming it when unknown.
  const TruthImage& Image(const std::string& name_or_path) const;
  // Images of one visit, in order.
  std::vector<const TruthImage*> VisitImages(int visit) const;

  std::map<std::string, std::size_t> by_name;  // name -> index into images
  struct Cache;
  std::shared_ptr<Cache> cache;  // loaded masks (shared by copies; guarded by a mutex)
};

// Reads DIR/truth/manifest.json and DIR/truth/homographies.json; throws underloc::Error naming the
// file on a missing file, unknown schema or malformed entry.
SurveyTruth LoadSurveyTruth(const std::filesystem::path& dir);

// Applies H to a pixel (with the projective division).
cv::Point2d ApplyHomography(const cv::Matx33d& H, cv::Point2d p);

// Exact homography mapping a pixel of image_a to image_b: H_map_to_b * inverse(H_map_to_a),
// normalised to H(2,2) = 1.
cv::Matx33d TrueHomography(const SurveyTruth& truth, const std::string& image_a,
                           const std::string& image_b);

// The change mask of `visit` (seafloor changed between visit 1 and `visit`) seen in `image`:
// CV_8U of the image size, 255 = changed, nearest-neighbour warp of the map-pixel mask.
cv::Mat TrueChangeMaskInImage(const SurveyTruth& truth, const std::string& image, int visit);
// The class map (Label values) of `visit` seen in `image`, CV_8U of the image size.
cv::Mat TrueLabelsInImage(const SurveyTruth& truth, const std::string& image, int visit);
// The object ids of `visit` seen in `image`, CV_16U of the image size (0 = sand; an object keeps
// its id in every visit). Throws underloc::Error when the survey has no objects.png.
cv::Mat TrueObjectsInImage(const SurveyTruth& truth, const std::string& image, int visit);

}  // namespace underloc::simulate
