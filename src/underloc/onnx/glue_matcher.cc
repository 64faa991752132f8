#include "underloc/onnx/glue_matcher.h"

#include <algorithm>
#include <filesystem>

#include "underloc/core/error.h"
#include "underloc/onnx/xfeat.h"

namespace underloc::onnx {

namespace fs = std::filesystem;

std::vector<float> NormalizeKeypoints(const std::vector<cv::Point2f>& kpts, int width, int height,
                                      const std::string& mode) {
  if (width <= 0 || height <= 0)
    throw Error("NormalizeKeypoints: image size must be positive (is the feature frame set?)");
  std::vector<float> out(kpts.size() * 2);
  const double w = width, h = height;
  const double scale = std::max(w, h) / 2.0;
  for (size_t k = 0; k < kpts.size(); ++k) {
    double x = kpts[k].x, y = kpts[k].y;
    if (mode == "lightglue") {
      x = (x - w / 2) / scale;
      y = (y - h / 2) / scale;
    } else if (mode == "corners") {
      x = 2 * x / w - 1;
      y = 2 * y / h - 1;
    } else if (mode != "none") {
      throw OptionError("keypoint_norm must be lightglue, corners or none, got '" + mode + "'");
    }
    out[2 * k] = static_cast<float>(x);
    out[2 * k + 1] = static_cast<float>(y);
  }
  return out;
}

void GlueOptions::Check(const std::string& who) const {
  if (model_path.empty() && model_dir.empty())
    throw OptionError(who + ": model_path or model_dir (--models DIR) must be given");
  if (keypoint_norm != "lightglue" && keypoint_norm != "corners" && keypoint_norm != "none")
    throw OptionError(who + ".keypoint_norm must be lightglue, corners or none, got '" +
                      keypoint_norm + "'");
  if (!(min_score >= 0 && min_score <= 1)) throw OptionError(who + ".min_score must be in [0, 1]");
  session.Check();
}

namespace {
const TensorSpec* FindSpec(const std::vector<TensorSpec>& specs, const std::string& name) {
  for (const auto& s : specs)
    if (s.name == name) return &s;
  return nullptr;
}

std::vector<float> DescriptorBuffer(const LocalFeatures& f) {
  cv::Mat d = f.descriptors.isContinuous() ? f.descriptors : f.descriptors.clone();
  return std::vector<float>(d.ptr<float>(), d.ptr<float>() + d.total());
}

void CheckFeaturesFor(const LocalFeatures& f, int dim, const std::string& who, const char* side) {
  if (f.size() == 0) return;
  if (f.descriptors.type() != CV_32F || f.descriptors.rows != f.size())
    throw Error(who + ": " + side + " features (" + f.type +
                ") need one float descriptor row per keypoint");
  if (dim > 0 && f.descriptors.cols != dim)
    throw Error(who + ": " + side + " descriptors are " + std::to_string(f.descriptors.cols) +
                "-d (" + f.type + "), the model takes " + std::to_string(dim) + "-d");
}
}  // namespace

GlueMatcher::GlueMatcher(const GlueOptions& options, std::string name)
    : options_(options), name_(std::move(name)) {
  options_.Check(name_);
  const fs::path path = !options_.model_path.empty()
                            ? fs::path(options_.model_path)
                            : FindModelFile(options_.model_dir, name_, name_);
  std::vector<TensorSpec> gin, gout;
  OnnxModel::Describe(path, &gin, &gout);
  ModelContract c;
  c.inputs = {{"kpts0", ElementType::kFloat32, {1, -1, 2}},
              {"kpts1", ElementType::kFloat32, {1, -1, 2}},
              {"desc0", ElementType::kFloat32, {1, -1, -1}},
              {"desc1", ElementType::kFloat32, {1, -1, -1}}};
  // Output names: LighterGlue's `matches`/`scores` or LightGlue's `matches0`/`mscores0`.
  std::string matches_name, scores_name;
  if (FindSpec(gout, "matches")) {
    matches_name = "matches";
    scores_name = "scores";
  } else if (FindSpec(gout, "matches0")) {
    matches_name = "matches0";
    scores_name = "mscores0";
  } else {
    throw Error("ONNX model " + path.string() + " fits no " + name_ + " layout: it has outputs " +
                SpecsText(gout) +
                "; expected matches + scores (LighterGlue) or matches0 + mscores0 (LightGlue)");
  }
  const TensorSpec* size0 = FindSpec(gin, "image_size0");
  if (size0) {
    layout_ = Layout::kColmap;
    c.model = "LightGlue (COLMAP)";
    size_is_float_ = size0->type == ElementType::kFloat32;
    size_rank_ = static_cast<int>(size0->dims.size());
    const std::vector<int64_t> sd =
        size_rank_ == 1 ? std::vector<int64_t>{2} : std::vector<int64_t>{1, 2};
    const ElementType st = size_is_float_ ? ElementType::kFloat32 : ElementType::kInt64;
    c.inputs.push_back({"image_size0", st, sd});
    c.inputs.push_back({"image_size1", st, sd});
  } else if (matches_name == "matches") {
    layout_ = Layout::kLighterGlue;
    c.model = "LighterGlue matcher";
  } else {
    layout_ = Layout::kLightGlueOnnx;
    c.model = "LightGlue (LightGlue-ONNX)";
  }
  // LightGlue's matches0 either lists pairs [M, 2] or holds one entry per keypoint of image 0
  // ([N0] / [1, N0]); LighterGlue's matches always lists pairs.
  const TensorSpec* m0 = FindSpec(gout, matches_name);
  matches_per_keypoint_ = matches_name == "matches0" && !(m0->dims.size() == 2 && m0->dims[1] == 2);
  if (!matches_per_keypoint_) {
    c.outputs = {{matches_name, ElementType::kInt64, {-1, 2}},
                 {scores_name, ElementType::kFloat32, {-1}}};
  } else {
    std::vector<int64_t> d(m0->dims.size() == 1 ? 1 : 2, -1);
    if (d.size() == 2) d[0] = 1;
    c.outputs = {{matches_name, ElementType::kInt64, d}, {scores_name, ElementType::kFloat32, d}};
  }
  model_ = std::make_unique<OnnxModel>(path, c, options_.session);
  const auto dd = model_->InputDims("desc0");
  dim_ = dd[2] > 0 ? static_cast<int>(dd[2]) : -1;
  model_id_ = ModelFileId(path);
}

std::vector<FeatureMatch> GlueMatcher::Match(const LocalFeatures& a, const LocalFeatures& b) const {
  CheckFeaturesFor(a, dim_, name_, "first");
  CheckFeaturesFor(b, dim_, name_, "second");
  if (a.size() == 0 || b.size() == 0) return {};
  if (a.descriptors.cols != b.descriptors.cols)
    throw Error(name_ + ": descriptor widths differ (" + std::to_string(a.descriptors.cols) +
                " vs " + std::to_string(b.descriptors.cols) + ")");
  const int d = a.descriptors.cols;
  const std::string norm = layout_ == Layout::kColmap ? "none" : options_.keypoint_norm;
  std::vector<Tensor> in;
  for (const LocalFeatures* f : {&a, &b})
    in.push_back(Tensor::Float(
        {1, f->size(), 2},
        NormalizeKeypoints(f->keypoints, f->frame.work_width, f->frame.work_height, norm)));
  for (const LocalFeatures* f : {&a, &b})
    in.push_back(Tensor::Float({1, f->size(), d}, DescriptorBuffer(*f)));
  if (layout_ == Layout::kColmap) {
    for (const LocalFeatures* f : {&a, &b}) {
      std::vector<int64_t> shape =
          size_rank_ == 1 ? std::vector<int64_t>{2} : std::vector<int64_t>{1, 2};
      if (size_is_float_)
        in.push_back(Tensor::Float(shape, {static_cast<float>(f->frame.work_width),
                                           static_cast<float>(f->frame.work_height)}));
      else
        in.push_back(Tensor::Int64(shape, {f->frame.work_width, f->frame.work_height}));
    }
  }
  const auto out = model_->Run(in);
  const Tensor& m = out[0];
  const Tensor& s = out[1];
  const std::string file = model_->path().string();
  std::vector<FeatureMatch> result;
  auto add = [&](int64_t i0, int64_t i1, float score) {
    if (i0 < 0 || i0 >= a.size() || i1 < 0 || i1 >= b.size())
      throw Error("ONNX model " + file + ": match (" + std::to_string(i0) + ", " +
                  std::to_string(i1) + ") out of range");
    if (score >= options_.min_score)
      result.push_back({static_cast<int>(i0), static_cast<int>(i1), score});
  };
  if (matches_per_keypoint_) {
    if (m.numel() != a.size() || s.numel() != a.size())
      throw Error("ONNX model " + file + ": " + model_->contract().outputs[0].name + " has " +
                  std::to_string(m.numel()) + " entries for " + std::to_string(a.size()) +
                  " keypoints");
    for (int64_t k = 0; k < m.numel(); ++k)
      if (m.i[k] >= 0) add(k, m.i[k], s.f[k]);
  } else {
    if (s.numel() != m.shape[0])
      throw Error("ONNX model " + file + ": " + std::to_string(m.shape[0]) + " matches but " +
                  std::to_string(s.numel()) + " scores");
    for (int64_t k = 0; k < m.shape[0]; ++k) add(m.i[2 * k], m.i[2 * k + 1], s.f[k]);
  }
  std::sort(result.begin(), result.end(),
            [](const FeatureMatch& x, const FeatureMatch& y) { return x.i0 < y.i0; });
  return result;
}

}  // namespace underloc::onnx
