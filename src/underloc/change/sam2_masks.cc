#include "underloc/change/sam2_masks.h"

#include "underloc/core/error.h"

namespace underloc::change {

Sam2ImageEncoder::Sam2ImageEncoder(std::shared_ptr<const onnx::Sam2OnnxEncoder> model)
    : model_(std::move(model)) {
  if (!model_) throw Error("Sam2ImageEncoder: no model");
}

std::shared_ptr<const ImageEmbedding> Sam2ImageEncoder::Encode(const cv::Mat& bgr) {
  return std::make_shared<Sam2ImageEmbedding>(model_->Encode(bgr));
}

Sam2PromptDecoder::Sam2PromptDecoder(std::shared_ptr<const onnx::Sam2OnnxDecoder> model)
    : model_(std::move(model)) {
  if (!model_) throw Error("Sam2PromptDecoder: no model");
}

DecodedMasks Sam2PromptDecoder::Decode(const ImageEmbedding& embedding, cv::Size image_size,
                                       std::span<const cv::Point2f> points) {
  const auto* e = dynamic_cast<const Sam2ImageEmbedding*>(&embedding);
  if (!e) throw Error("sam2 decoder: the embedding does not come from the SAM2 image encoder");
  onnx::Sam2DecodedMasks d = model_->Decode(e->embedding, image_size, points);
  DecodedMasks out;
  out.masks_per_point = d.masks_per_point;
  out.logits = std::move(d.logits);
  out.iou_predictions = std::move(d.iou_predictions);
  return out;
}

Sam2Models LoadSam2(const std::filesystem::path& encoder_path,
                    const std::filesystem::path& decoder_path,
                    const onnx::SessionOptions& session) {
  Sam2Models m;
  m.encoder = std::make_shared<Sam2ImageEncoder>(
      std::make_shared<const onnx::Sam2OnnxEncoder>(encoder_path, session));
  m.decoder = std::make_shared<Sam2PromptDecoder>(
      std::make_shared<const onnx::Sam2OnnxDecoder>(decoder_path, session));
  return m;
}

}  // namespace underloc::change
