#include "underloc/onnx/superpoint.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/onnx/xfeat.h"

namespace underloc::onnx {

namespace fs = std::filesystem;

void SuperPointPostOptions::Check() const {
  if (nms_radius < 0 || nms_radius > 64)
    throw OptionError("superpoint.nms_radius must be in [0, 64]");
  if (!(detection_threshold >= 0)) throw OptionError("superpoint.detection_threshold must be >= 0");
  if (remove_borders < 0) throw OptionError("superpoint.remove_borders must be >= 0");
  if (max_keypoints == 0 || max_keypoints < -1)
    throw OptionError("superpoint.max_keypoints must be -1 (all) or >= 1");
}

namespace {
cv::Mat MaxPool(const cv::Mat& m, int r) {
  cv::Mat out;
  // cv::dilate pads with -inf for a max filter (as max_pool2d's implicit padding).
  cv::dilate(m, out, cv::Mat::ones(2 * r + 1, 2 * r + 1, CV_8U), cv::Point(-1, -1), 1,
             cv::BORDER_CONSTANT, cv::Scalar(-std::numeric_limits<double>::infinity()));
  return out;
}
}  // namespace

cv::Mat SimpleNms(const cv::Mat& scores, int nms_radius) {
  if (scores.type() != CV_32F) throw Error("SimpleNms: scores must be CV_32F");
  if (nms_radius <= 0) return scores.clone();
  const cv::Mat zeros = cv::Mat::zeros(scores.size(), CV_32F);
  cv::Mat max_mask = scores == MaxPool(scores, nms_radius);  // CV_8U 0/255
  for (int it = 0; it < 2; ++it) {
    cv::Mat mf;
    max_mask.convertTo(mf, CV_32F, 1.0 / 255);
    cv::Mat supp_mask = MaxPool(mf, nms_radius) > 0;
    cv::Mat supp_scores = scores.clone();
    supp_scores.setTo(0, supp_mask);
    cv::Mat new_max = supp_scores == MaxPool(supp_scores, nms_radius);
    max_mask = max_mask | (new_max & ~supp_mask);
  }
  cv::Mat out = zeros.clone();
  scores.copyTo(out, max_mask);
  return out;
}

Detections DetectKeypoints(const cv::Mat& heatmap, const SuperPointPostOptions& options) {
  options.Check();
  cv::Mat s = SimpleNms(heatmap, options.nms_radius);
  const int b = options.remove_borders;
  struct Cand {
    float score;
    int idx;
  };
  std::vector<Cand> cands;
  for (int y = 0; y < s.rows; ++y) {
    if (y < b || y >= s.rows - b) continue;
    const float* row = s.ptr<float>(y);
    for (int x = b; x < s.cols - b; ++x)
      if (row[x] > options.detection_threshold) cands.push_back({row[x], y * s.cols + x});
  }
  std::stable_sort(cands.begin(), cands.end(),
                   [](const Cand& a, const Cand& c) { return a.score > c.score; });
  if (options.max_keypoints > 0 && static_cast<int>(cands.size()) > options.max_keypoints)
    cands.resize(options.max_keypoints);
  Detections d;
  for (const auto& c : cands) {
    d.keypoints.emplace_back(static_cast<float>(c.idx % s.cols),
                             static_cast<float>(c.idx / s.cols));
    d.scores.push_back(c.score);
  }
  return d;
}

cv::Mat HeatmapFromLogits(const float* logits, int hc, int wc) {
  cv::Mat out(hc * 8, wc * 8, CV_32F);
  const size_t plane = static_cast<size_t>(hc) * wc;
  for (int y = 0; y < hc; ++y) {
    for (int x = 0; x < wc; ++x) {
      const size_t at = static_cast<size_t>(y) * wc + x;
      float mx = -std::numeric_limits<float>::infinity();
      for (int c = 0; c < 65; ++c) mx = std::max(mx, logits[c * plane + at]);
      double sum = 0;
      for (int c = 0; c < 65; ++c)
        sum += std::exp(static_cast<double>(logits[c * plane + at] - mx));
      for (int c = 0; c < 64; ++c)
        out.at<float>(y * 8 + c / 8, x * 8 + c % 8) =
            static_cast<float>(std::exp(static_cast<double>(logits[c * plane + at] - mx)) / sum);
    }
  }
  return out;
}

cv::Mat SampleDescriptors(const float* desc, int d, int hc, int wc,
                          const std::vector<cv::Point2f>& keypoints, int s) {
  cv::Mat out(static_cast<int>(keypoints.size()), d, CV_32F);
  const double denx = wc * s - s / 2.0 - 0.5, deny = hc * s - s / 2.0 - 0.5;
  const size_t plane = static_cast<size_t>(hc) * wc;
  for (size_t k = 0; k < keypoints.size(); ++k) {
    // Normalised grid coordinate, then align_corners=True unnormalisation: ((g + 1) / 2)(size - 1).
    const double gx = 2.0 * (keypoints[k].x - s / 2.0 + 0.5) / denx - 1.0;
    const double gy = 2.0 * (keypoints[k].y - s / 2.0 + 0.5) / deny - 1.0;
    const double ix = (gx + 1.0) / 2.0 * (wc - 1), iy = (gy + 1.0) / 2.0 * (hc - 1);
    const int x0 = static_cast<int>(std::floor(ix)), y0 = static_cast<int>(std::floor(iy));
    const double fx = ix - x0, fy = iy - y0;
    const int xs[2] = {x0, x0 + 1}, ys[2] = {y0, y0 + 1};
    const double wx[2] = {1 - fx, fx}, wy[2] = {1 - fy, fy};
    float* row = out.ptr<float>(static_cast<int>(k));
    double norm2 = 0;
    for (int c = 0; c < d; ++c) {
      double v = 0;
      for (int a = 0; a < 2; ++a)
        for (int bb = 0; bb < 2; ++bb) {
          if (xs[bb] < 0 || xs[bb] >= wc || ys[a] < 0 || ys[a] >= hc) continue;  // zero padding
          v += wy[a] * wx[bb] * desc[c * plane + static_cast<size_t>(ys[a]) * wc + xs[bb]];
        }
      row[c] = static_cast<float>(v);
      norm2 += v * v;
    }
    const double n = std::max(std::sqrt(norm2), 1e-12);  // F.normalize eps
    for (int c = 0; c < d; ++c) row[c] = static_cast<float>(row[c] / n);
  }
  return out;
}

void SuperPointOptions::Check() const {
  if (model_path.empty() && model_dir.empty())
    throw OptionError("superpoint: model_path or model_dir (--models DIR) must be given");
  if (max_keypoints == 0 || max_keypoints < -1)
    throw OptionError("superpoint.max_keypoints must be -1 (all) or >= 1");
  if (resize_long_side != 0 && (resize_long_side < 16 || resize_long_side > 8192))
    throw OptionError("superpoint.resize_long_side must be 0 or in [16, 8192]");
  post.Check();
  session.Check();
}

SuperPointExtractor::SuperPointExtractor(const SuperPointOptions& options) : options_(options) {
  options_.Check();
  const fs::path path = !options_.model_path.empty()
                            ? fs::path(options_.model_path)
                            : FindModelFile(options_.model_dir, "superpoint", "superpoint");
  std::vector<TensorSpec> gin, gout;
  OnnxModel::Describe(path, &gin, &gout);
  const TensorSpec image{"image", ElementType::kFloat32, {1, 1, -1, -1}};
  std::vector<ModelContract> variants;
  {
    ModelContract c{"SuperPoint (sparse, LightGlue-ONNX)", {image}, {}};
    c.outputs = {{"keypoints", ElementType::kInt64, {1, -1, 2}},
                 {"scores", ElementType::kFloat32, {1, -1}},
                 {"descriptors", ElementType::kFloat32, {1, -1, -1}}};
    variants.push_back(c);
    c.outputs[0].type = ElementType::kFloat32;
    variants.push_back(c);
  }
  variants.push_back({"SuperPoint (dense heatmap)",
                      {image},
                      {{"scores", ElementType::kFloat32, {1, -1, -1}},
                       {"descriptors", ElementType::kFloat32, {1, -1, -1, -1}}}});
  variants.push_back({"SuperPoint (dense logits)",
                      {image},
                      {{"scores", ElementType::kFloat32, {1, 65, -1, -1}},
                       {"descriptors", ElementType::kFloat32, {1, -1, -1, -1}}}});
  const Layout layouts[] = {Layout::kSparse, Layout::kSparse, Layout::kDenseHeatmap,
                            Layout::kDenseLogits};
  std::string why;
  for (size_t k = 0; k < variants.size(); ++k) {
    const std::string m = OnnxModel::ContractMismatch(gin, gout, variants[k]);
    if (m.empty()) {
      layout_ = layouts[k];
      model_ = std::make_unique<OnnxModel>(path, variants[k], options_.session);
      model_id_ = ModelFileId(path);
      return;
    }
    why += "\n  " + variants[k].model + ": " + m;
  }
  throw Error("ONNX model " + path.string() +
              " fits no SuperPoint contract. The file has inputs: " + SpecsText(gin) +
              "; outputs: " + SpecsText(gout) + ". Tried:" + why);
}

LocalFeatures SuperPointExtractor::Extract(const PreparedImage& image) {
  if (image.gray.empty() || image.gray.type() != CV_8U)
    throw Error("superpoint: PreparedImage.gray must be an 8-bit grey image");
  const int w = image.gray.cols, h = image.gray.rows;
  const double scale = options_.resize_long_side > 0
                           ? static_cast<double>(options_.resize_long_side) / std::max(w, h)
                           : 1.0;
  const int in_w = std::max(8, static_cast<int>(std::lround(w * scale / 8.0)) * 8);
  const int in_h = std::max(8, static_cast<int>(std::lround(h * scale / 8.0)) * 8);
  const InputMapping map = InputMapping::Make(w, h, in_w, in_h, "stretch");
  const cv::Mat input = map.ToInput(image.gray);
  std::vector<float> buf(static_cast<size_t>(in_w) * in_h);
  for (int y = 0; y < in_h; ++y)
    for (int x = 0; x < in_w; ++x)
      buf[static_cast<size_t>(y) * in_w + x] = input.at<uchar>(y, x) / 255.f;
  const auto out = model_->Run({Tensor::Float({1, 1, in_h, in_w}, std::move(buf))});

  LocalFeatures f;
  f.type = "superpoint";
  f.frame = image.frame;
  std::vector<cv::Point2f> kin;
  if (layout_ == Layout::kSparse) {
    const Tensor& kp = out[0];
    const Tensor& sc = out[1];
    const Tensor& de = out[2];
    const int64_t n = kp.shape[1];
    if (sc.shape[1] != n || de.shape[1] != n)
      throw Error("ONNX model " + model_->path().string() +
                  ": keypoints, scores and descriptors differ in length");
    const int d = static_cast<int>(de.shape[2]);
    std::vector<int> order(static_cast<size_t>(n));
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return sc.f[a] > sc.f[b]; });
    if (options_.max_keypoints > 0 && static_cast<int>(order.size()) > options_.max_keypoints)
      order.resize(options_.max_keypoints);
    f.descriptors.create(static_cast<int>(order.size()), d, CV_32F);
    for (size_t k = 0; k < order.size(); ++k) {
      const int i = order[k];
      const double x =
          kp.type == ElementType::kInt64 ? static_cast<double>(kp.i[2 * i]) : kp.f[2 * i];
      const double y =
          kp.type == ElementType::kInt64 ? static_cast<double>(kp.i[2 * i + 1]) : kp.f[2 * i + 1];
      const cv::Point2d p = map.InputToWorking({x, y});
      f.keypoints.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
      f.scores.push_back(sc.f[i]);
      std::copy(de.f.begin() + static_cast<size_t>(i) * d,
                de.f.begin() + static_cast<size_t>(i + 1) * d,
                f.descriptors.ptr<float>(static_cast<int>(k)));
    }
    return f;
  }
  cv::Mat heat;
  if (layout_ == Layout::kDenseHeatmap) {
    const Tensor& sc = out[0];
    heat = cv::Mat(static_cast<int>(sc.shape[1]), static_cast<int>(sc.shape[2]), CV_32F,
                   const_cast<float*>(sc.f.data()))
               .clone();
  } else {
    const Tensor& sc = out[0];
    heat = HeatmapFromLogits(sc.f.data(), static_cast<int>(sc.shape[2]),
                             static_cast<int>(sc.shape[3]));
  }
  const Tensor& de = out[1];
  const int d = static_cast<int>(de.shape[1]), hc = static_cast<int>(de.shape[2]),
            wc = static_cast<int>(de.shape[3]);
  SuperPointPostOptions post = options_.post;
  post.max_keypoints = options_.max_keypoints;
  const Detections det = DetectKeypoints(heat, post);
  f.descriptors = SampleDescriptors(de.f.data(), d, hc, wc, det.keypoints, 8);
  f.scores = det.scores;
  for (const auto& k : det.keypoints) {
    const cv::Point2d p = map.InputToWorking({k.x, k.y});
    f.keypoints.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
  }
  return f;
}

