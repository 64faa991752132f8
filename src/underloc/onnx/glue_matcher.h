#pragma once
// LightGlue-family matchers as ONNX models: one implementation for LighterGlue (XFeat) and
// LightGlue (SuperPoint), whose input/output layout is recognised from the graph's declared
// inputs and outputs (reference.md §3):
//   LighterGlue: `kpts0` [1, N0, 2], `kpts1` [1, N1, 2], `desc0` [1, N0, D], `desc1` [1, N1, D]
//       (float32) -> `matches` [M, 2] (int64 index pairs), `scores` [M].
//   LightGlue-ONNX legacy: the same inputs -> `matches0` [M, 2] int64, `mscores0` [M].
//   COLMAP: the same plus `image_size0`, `image_size1` ([w, h] or [1, 2], int64 or float32)
//       -> `matches0` [N0] or [1, N0] (-1 = unmatched), `mscores0` the same shape.
// Without image_size inputs the graph applies its positional encoding directly to kpts (no
// normalisation inside): the caller normalises as LightGlue does, (k - size/2) / (max(size)/2)
// (keypoint_norm "lightglue", the default: measured best on graf, see docs/models.md), with
// size = the working image (frame.work_width/height). COLMAP's export takes raw pixel keypoints
// and normalises inside, so keypoint_norm is not applied to it.
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/features/features.h"
#include "underloc/matching/matcher.h"
#include "underloc/onnx/onnx_model.h"

namespace underloc::onnx {

// Keypoint normalisation for LightGlue-style matchers, row-major (x, y) pairs.
//   lightglue: (k - [w, h] / 2) / (max(w, h) / 2)   (LightGlue's normalize_keypoints)
//   corners:   2 k / [w, h] - 1                      (LightGlue-ONNX SuperPoint export)
//   none:      k unchanged
std::vector<float> NormalizeKeypoints(const std::vector<cv::Point2f>& kpts, int width, int height,
                                      const std::string& mode);

struct GlueOptions {
  std::string model_path;                   // .onnx file; empty: model_dir/<matcher name>*.onnx
  std::string model_dir;                    // folder searched when model_path is empty
  std::string keypoint_norm = "lightglue";  // lightglue | corners | none (not for COLMAP's)
  float min_score = 0.f;                    // drop matches scoring below (the graphs filter at 0.1)
  SessionOptions session;                   // threads, provider

  // Throws OptionError; `who` prefixes the message (the matcher name).
  void Check(const std::string& who = "glue") const;
};

class GlueMatcher : public Matcher {
 public:
  enum class Layout { kLighterGlue, kLightGlueOnnx, kColmap };
  // `name` is the registered matcher name ("lighterglue", "lightglue"): Name(), the prefix of
  // error messages and of the file looked up in model_dir when model_path is empty. The layout
  // comes from the file alone. Throws Error naming the file when it fits no layout.
  GlueMatcher(const GlueOptions& options, std::string name);
  // Both feature sets need float descriptors of one width (the model's, when it fixes one) and a
  // frame (for the size). Matches are sorted by the first image's keypoint index.
  std::vector<FeatureMatch> Match(const LocalFeatures& a, const LocalFeatures& b) const override;
  std::string Name() const override { return name_; }
  std::string ModelId() const override { return model_id_; }  // ModelFileId of the file used
  Layout layout() const { return layout_; }

 private:
  GlueOptions options_;
  std::string name_;
  Layout layout_ = Layout::kLighterGlue;
  bool size_is_float_ = false;         // COLMAP: image_size element type
  int size_rank_ = 2;                  // COLMAP: image_size [2] or [1, 2]
  bool matches_per_keypoint_ = false;  // matches0 [N0] / [1, N0] instead of [M, 2] pairs
  int dim_ = -1;                       // descriptor width the model fixes; -1 = any
  std::unique_ptr<OnnxModel> model_;
  std::string model_id_;
};

}  // namespace underloc::onnx
