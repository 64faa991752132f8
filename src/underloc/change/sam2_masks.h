#pragma once
// SAM2's ONNX encoder and decoder (onnx/sam2.h) behind the change stage's model interfaces
// (change/amg.h), so that the automatic mask generator and the "sam2" mask source run them.
// Built only when ONNX Runtime is (the macro UNDERLOC_CHANGE_SAM2 is then defined for every user
// of underloc_change); without it the rest of the change stage builds as before.
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <utility>

#include "underloc/change/amg.h"
#include "underloc/onnx/sam2.h"

namespace underloc::change {

// The embedding Sam2ImageEncoder makes (the ONNX encoder's tensors and sizes).
class Sam2ImageEmbedding : public ImageEmbedding {
 public:
  explicit Sam2ImageEmbedding(onnx::Sam2Embedding e) : embedding(std::move(e)) {}
  onnx::Sam2Embedding embedding;
};

class Sam2ImageEncoder : public ImageEncoder {
 public:
  explicit Sam2ImageEncoder(std::shared_ptr<const onnx::Sam2OnnxEncoder> model);
  std::shared_ptr<const ImageEmbedding> Encode(const cv::Mat& bgr) override;

 private:
  std::shared_ptr<const onnx::Sam2OnnxEncoder> model_;
};

class Sam2PromptDecoder : public PromptDecoder {
 public:
  explicit Sam2PromptDecoder(std::shared_ptr<const onnx::Sam2OnnxDecoder> model);
  // `embedding` must be a Sam2ImageEmbedding (throws Error otherwise).
  DecodedMasks Decode(const ImageEmbedding& embedding, cv::Size image_size,
                      std::span<const cv::Point2f> points) override;

 private:
  std::shared_ptr<const onnx::Sam2OnnxDecoder> model_;
};

// Both models from files, ready for MaskSourceOptions::sam2_encoder / sam2_decoder. Throws Error
// naming the file that is missing or does not fit its contract.
struct Sam2Models {
  std::shared_ptr<Sam2ImageEncoder> encoder;
  std::shared_ptr<Sam2PromptDecoder> decoder;
};
Sam2Models LoadSam2(const std::filesystem::path& encoder_path,
                    const std::filesystem::path& decoder_path,
                    const onnx::SessionOptions& session = {});

}  // namespace underloc::change
