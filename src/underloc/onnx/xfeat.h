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
// LighterGlue: the LightGlue-family matcher of onnx/glue_matcher.h under the name "lighterglue"
// (model_dir/lighterglue*.onnx); its contract and keypoint normalisation are described there.
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/features/features.h"
#include "underloc/onnx/glue_matcher.h"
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

// The LighterGlue matcher: GlueMatcher named "lighterglue" (the layout comes from the file).
using LighterGlueOptions = GlueOptions;
class LighterGlueMatcher : public GlueMatcher {
 public:
  explicit LighterGlueMatcher(const LighterGlueOptions& options)
      : GlueMatcher(options, "lighterglue") {}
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
