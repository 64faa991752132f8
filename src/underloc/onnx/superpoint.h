#pragma once
// SuperPoint + LightGlue as ONNX models (contracts of LightGlue-ONNX and COLMAP, reference.md §3).
//
// SuperPoint extractor, input `image` float32 [1, 1, H, W] (grey in [0, 1]; H, W multiples of 8),
// one of three output layouts, recognised from the file:
//   sparse (LightGlue-ONNX legacy export): `keypoints` [1, N, 2] (int64 or float32, x y),
//       `scores` [1, N], `descriptors` [1, N, D]
//   dense heatmap: `scores` [1, H, W] (after softmax) + `descriptors` [1, D, H/8, W/8]
//   dense logits (original MagicLeap head): `scores` [1, 65, H/8, W/8] + `descriptors`
// For the dense layouts the post-processing runs here, as LightGlue's superpoint.py does it:
// NMS (radius 4, suppression iterated twice), border removal (4 px), threshold 0.0005, top-k,
// then bilinear descriptor sampling (grid_sample, align_corners=True, zero padding) and L2 norm.
//
// LightGlue matcher: the LightGlue-family matcher of onnx/glue_matcher.h under the name
// "lightglue" (model_dir/lightglue*.onnx), LightGlue-ONNX legacy or COLMAP layout (see there).
// The end-to-end LightGlue-ONNX model (`images` [B, 1, H, W], B even, pairs (2k, 2k+1)) runs
// through LightGlueEndToEnd.
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/features/features.h"
#include "underloc/onnx/glue_matcher.h"
#include "underloc/onnx/onnx_model.h"

namespace underloc::onnx {

struct SuperPointPostOptions {
  int nms_radius = 4;                   // non-maximum suppression radius in pixels (>= 0)
  float detection_threshold = 0.0005f;  // keep heatmap values strictly above (>= 0)
  int remove_borders = 4;               // drop detections this close to the image edge (>= 0)
  int max_keypoints = -1;               // strongest kept; -1 = all

  void Check() const;
};

// LightGlue's simple_nms: keeps local maxima of a (2r+1)^2 window, then twice suppresses the
// neighbourhood of kept maxima and re-admits new maxima outside it. Returns the heatmap with
// suppressed values set to 0. `scores` is CV_32F.
cv::Mat SimpleNms(const cv::Mat& scores, int nms_radius);

struct Detections {
  std::vector<cv::Point2f> keypoints;  // heatmap pixels (integer coordinates)
  std::vector<float> scores;           // descending; ties in row-major order
};
// NMS, border removal, threshold and top-k on a dense CV_32F heatmap.
Detections DetectKeypoints(const cv::Mat& heatmap, const SuperPointPostOptions& options);

// Softmax over 65 channels of `logits` [65, hc, wc] (row-major), dustbin dropped, depth-to-space:
// pixel (8y + dy, 8x + dx) = p[channel 8 dy + dx](y, x). Returns CV_32F (8 hc) x (8 wc).
cv::Mat HeatmapFromLogits(const float* logits, int hc, int wc);

// Samples a dense descriptor map `desc` [D, hc, wc] (row-major) at keypoints given in pixels of
// the (8 wc) x (8 hc) image, as LightGlue's sample_descriptors (s = 8): normalised grid
// g = 2 (k - s/2 + 0.5) / (w s - s/2 - 0.5) - 1 per axis, bilinear with align_corners=True and zero
// padding, then L2-normalised. Returns N x D CV_32F.
cv::Mat SampleDescriptors(const float* desc, int d, int hc, int wc,
                          const std::vector<cv::Point2f>& keypoints, int s = 8);

struct SuperPointOptions {
  std::string model_path;      // .onnx file; empty: model_dir/superpoint*.onnx
  std::string model_dir;       // folder searched when model_path is empty
  int max_keypoints = 4096;    // strongest kept (-1 = all)
  int resize_long_side = 0;    // model input long side; 0 = the working image's size
  SuperPointPostOptions post;  // NMS etc. for dense-map models (max_keypoints overrides)
  SessionOptions session;      // threads, provider

  void Check() const;
};

class SuperPointExtractor : public FeatureExtractor {
 public:
  enum class Layout { kSparse, kDenseHeatmap, kDenseLogits };
  explicit SuperPointExtractor(const SuperPointOptions& options);
  LocalFeatures Extract(const PreparedImage& image) override;
  std::string Name() const override { return "superpoint"; }
  std::string ModelId() const override { return model_id_; }  // ModelFileId of the file used
  Layout layout() const { return layout_; }

 private:
  SuperPointOptions options_;
  Layout layout_ = Layout::kSparse;
  std::unique_ptr<OnnxModel> model_;
  std::string model_id_;
};

// The LightGlue matcher: GlueMatcher named "lightglue" (the layout comes from the file).
using LightGlueOptions = GlueOptions;
class LightGlueMatcher : public GlueMatcher {
 public:
  explicit LightGlueMatcher(const LightGlueOptions& options) : GlueMatcher(options, "lightglue") {}
};

// The end-to-end LightGlue-ONNX model (SuperPoint + LightGlue in one graph): images 2k and 2k+1
// form pair k; a `matches` row (k, i0, i1) matches keypoint i0 of image 2k with i1 of image 2k+1
// (k is the PAIR index). Keypoint rows padded by the model beyond an image's detections are kept.
struct PairMatches {
  std::vector<cv::Point2f> keypoints0, keypoints1;  // working-image pixels of each image
  std::vector<FeatureMatch> matches;
};
class LightGlueEndToEnd {
 public:
  // input_width/height: the size all images are resized to (multiples of 8); 0 = the model's
  // fixed size, which then must exist.
  LightGlueEndToEnd(const std::filesystem::path& path, int input_width, int input_height,
                    const SessionOptions& session = {});
  // Matches pairs (first[k], second[k]) of grey 8-bit working images in one batch.
  std::vector<PairMatches> MatchPairs(const std::vector<cv::Mat>& first,
                                      const std::vector<cv::Mat>& second) const;

 private:
  std::unique_ptr<OnnxModel> model_;
  int in_w_ = 0, in_h_ = 0;
};

}  // namespace underloc::onnx
