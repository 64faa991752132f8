#pragma once
// SAM2 through ONNX Runtime, in the common samexporter encoder/decoder split (reference.md §3).
// Only the models live here; change/sam2_masks.h plugs them into the change stage's automatic
// mask generator loop (change/amg.h).
//
// Encoder  image [1,3,1024,1024] float32 -> high_res_feats_0, high_res_feats_1, image_embed.
//   Preprocessing: BGR -> RGB / 255, ImageNet mean/std, longest side resized to 1024 (aspect kept,
//   new size = round(side * 1024 / longest)), zero padding bottom/right (zeros after
//   normalisation, i.e. the padded area is the mean colour).
// Decoder  image_embed, high_res_feats_0, high_res_feats_1, point_coords [n,p,2] (1024-resized
//   frame, SAM's continuous coordinates), point_labels [n,p] (1 = positive), mask_input
//   [n,1,256,256] (zeros), has_mask_input [n] (zeros) -> masks [n,m,h,w] low-resolution logits
//   (SAM2: m = 3, 256x256) and iou_predictions [n,m].
//   Postprocessing as SAM's postprocess_masks: bilinear (half-pixel, align_corners = false) to
//   1024x1024, crop the valid unpadded region, bilinear to the original image size.
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "underloc/onnx/onnx_model.h"

namespace underloc::onnx {

inline constexpr int kSam2InputSize = 1024;  // SAM2 encoder input side

// Size of `image` once its longest side is resized to `target` (SAM's get_preprocess_shape:
// round(side * target / longest)).
cv::Size Sam2ResizedSize(cv::Size image, int target = kSam2InputSize);

// The encoder input of `bgr` (CV_8UC3): [1, 3, target, target] row-major, see above.
std::vector<float> Sam2Preprocess(const cv::Mat& bgr, int target = kSam2InputSize);

// Low-resolution logits (CV_32F, any size) -> logits at `image_size` (see above).
cv::Mat Sam2UpsampleLogits(const cv::Mat& low_res, cv::Size image_size,
                           int target = kSam2InputSize);

// The encoder's outputs for one image plus the sizes the decoder needs.
struct Sam2Embedding {
  Tensor image_embed, high_res_feats_0, high_res_feats_1;
  cv::Size image_size;    // original image (width x height)
  cv::Size resized_size;  // valid region inside the 1024x1024 input
};

// The decoder's masks for a batch of n single-point prompts.
struct Sam2DecodedMasks {
  int masks_per_point = 3;             // m, as the model returns it (SAM2 multimask output: 3)
  std::vector<cv::Mat> logits;         // n * m CV_32F logits at the image size, point-major
  std::vector<float> iou_predictions;  // same length as logits
};

class Sam2OnnxEncoder {
 public:
  // Loads the encoder and checks its contract (throws Error naming the file).
  explicit Sam2OnnxEncoder(const std::filesystem::path& path, const SessionOptions& session = {});
  // `bgr` is CV_8UC3 of any size. Thread-safe.
  Sam2Embedding Encode(const cv::Mat& bgr) const;
  static ModelContract Contract();

 private:
  std::unique_ptr<OnnxModel> model_;
};

class Sam2OnnxDecoder {
 public:
  // Loads the decoder and checks its contract (throws Error naming the file).
  explicit Sam2OnnxDecoder(const std::filesystem::path& path, const SessionOptions& session = {});
  // `embedding` must come from Sam2OnnxEncoder on an image of `image_size`; points are SAM's
  // continuous pixel coordinates of the original image, one positive point per prompt. Logits
  // are upsampled to `image_size` (Sam2UpsampleLogits). Thread-safe.
  Sam2DecodedMasks Decode(const Sam2Embedding& embedding, cv::Size image_size,
                          std::span<const cv::Point2f> points) const;
  static ModelContract Contract();

 private:
  std::unique_ptr<OnnxModel> model_;
};

}  // namespace underloc::onnx
