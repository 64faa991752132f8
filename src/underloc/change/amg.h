#pragma once
// SAM2's automatic mask generator (AMG) loop in host C++, written against abstract model
// interfaces so that the ONNX Runtime wrapper (issue 5) plugs in without this stage depending on
// ONNX. The loop follows sam2/automatic_mask_generator.py with crop_n_layers = 0:
//   1. a points_per_side x points_per_side grid of single positive point prompts,
//      point (i, j) = ((i + 0.5) / n * width, (j + 0.5) / n * height)  [SAM's continuous
//      coordinates: pixel edges at integers; subtract 0.5 for the project's pixel-centre frame];
//   2. the decoder runs on batches of points_per_batch points, each point giving
//      masks_per_point masks (multimask output) as logits at the image size plus predicted IoU;
//   3. keep masks with predicted IoU > pred_iou_thresh (strict, as SAM2);
//   4. stability = |logits > thr + offset| / |logits > thr - offset|; keep >= stability_thresh
//      (a mask whose looser area is 0 has stability 0);
//   5. binarise at logits > mask_threshold; boxes as SAM2 computes them (x0 = min column,
//      x1 = max column, inclusive; area (x1 - x0) * (y1 - y0));
//   6. greedy box NMS, score = predicted IoU, suppress IoU > box_nms_thresh (torchvision rule);
//   7. when min_mask_region_area > 0: fill holes and drop islands smaller than it, then NMS
//      again preferring unchanged masks (SAM2's postprocess_small_regions).
// Output: instances sorted by predicted IoU (descending), their union, and an id map.
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "underloc/change/masks.h"

namespace underloc::change {

// Opaque result of the image encoder (SAM2: image_embed + high_res_feats_0/1).
class ImageEmbedding {
 public:
  virtual ~ImageEmbedding() = default;
};

// SAM2 image encoder: BGR image (any size; the implementation resizes/pads to its input,
// 1024x1024 for SAM2) -> embedding.
class ImageEncoder {
 public:
  virtual ~ImageEncoder() = default;
  virtual std::shared_ptr<const ImageEmbedding> Encode(const cv::Mat& bgr) = 0;
};

// Output of the prompt decoder for a batch of n single-point prompts.
struct DecodedMasks {
  int masks_per_point = 3;             // SAM2 multimask output: 3
  std::vector<cv::Mat> logits;         // n * masks_per_point CV_32F mask logits at image size,
                                       // point-major: [p0m0, p0m1, p0m2, p1m0, ...]
  std::vector<float> iou_predictions;  // same length as logits
};

// SAM2 prompt/mask decoder: image embedding + a batch of positive point prompts (SAM's
// continuous pixel coordinates of the original image, see above) -> masks and predicted IoU.
// The implementation upsamples its low-resolution logits to `image_size` (width x height).
class PromptDecoder {
 public:
  virtual ~PromptDecoder() = default;
  virtual DecodedMasks Decode(const ImageEmbedding& embedding, cv::Size image_size,
                              std::span<const cv::Point2f> points) = 0;
};

// SAM2 automatic-mask-generator options; defaults are SAM2's (reference.md §3).
struct AmgOptions {
  int points_per_side = 32;              // grid is points_per_side^2 prompts, 1..1024
  int points_per_batch = 64;             // prompts per decoder call, >= 1
  double pred_iou_thresh = 0.8;          // keep predicted IoU > this, [0, 1]
  double stability_score_thresh = 0.95;  // keep stability >= this, [0, 1]
  double stability_score_offset = 1.0;   // logit offset of the stability score, >= 0
  double mask_threshold = 0.0;           // logit threshold that binarises masks
  double box_nms_thresh = 0.7;           // box IoU above which the lower-scored mask goes, (0, 1]
  int crop_n_layers = 0;                 // only 0 (no crops) is implemented
  int min_mask_region_area = 0;          // px; 0 disables hole/island removal, >= 0

  void Check() const;
};

// One generated instance.
struct AmgInstance {
  cv::Mat mask;                // CV_8U 0/255 at image size
  float predicted_iou = 0.0f;  // decoder's IoU prediction
  float stability = 0.0f;      // stability score
  cv::Rect2i box;              // SAM2 box: x, y = min column/row; width/height = max - min
  cv::Point2f point;           // the prompt that produced it
  int64_t area_px = 0;
};

// Counters of the loop (what each filter removed).
struct AmgStats {
  int prompts = 0;
  int decoder_calls = 0;
  int candidates = 0;  // prompts * masks_per_point
  int removed_pred_iou = 0;
  int removed_stability = 0;
  int removed_nms = 0;
  int removed_postprocess_nms = 0;
  int kept = 0;
};

struct AmgResult {
  std::vector<AmgInstance> instances;  // by predicted IoU, descending
  AmgStats stats;
};

// The point grid of step 1, in SAM's continuous pixel coordinates.
std::vector<cv::Point2f> AmgPointGrid(int points_per_side, cv::Size image_size);

// SAM2 stability score of one logit map (step 4).
float StabilityScore(const cv::Mat& logits, double mask_threshold, double offset);

// SAM2 box of a binary mask (step 5); an empty mask gives (0, 0, 0, 0).
cv::Rect2i MaskBox(const cv::Mat& mask);

// IoU of two SAM2 boxes (area (x1 - x0) * (y1 - y0)); 0 when the union is 0.
double BoxIou(const cv::Rect2i& a, const cv::Rect2i& b);

// Greedy NMS: indices kept, in descending score order (stable for ties).
std::vector<int> BoxNms(const std::vector<cv::Rect2i>& boxes, const std::vector<float>& scores,
                        double iou_thresh);

// SAM2's remove_small_regions: mode "holes" fills background components < area_thresh,
// "islands" removes foreground components < area_thresh (8-connectivity as SAM2's cv2 call).
// Returns whether the mask changed.
bool RemoveSmallRegions(cv::Mat& mask, int area_thresh, bool holes);

// Runs the whole loop on an image.
AmgResult GenerateMasks(ImageEncoder& encoder, PromptDecoder& decoder, const cv::Mat& bgr,
                        const AmgOptions& options);

// Same from an existing embedding (image_size is the original image's size).
AmgResult GenerateMasksFromEmbedding(PromptDecoder& decoder, const ImageEmbedding& embedding,
                                     cv::Size image_size, const AmgOptions& options);

// Instances -> ImageMasks: merged = union; instance ids painted largest first so smaller
// instances stay visible where they overlap; instance_scores = predicted IoU by id.
ImageMasks AmgToImageMasks(const AmgResult& result, cv::Size image_size);

}  // namespace underloc::change
