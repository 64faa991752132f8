#include "underloc/onnx/sam2.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "underloc/core/error.h"

namespace underloc::onnx {

namespace fs = std::filesystem;

namespace {
const float kMean[3] = {0.485f, 0.456f, 0.406f};  // ImageNet, RGB
const float kStd[3] = {0.229f, 0.224f, 0.225f};

std::string SizeText(cv::Size s) {
  return std::to_string(s.width) + "x" + std::to_string(s.height);
}
}  // namespace

cv::Size Sam2ResizedSize(cv::Size image, int target) {
  if (image.width <= 0 || image.height <= 0 || target <= 0)
    throw Error("sam2: image size must be positive, got " + SizeText(image));
  const double scale = static_cast<double>(target) / std::max(image.width, image.height);
  const int w = std::clamp(static_cast<int>(image.width * scale + 0.5), 1, target);
  const int h = std::clamp(static_cast<int>(image.height * scale + 0.5), 1, target);
  return {w, h};
}

std::vector<float> Sam2Preprocess(const cv::Mat& bgr, int target) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw Error("sam2: encoder input must be an 8-bit BGR image");
  const cv::Size rs = Sam2ResizedSize(bgr.size(), target);
  cv::Mat resized;
  if (rs == bgr.size()) {
    resized = bgr;
  } else {
    const bool shrink = rs.width < bgr.cols && rs.height < bgr.rows;
    cv::resize(bgr, resized, rs, 0, 0, shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  }
  const size_t plane = static_cast<size_t>(target) * target;
  std::vector<float> out(3 * plane, 0.0f);  // zero padding (after normalisation)
  for (int y = 0; y < rs.height; ++y) {
    const cv::Vec3b* row = resized.ptr<cv::Vec3b>(y);
    for (int x = 0; x < rs.width; ++x) {
      for (int c = 0; c < 3; ++c) {
        const float v = row[x][2 - c] / 255.f;  // RGB order
        out[c * plane + static_cast<size_t>(y) * target + x] = (v - kMean[c]) / kStd[c];
      }
    }
  }
  return out;
}

cv::Mat Sam2UpsampleLogits(const cv::Mat& low_res, cv::Size image_size, int target) {
  if (low_res.empty() || low_res.type() != CV_32FC1)
    throw Error("sam2: low-resolution logits must be a CV_32F map");
  const cv::Size rs = Sam2ResizedSize(image_size, target);
  cv::Mat full;
  cv::resize(low_res, full, cv::Size(target, target), 0, 0, cv::INTER_LINEAR);
  cv::Mat out;
  cv::resize(full(cv::Rect(0, 0, rs.width, rs.height)), out, image_size, 0, 0, cv::INTER_LINEAR);
  return out;
}

ModelContract Sam2OnnxEncoder::Contract() {
  ModelContract c;
  c.model = "SAM2 image encoder";
  c.inputs = {{"image", ElementType::kFloat32, {1, 3, kSam2InputSize, kSam2InputSize}}};
  c.outputs = {{"high_res_feats_0", ElementType::kFloat32, {1, -1, -1, -1}},
               {"high_res_feats_1", ElementType::kFloat32, {1, -1, -1, -1}},
               {"image_embed", ElementType::kFloat32, {1, -1, -1, -1}}};
  return c;
}

Sam2OnnxEncoder::Sam2OnnxEncoder(const fs::path& path, const SessionOptions& session)
    : model_(std::make_unique<OnnxModel>(path, Contract(), session)) {}

Sam2Embedding Sam2OnnxEncoder::Encode(const cv::Mat& bgr) const {
  std::vector<Tensor> in;
  in.push_back(
      Tensor::Float({1, 3, kSam2InputSize, kSam2InputSize}, Sam2Preprocess(bgr, kSam2InputSize)));
  std::vector<Tensor> out = model_->Run(in);
  Sam2Embedding e;
  e.high_res_feats_0 = std::move(out[0]);
  e.high_res_feats_1 = std::move(out[1]);
  e.image_embed = std::move(out[2]);
  e.image_size = bgr.size();
  e.resized_size = Sam2ResizedSize(bgr.size(), kSam2InputSize);
  return e;
}

ModelContract Sam2OnnxDecoder::Contract() {
  ModelContract c;
  c.model = "SAM2 prompt decoder";
  c.inputs = {{"image_embed", ElementType::kFloat32, {1, -1, -1, -1}},
              {"high_res_feats_0", ElementType::kFloat32, {1, -1, -1, -1}},
              {"high_res_feats_1", ElementType::kFloat32, {1, -1, -1, -1}},
              {"point_coords", ElementType::kFloat32, {-1, -1, 2}},
              {"point_labels", ElementType::kFloat32, {-1, -1}},
              {"mask_input", ElementType::kFloat32, {-1, 1, 256, 256}},
              {"has_mask_input", ElementType::kFloat32, {-1}}};
  c.outputs = {{"masks", ElementType::kFloat32, {-1, -1, -1, -1}},
               {"iou_predictions", ElementType::kFloat32, {-1, -1}}};
  return c;
}

Sam2OnnxDecoder::Sam2OnnxDecoder(const fs::path& path, const SessionOptions& session)
    : model_(std::make_unique<OnnxModel>(path, Contract(), session)) {}

Sam2DecodedMasks Sam2OnnxDecoder::Decode(const Sam2Embedding& embedding, cv::Size image_size,
                                         std::span<const cv::Point2f> points) const {
  if (embedding.image_size != image_size)
    throw Error("sam2 decoder: embedding made for a " + SizeText(embedding.image_size) +
                " image, decoding for " + SizeText(image_size));
  Sam2DecodedMasks result;
  const int64_t n = static_cast<int64_t>(points.size());
  if (n == 0) return result;
  const cv::Size rs = embedding.resized_size;
  const double sx = static_cast<double>(rs.width) / image_size.width;
  const double sy = static_cast<double>(rs.height) / image_size.height;
  std::vector<float> coords(static_cast<size_t>(2 * n));
  for (int64_t i = 0; i < n; ++i) {
    coords[2 * i] = static_cast<float>(points[i].x * sx);
    coords[2 * i + 1] = static_cast<float>(points[i].y * sy);
  }
  std::vector<Tensor> in;
  in.push_back(embedding.image_embed);
  in.push_back(embedding.high_res_feats_0);
  in.push_back(embedding.high_res_feats_1);
  in.push_back(Tensor::Float({n, 1, 2}, std::move(coords)));
  in.push_back(Tensor::Float({n, 1}, std::vector<float>(static_cast<size_t>(n), 1.0f)));
  in.push_back(Tensor::Float({n, 1, 256, 256}, std::vector<float>(static_cast<size_t>(n) * 65536)));
  in.push_back(Tensor::Float({n}, std::vector<float>(static_cast<size_t>(n), 0.0f)));
  const std::vector<Tensor> out = model_->Run(in);
  const Tensor& masks = out[0];
  const Tensor& iou = out[1];
  const std::string file = model_->path().string();
  if (masks.shape[0] != n || masks.shape[1] < 1 || masks.shape[2] < 1 || masks.shape[3] < 1)
    throw Error("ONNX model " + file + ": masks has shape " + ShapeText(masks.shape) +
                ", expected [" + std::to_string(n) + ", m, h, w] for " + std::to_string(n) +
                " prompts");
  const int64_t m = masks.shape[1];
  if (iou.shape[0] != n || iou.shape[1] != m)
    throw Error("ONNX model " + file + ": iou_predictions has shape " + ShapeText(iou.shape) +
                ", expected [" + std::to_string(n) + ", " + std::to_string(m) + "]");
  const int h = static_cast<int>(masks.shape[2]), w = static_cast<int>(masks.shape[3]);
  result.masks_per_point = static_cast<int>(m);
  result.logits.reserve(static_cast<size_t>(n * m));
  result.iou_predictions.reserve(static_cast<size_t>(n * m));
  for (int64_t k = 0; k < n * m; ++k) {
    // Wraps the tensor's memory (no copy); Sam2UpsampleLogits writes a new map.
    const cv::Mat low(h, w, CV_32F,
                      const_cast<float*>(masks.f.data() + static_cast<size_t>(k) * h * w));
    result.logits.push_back(Sam2UpsampleLogits(low, image_size, kSam2InputSize));
    result.iou_predictions.push_back(iou.f[static_cast<size_t>(k)]);
  }
  return result;
}

}  // namespace underloc::onnx