LightGlueEndToEnd::LightGlueEndToEnd(const fs::path& path, int input_width, int input_height,
                                     const SessionOptions& session) {
  ModelContract c;
  c.model = "LightGlue-ONNX end-to-end (SuperPoint + LightGlue)";
  c.inputs = {{"images", ElementType::kFloat32, {-1, 1, -1, -1}}};
  c.outputs = {{"keypoints", ElementType::kInt64, {-1, -1, 2}},
               {"matches", ElementType::kInt64, {-1, 3}},
               {"mscores", ElementType::kFloat32, {-1}}};
  std::vector<TensorSpec> gin, gout;
  OnnxModel::Describe(path, &gin, &gout);
  for (const auto& s : gout)
    if (s.name == "keypoints" && s.type == ElementType::kFloat32) c.outputs[0].type = s.type;
  model_ = std::make_unique<OnnxModel>(path, c, session);
  const auto dims = model_->InputDims("images");
  in_w_ = input_width > 0 ? input_width : static_cast<int>(dims[3]);
  in_h_ = input_height > 0 ? input_height : static_cast<int>(dims[2]);
  if (in_w_ <= 0 || in_h_ <= 0 || in_w_ % 8 || in_h_ % 8)
    throw Error("ONNX model " + path.string() +
                ": input size must be given as multiples of 8 (the " + "model has " +
                ShapeText(dims) + ")");
}

