#pragma once
// XFeat (Potje et al., CVPR 2024) local features and the LighterGlue matcher, as ONNX models.
//
// XFeat contract (the exports in ../shared/data/models/xfeat): input `images` float32
// [1, 3, H, W] (NCHW, RGB in [0, 1]; the graph averages the channels and instance-normalises, so
// channel order and scale barely matter) -> `keypoints` [N, 2] (x, y in input pixels),
// `descriptors` [N, 64] (L2-normalised), `scores` [N]. The shipped files are H = 640 rows,
// W = 360 columns (portrait): the graph scales keypoints back by [360/352, 640/640] in (x, y)
// order, so x runs along the 360-wide axis. Top-k and the 0.05 detection threshold are baked in.
//
// Geometry: the working image is resized to W x H as it is (orientation "stretch", the default:
// measured best on graf, docs/models.md) or transposed first when its orientation differs from
// the input's (orientation "auto"); keypoints come back in WORKING-image pixels with
// the pixel-centre convention of io/image.h: u_in = (u_t + 0.5) * s - 0.5 per axis, inverted.
// The XFeat graph itself resizes to multiples of 32 and scales back without the half-pixel term;
// `resize_correction` adds the missing 0.5 * (W / W32 - 1) so the mapping is exact.
//
// LighterGlue contract: `kpts0` [1, N0, 2], `kpts1` [1, N1, 2], `desc0` [1, N0, 64], `desc1`
// [1, N1, 64] (float32) -> `matches` [M, 2] (int64 index pairs), `scores` [M]. The graph applies
// its positional encoding directly to kpts (no normalisation inside): the caller normalises as
// LightGlue does, (k - size/2) / (max(size)/2) (keypoint_norm "lightglue", the default: measured
// best on graf, see docs/models.md), with size = the working image (frame.work_width/height).
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/features/features.h"
#include "underloc/matching/matcher.h"
#include "underloc/onnx/onnx_model.h"

namespace underloc::onnx {

// Working image <-> model input geometry (optional transpose, then per-axis resize).
struct InputMapping {
  int work_width = 0, work_height = 0;    // the working image
  int input_width = 0, input_height = 0;  // the model input tensor (W, H)
  bool transposed = false;                // working image transposed before the resize
  double sx = 1, sy = 1;                  // input / (transposed) working, per axis

  // orientation: "auto" (transpose when the working image is landscape and the input portrait or
  // the reverse) | "stretch" (never transpose).
  static InputMapping Make(int work_width, int work_height, int input_width, int input_height,
                           const std::string& orientation);
  cv::Point2d InputToWorking(cv::Point2d p) const;
  cv::Point2d WorkingToInput(cv::Point2d p) const;
  // The working image transposed (if) and resized (INTER_AREA when shrinking, else INTER_LINEAR).
  cv::Mat ToInput(const cv::Mat& working) const;
};

// RGB float [0, 1] NCHW buffer of a BGR 8-bit image (mean/std applied per channel when given).
std::vector<float> BgrToNchw(const cv::Mat& bgr, bool rgb, const float mean[3], const float std[3]);

struct XFeatOptions {
  std::string model_path;               // .onnx file; empty: pick xfeat_<K>_*.onnx in model_dir
  std::string model_dir;                // folder searched when model_path is empty
  int max_keypoints = 4096;             // keep the strongest (<= the model's baked-in top-k)
  std::string orientation = "stretch";  // stretch | auto (see InputMapping::Make)
  bool resize_correction = true;        // undo the graph's multiple-of-32 resize exactly
  SessionOptions session;               // threads, provider

  void Check() const;
};

// The XFeat file in `dir` for `max_keypoints`: xfeat_<K>_*.onnx with K == max_keypoints, else
// the largest K below it, else the smallest K. Throws Error naming the folder when there is none.
std::filesystem::path FindXFeatModel(const std::filesystem::path& dir, int max_keypoints);

class XFeatExtractor : public FeatureExtractor {
 public:
  explicit XFeatExtractor(const XFeatOptions& options);
  LocalFeatures Extract(const PreparedImage& image) override;
  std::string Name() const override { return "xfeat"; }
  std::string ModelId() const override { return model_id_; }  // ModelFileId of the file used
  int input_width() const { return in_w_; }
  int input_height() const { return in_h_; }
  const OnnxModel& model() const { return *model_; }

 private:
  XFeatOptions options_;
  std::unique_ptr<OnnxModel> model_;
  std::string model_id_;
  int in_w_ = 0, in_h_ = 0;
};

// Keypoint normalisation for LightGlue-style matchers, row-major (x, y) pairs.
//   lightglue: (k - [w, h] / 2) / (max(w, h) / 2)   (LightGlue's normalize_keypoints)
//   corners:   2 k / [w, h] - 1                      (LightGlue-ONNX SuperPoint export)
//   none:      k unchanged
std::vector<float> NormalizeKeypoints(const std::vector<cv::Point2f>& kpts, int width, int height,
                                      const std::string& mode);

struct LighterGlueOptions {
  std::string model_path;                   // .onnx file; empty: model_dir/lighterglue*.onnx
  std::string model_dir;                    // folder searched when model_path is empty
  std::string keypoint_norm = "lightglue";  // lightglue | corners | none
  float min_score = 0.f;                    // drop matches scoring below (the graph filters at 0.1)
  SessionOptions session;                   // threads, provider

  void Check() const;
};

class LighterGlueMatcher : public Matcher {
 public:
  explicit LighterGlueMatcher(const LighterGlueOptions& options);
  // Both feature sets need float descriptors of the model's width and a frame (for the size).
  std::vector<FeatureMatch> Match(const LocalFeatures& a, const LocalFeatures& b) const override;
  std::string Name() const override { return "lighterglue"; }
  std::string ModelId() const override { return model_id_; }  // ModelFileId of the file used

 private:
  LighterGlueOptions options_;
  std::unique_ptr<OnnxModel> model_;
  std::string model_id_;
  int dim_ = 64;
};

// Picks the first file in `dir` (sorted) whose name starts with `prefix` and ends in .onnx.
// Throws Error naming the folder and what was looked for when there is none.
std::filesystem::path FindModelFile(const std::filesystem::path& dir, const std::string& prefix,
                                    const std::string& what);

// "<file name>@<first 16 hex digits of the file's sha256>": the ModelId() of the learned
// extractors and matchers (the folder is left out so an index can move). The sum is computed
// once per process for a given path, size and modification time (a mutex-guarded process-wide
// cache), so creating one extractor per thread hashes a large model file once. Thread-safe;
// throws Error naming the file when it cannot be read.
std::string ModelFileId(const std::filesystem::path& path);

}  // namespace underloc::onnx
