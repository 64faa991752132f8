#pragma once
// Generic ONNX global-descriptor model (image -> one vector) with presets for known models.
//
// Contract: one float32 input [B, 3, H, W] (B = 1 or dynamic; NCHW) and one float32 output [B, D]
// or [D] (by name when `output_name` is set). Preprocessing, from the preset or the caller:
// resize (policy), channel order, x / 255, then (x - mean) / std per channel when `normalize`.
// The output is L2-normalised (retrieval ranks by L2 distance on unit vectors, reference.md §1).
//
// Presets (reference.md §3; the file itself comes from the user, see `underloc models`):
//   megaloc         322 x 322, ImageNet mean/std, 8448-d (author's evaluation)
//   megaloc-native  native size rounded to a multiple of 14, ImageNet, 8448-d (VPR-methods-eval.)
//   megaloc-colmap  518 x 518, no normalisation, 8448-d (COLMAP's export, batch 1, square only)
//   mixvpr          320 x 320, ImageNet, 4096-d
//   cosplace        512 x 512, ImageNet, any D (512-2048 by backbone)
//   netvlad         640 x 480, ImageNet, 4096-d (PCA-whitened release; 32768 without PCA: D=0)
//   cricavpr        224 x 224, ImageNet, 10752-d
//   custom          nothing preset: give width/height (or multiple), mean/std, order, output
#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/onnx/onnx_model.h"
#include "underloc/retrieval/global_descriptor.h"

namespace underloc::onnx {

struct GlobalModelOptions {
  std::string preset = "custom";  // megaloc | megaloc-native | megaloc-colmap | mixvpr | cosplace |
                                  // netvlad | cricavpr | custom
  std::string model_path;         // the .onnx file (required)
  std::string size_policy = "fixed";  // fixed (width x height) | multiple (native size rounded)
  int width = 0;                      // fixed: input width in pixels (>= 1)
  int height = 0;                     // fixed: input height in pixels (>= 1)
  int multiple = 14;                  // multiple: sizes rounded to a multiple of this (>= 1)
  bool normalize = true;              // apply (x - mean) / std after x / 255
  std::array<float, 3> mean = {0.485f, 0.456f, 0.406f};  // per channel, in channel_order
  std::array<float, 3> std = {0.229f, 0.224f, 0.225f};   // per channel (> 0)
  std::string channel_order = "rgb";                     // rgb | bgr
  std::string input_name;                                // empty: the graph's only input
  std::string output_name;                               // empty: the graph's first output
  int dim = 0;               // expected descriptor length; 0 = whatever the model gives
  bool l2_normalize = true;  // L2-normalise the output
  SessionOptions session;    // threads, provider

  void Check() const;  // throws OptionError naming the field
};

// The options of a preset (model_path left empty). Throws OptionError for an unknown name,
// listing the known ones.
GlobalModelOptions GlobalPreset(const std::string& preset);
std::vector<std::string> GlobalPresetNames();

class GlobalDescriptorModel {
 public:
  explicit GlobalDescriptorModel(const GlobalModelOptions& options);
  ~GlobalDescriptorModel();
  // One 8-bit BGR image (any size) -> the descriptor (length dim()).
  Eigen::VectorXf Describe(const cv::Mat& bgr) const;
  // The input tensor Describe() feeds for `bgr`, [1, 3, H, W] (exposed for tests).
  Tensor Preprocess(const cv::Mat& bgr) const;
  int dim() const { return dim_; }  // options.dim; 0 = whatever the model gives
  const GlobalModelOptions& options() const { return options_; }

 private:
  GlobalModelOptions options_;
  std::unique_ptr<OnnxModel> model_;
  int dim_ = 0;
};

// The global-descriptor stage's adapter (retrieval/global_descriptor.h) for the preset
// `options.type`: the preset's preprocessing with every non-empty field of `options.model`
// applied over it, run on the preprocessed working image. The model file is `model.model_path`,
// else the one file in `model.model_dir` whose name starts with the preset's family
// (megaloc*.onnx for megaloc, megaloc-native and megaloc-colmap; mixvpr*.onnx; ...). Its Tag()
// carries the preprocessing and "model=<file name>@<sha256, 16 hex>".
std::unique_ptr<GlobalDescriptor> CreateGlobalDescriptorAdapter(const GlobalOptions& options);

// The model file CreateGlobalDescriptorAdapter would use; throws Error saying what was looked for.
std::filesystem::path ResolveGlobalModelFile(const GlobalOptions& options);

}  // namespace underloc::onnx
