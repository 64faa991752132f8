#pragma once
// Change-map images of a compared pair (paper Fig. 4), drawn over the database image:
//   intersection (both masks) green, query-only orange, database-only blue; the warped query
//   frame outlined in yellow; outside the overlap dimmed.
// And the warped-query overlay: the query warped into the database image blended over it, the
// query frame outline, and optionally keypoints (database keypoints blue circles, projected
// query keypoints orange crosses, the reprojection distance a yellow line), as in paper Fig. 4.
#include <filesystem>
#include <opencv2/core.hpp>
#include <vector>

#include "underloc/change/compare.h"
#include "underloc/change/regions.h"
#include "underloc/report/html.h"

namespace underloc::change {

// Colours (BGR) of the change map.
inline const cv::Vec3b kIntersectionBgr{0, 200, 0};  // green
inline const cv::Vec3b kQueryOnlyBgr{0, 140, 255};   // orange
inline const cv::Vec3b kDbOnlyBgr{255, 90, 0};       // blue
inline const cv::Vec3b kOutlineBgr{0, 230, 255};     // yellow

struct ChangeMapOptions {
  double alpha = 0.55;        // opacity of the mask colours over the image, [0, 1]
  double outside_dim = 0.4;   // brightness factor outside the overlap, [0, 1]
  int outline_px = 2;         // query frame outline thickness, 0 = none, 0..20
  bool overlap_only = false;  // colour masks only inside the overlap

  void Check() const;
};

// One correspondence of the pair (pixel-centre coordinates in each image).
struct KeypointPair {
  cv::Point2d query_px;
  cv::Point2d db_px;
};

cv::Mat RenderChangeMap(const cv::Mat& db_bgr, const ChangeResult& r,
                        const ChangeMapOptions& options = {});

cv::Mat RenderWarpOverlay(const cv::Mat& db_bgr, const ChangeResult& r,
                          const std::vector<KeypointPair>& keypoints = {},
                          const ChangeMapOptions& options = {});

// The default detector's change (ChangeResult::detected) in red over the database image, outside
// the overlap dimmed.
cv::Mat RenderDetectedChange(const cv::Mat& db_bgr, const ChangeResult& r,
                             const ChangeMapOptions& options = {});

// One compared pair as an HTML report shows it (report/html.h): both images, the warped query
// over the database image (opacity slider), the change map, the detected change, the region
// labels of `tracking` (visit 1, when given) and the main measures.
report::HtmlPair HtmlPairOf(const std::string& title, const cv::Mat& query_bgr,
                            const cv::Mat& db_bgr, const ChangeResult& r,
                            const TrackResult* tracking = nullptr,
                            const ChangeMapOptions& options = {});

// A class label map (CV_16U) in its class-table colours (unknown ids black).
cv::Mat RenderLabels(const cv::Mat& labels, const ClassTable& table);

}  // namespace underloc::change

namespace underloc::change {

// Writes the artefacts of one compared pair into `dir` (created), atomically:
//   change.json            ChangeResultToJson (+ "files": the images below)
//   change_map.png         RenderChangeMap over the database image
//   warp_overlay.png       RenderWarpOverlay (with `keypoints` when given)
//   query_mask_warped.png  db_mask.png  overlap.png  changed.png   (0/255)
//   ssim_map.png           local SSIM, 8-bit: 255 * max(0, ssim), 0 outside the overlap
//   labels_db.png  labels_query_warped.png  label_changed.png      (when both had label maps;
//                          class colours)
// Returns the JSON written.
nlohmann::json WriteChangeArtefacts(const std::filesystem::path& dir, const cv::Mat& db_bgr,
                                    const ChangeResult& r, const ChangeOptions& options,
                                    const std::vector<KeypointPair>& keypoints = {},
                                    const ChangeMapOptions& map_options = {});

}  // namespace underloc::change
