#pragma once
// Comparison of a registered query/database pair: the query (image and masks) is warped into the
// DATABASE image with H, then masks, class labels and pixels are compared.
//
// Conventions (owned here):
//  - H maps a query pixel (x, y, 1) to the database image (project-wide convention): apply, divide
//    by the third coordinate. Pixel centres are at integer coordinates.
//  - Masks, instance and label maps are warped with cv::warpPerspective, INTER_NEAREST,
//    BORDER_CONSTANT 0 (OpenCV samples the query at H^-1 (x, y) with pixel centres at integers and
//    rounds to the nearest pixel): an integer translation moves a mask exactly.
//  - The overlap is the set of database pixels whose nearest query pixel lies inside the query
//    frame (the warped query footprint). Pixels outside it are never "change".
//  - IoU = |A & B| / |A | B|. When both masks are empty the IoU is defined as 1.0 (nothing to
//    disagree about) and `both_empty` is set; it is never NaN.
//  - Class transitions: rows = database class (the reference visit), columns = query class.
//  - SSIM: Wang et al. 2004 with K1 0.01, K2 0.03, L 255, an 11x11 Gaussian window of sigma 1.5
//    (or a uniform window), computed as weighted statistics over the overlap pixels only
//    (normalised convolution: window pixels outside the overlap or the image carry no weight;
//    weighted population (co)variances). Inputs: grey (0.299 R + 0.587 G + 0.114 B) of the
//    warped query and the database image, after colour normalisation.
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "underloc/change/detect.h"
#include "underloc/change/masks.h"

namespace underloc::change {

struct SsimOptions {
  bool gaussian = true;          // Gaussian window (Wang et al.); false = uniform window
  int window_px = 11;            // window side, odd, 1..63
  double sigma_px = 1.5;         // Gaussian sigma, > 0 (ignored for the uniform window)
  double k1 = 0.01;              // C1 = (k1 L)^2, > 0
  double k2 = 0.03;              // C2 = (k2 L)^2, > 0
  double dynamic_range = 255.0;  // L, > 0

  void Check() const;
};

enum class ColourNorm {
  kNone,     // compare raw colours
  kMeanStd,  // per BGR channel, the warped query is rescaled to the database image's mean and
             // standard deviation over the overlap (removes a global colour cast / gain)
};
ColourNorm ParseColourNorm(const std::string& name);  // "none" | "mean_std"
std::string ColourNormName(ColourNorm n);

struct ChangeOptions {
  double scale_m_per_px = 0.0;  // database-image ground sampling, m/px; 0 = unknown
  ColourNorm colour_norm = ColourNorm::kMeanStd;  // before SSIM and the photometric difference
  SsimOptions ssim;                               // SSIM window and constants
  double ssim_change_thresh = 0.5;   // local SSIM below this flags a pixel changed, [-1, 1]
  double diff_change_thresh = 40.0;  // |grey difference| above this flags a pixel changed, >= 0
  DetectOptions detect;              // the default image-based change detector (detect.h)