std::vector<PairMatches> LightGlueEndToEnd::MatchPairs(const std::vector<cv::Mat>& first,
                                                       const std::vector<cv::Mat>& second) const {
  if (first.size() != second.size() || first.empty())
    throw Error("LightGlueEndToEnd: need as many first as second images (and at least one pair)");
  const size_t pairs = first.size();
  const size_t plane = static_cast<size_t>(in_w_) * in_h_;
  std::vector<float> buf(2 * pairs * plane);
  std::vector<InputMapping> maps;
  for (size_t b = 0; b < 2 * pairs; ++b) {
    const cv::Mat& img = (b % 2 == 0) ? first[b / 2] : second[b / 2];
    if (img.type() != CV_8U) throw Error("LightGlueEndToEnd: images must be 8-bit grey");
    maps.push_back(InputMapping::Make(img.cols, img.rows, in_w_, in_h_, "stretch"));
    const cv::Mat in = maps.back().ToInput(img);
    for (int y = 0; y < in_h_; ++y)
      for (int x = 0; x < in_w_; ++x)
        buf[b * plane + static_cast<size_t>(y) * in_w_ + x] = in.at<uchar>(y, x) / 255.f;
  }
  const auto out = model_->Run(
      {Tensor::Float({static_cast<int64_t>(2 * pairs), 1, in_h_, in_w_}, std::move(buf))});
  const Tensor& kp = out[0];
  const Tensor& m = out[1];
  const Tensor& s = out[2];
  if (kp.shape[0] != static_cast<int64_t>(2 * pairs))
    throw Error("ONNX model " + model_->path().string() + ": keypoints batch " +
                std::to_string(kp.shape[0]) + " != " + std::to_string(2 * pairs));
  const int64_t n = kp.shape[1];
  std::vector<PairMatches> result(pairs);
  for (size_t b = 0; b < 2 * pairs; ++b) {
    auto& dst = (b % 2 == 0) ? result[b / 2].keypoints0 : result[b / 2].keypoints1;
    for (int64_t k = 0; k < n; ++k) {
      const size_t at = (b * n + k) * 2;
      const double x = kp.type == ElementType::kInt64 ? static_cast<double>(kp.i[at]) : kp.f[at];
      const double y =
          kp.type == ElementType::kInt64 ? static_cast<double>(kp.i[at + 1]) : kp.f[at + 1];
      const cv::Point2d p = maps[b].InputToWorking({x, y});
      dst.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
    }
  }
  for (int64_t k = 0; k < m.shape[0]; ++k) {
    const int64_t batch = m.i[3 * k], i0 = m.i[3 * k + 1], i1 = m.i[3 * k + 2];
    if (batch < 0 || batch >= static_cast<int64_t>(pairs) || i0 < 0 || i0 >= n || i1 < 0 || i1 >= n)
      throw Error("ONNX model " + model_->path().string() + ": match row (" +
                  std::to_string(batch) + ", " + std::to_string(i0) + ", " + std::to_string(i1) +
                  ") out of range");
    result[batch].matches.push_back({static_cast<int>(i0), static_cast<int>(i1), s.f[k]});
  }
  return result;
}

}  // namespace underloc::onnx