  void Check() const;
};

// Counts of an IoU.
struct IouStats {
  int64_t a_px = 0;             // |A| (in the region)
  int64_t b_px = 0;             // |B|
  int64_t intersection_px = 0;  // |A & B|
  int64_t union_px = 0;         // |A | B|
  double iou = 1.0;             // 1.0 when both are empty
  bool both_empty = true;
};

// IoU of two masks (nonzero = in), optionally restricted to `region` (nonzero = counted).
IouStats MaskIou(const cv::Mat& a, const cv::Mat& b, const cv::Mat& region = cv::Mat());

struct ClassIou {
  int id = 0;
  std::string name;
  IouStats stats;  // a = query (warped), b = database, inside the overlap
};

// Pixel counts of (database class -> query class) inside the overlap.
struct TransitionMatrix {
  std::vector<int> ids;            // class ids, ascending; rows and columns in this order
  std::vector<std::string> names;  // names of ids
  std::vector<int64_t> counts;     // row-major ids.size()^2: counts[r * n + c] = pixels with
                                   // database class ids[r] and query class ids[c]
  int64_t At(int db_id, int query_id) const;  // 0 for unknown ids
  int64_t Total() const;
  int64_t Unchanged() const;  // trace
};

// Union of two class tables by id (names/colours from `a` where both define an id); throws when
// the same id has different names.
ClassTable MergeClassTables(const ClassTable& a, const ClassTable& b);

TransitionMatrix ClassTransitions(const cv::Mat& db_labels, const cv::Mat& query_labels,
                                  const cv::Mat& region, const ClassTable& table);
std::vector<ClassIou> PerClassIou(const cv::Mat& db_labels, const cv::Mat& query_labels,
                                  const cv::Mat& region, const ClassTable& table);
// Same from an existing transition matrix (row sums = database pixels of a class, column sums =
// query pixels, diagonal = intersection).
std::vector<ClassIou> PerClassIou(const TransitionMatrix& t);

struct SsimResult {
  double mean = 1.0;   // mean local SSIM over the counted pixels (1.0 when none, with pixels 0)
  int64_t pixels = 0;  // pixels averaged
  cv::Mat map;         // CV_32F local SSIM, 0 outside the region
};

// SSIM of two grey images (CV_8U or CV_32F/64F, same size) over `region` (empty = everywhere).
SsimResult Ssim(const cv::Mat& a, const cv::Mat& b, const cv::Mat& region,
                const SsimOptions& options);

// Warps `src` (any depth, 1..4 channels) into an image of `dst_size` with H (src -> dst),
// nearest neighbour, 0 outside.
cv::Mat WarpNearest(const cv::Mat& src, const cv::Matx33d& H_src_to_dst, cv::Size dst_size);
// 255 where a dst pixel's nearest src pixel is inside the src frame (same rule as WarpNearest).
cv::Mat WarpedFrameMask(cv::Size src_size, const cv::Matx33d& H_src_to_dst, cv::Size dst_size);
// Bilinear warp of an image (edge pixels replicated; mask it with WarpedFrameMask).
cv::Mat WarpLinear(const cv::Mat& src, const cv::Matx33d& H_src_to_dst, cv::Size dst_size);
// Corners of the src frame's outer edge ((-0.5, -0.5) ... (w - 0.5, h - 0.5)) mapped by H.
std::vector<cv::Point2d> WarpedFrameOutline(cv::Size src_size, const cv::Matx33d& H_src_to_dst);

struct ChangeResult {
  cv::Size query_size, db_size;
  cv::Matx33d H_query_to_db = cv::Matx33d::eye();
  std::vector<cv::Point2d> query_outline_in_db;  // 4 corners, see WarpedFrameOutline
  std::string query_mask_source, db_mask_source;

  cv::Mat overlap;  // CV_8U 0/255 in the database image
  int64_t overlap_px = 0;
  double overlap_fraction = 0;  // overlap_px / database pixels

  cv::Mat query_mask_warped;  // CV_8U 0/255 merged query mask in the database image
  cv::Mat db_mask;            // CV_8U 0/255 merged database mask
  IouStats iou;               // paper: merged masks over the whole database image
  IouStats overlap_iou;       // merged masks inside the overlap
  cv::Mat changed_mask;       // CV_8U 0/255: masks disagree inside the overlap
  int64_t changed_px = 0;
  std::optional<double> changed_area_m2;  // when scale_m_per_px > 0
  std::optional<double> overlap_area_m2;
  int query_instances = 0, db_instances = 0;  // instance counts (0 when none)

  bool has_classes = false;     // both sides had label maps
  ClassTable classes;           // merged table (when has_classes)
  cv::Mat query_labels_warped;  // CV_16U (when has_classes)
  cv::Mat db_labels;            // CV_16U (when has_classes)
  std::vector<ClassIou> per_class;
  TransitionMatrix transitions;
  cv::Mat label_changed_mask;  // CV_8U 0/255: class differs inside the overlap
  int64_t label_changed_px = 0;

  cv::Mat query_bgr_warped;   // bilinear warp of the query image, 0 outside the overlap
  SsimResult ssim;            // inside the overlap, after colour normalisation
  cv::Mat ssim_changed_mask;  // CV_8U 0/255: local SSIM < ssim_change_thresh in the overlap
  int64_t ssim_changed_px = 0;
  double mean_abs_diff = 0;  // mean |grey difference| in the overlap (grey levels)
  double rms_diff = 0;
  cv::Mat diff_changed_mask;  // CV_8U 0/255: |grey difference| > diff_change_thresh
  int64_t diff_changed_px = 0;
  DetectResult detected;  // the default change detector (DetectChange) inside the overlap
  double time_ms = 0;     // wall time of CompareRegisteredPair
};

// The whole comparison. query_bgr / db_bgr are 8-bit BGR; the masks must have their images'
// sizes. Throws underloc::Error on size mismatches or a degenerate H.
ChangeResult CompareRegisteredPair(const cv::Mat& query_bgr, const cv::Mat& db_bgr,
                                   const cv::Matx33d& H_query_to_db, const MaskPair& masks,
                                   const ChangeOptions& options);

// change.json content (schema "underloc.change/1"); images are not embedded.
nlohmann::json ChangeResultToJson(const ChangeResult& r, const ChangeOptions& options);

// change.csv: header and one row per pair (query, db, iou, overlap_iou, ssim, changed_px,
// changed_m2 (empty when unknown), overlap_px, iou_both_empty, mean_abs_diff).
std::string ChangeCsvHeader();
std::string ChangeCsvRow(const std::string& query, const std::string& db, const ChangeResult& r);

}  // namespace underloc::change
