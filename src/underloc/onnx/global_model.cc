#include "underloc/onnx/global_model.h"

#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/onnx/xfeat.h"

namespace underloc::onnx {

std::vector<std::string> GlobalPresetNames() {
  return {"megaloc",  "megaloc-native", "megaloc-colmap", "mixvpr",
          "cosplace", "netvlad",        "cricavpr",       "custom"};
}

GlobalModelOptions GlobalPreset(const std::string& preset) {
  GlobalModelOptions o;
  o.preset = preset;
  auto fixed = [&](int w, int h, int dim) {
    o.size_policy = "fixed";
    o.width = w;
    o.height = h;
    o.dim = dim;
  };
  if (preset == "megaloc") {
    fixed(322, 322, 8448);
  } else if (preset == "megaloc-native") {
    o.size_policy = "multiple";
    o.multiple = 14;
    o.dim = 8448;
  } else if (preset == "megaloc-colmap") {
    fixed(518, 518, 8448);
    o.normalize = false;
  } else if (preset == "mixvpr") {
    fixed(320, 320, 4096);
  } else if (preset == "cosplace") {
    fixed(512, 512, 0);
  } else if (preset == "netvlad") {
    fixed(640, 480, 4096);
  } else if (preset == "cricavpr") {
    fixed(224, 224, 10752);
  } else if (preset != "custom") {
    std::string known;
    for (const auto& n : GlobalPresetNames()) known += (known.empty() ? "" : ", ") + n;
    throw OptionError("global model preset '" + preset + "' is unknown; known: " + known);
  }
  return o;
}

void GlobalModelOptions::Check() const {
  if (model_path.empty()) throw OptionError("global model: model_path must be given");
  if (size_policy != "fixed" && size_policy != "multiple")
    throw OptionError("global model: size_policy must be fixed or multiple, got '" + size_policy +
                      "'");
  if (size_policy == "fixed" && (width < 1 || height < 1 || width > 8192 || height > 8192))
    throw OptionError(
        "global model: width and height must be in [1, 8192] for size_policy fixed, got " +
        std::to_string(width) + "x" + std::to_string(height));
  if (size_policy == "multiple" && (multiple < 1 || multiple > 1024))
    throw OptionError("global model: multiple must be in [1, 1024]");
  for (float s : std)
    if (!(s > 0)) throw OptionError("global model: std entries must be > 0");
  if (channel_order != "rgb" && channel_order != "bgr")
    throw OptionError("global model: channel_order must be rgb or bgr, got '" + channel_order +
                      "'");
  if (dim < 0) throw OptionError("global model: dim must be >= 0");
  session.Check();
}

GlobalDescriptorModel::GlobalDescriptorModel(const GlobalModelOptions& options)
    : options_(options) {
  options_.Check();
  std::vector<TensorSpec> gin, gout;
  OnnxModel::Describe(options_.model_path, &gin, &gout);
  ModelContract c;
  c.model = "global descriptor (" + options_.preset + ")";
  std::string in_name = options_.input_name, out_name = options_.output_name;
  if (in_name.empty()) {
    if (gin.size() != 1)
      throw Error("ONNX model " + options_.model_path + " has " + std::to_string(gin.size()) +
                  " inputs (" + SpecsText(gin) + "); a global model has one (or set input_name)");
    in_name = gin[0].name;
  }
  if (out_name.empty()) {
    if (gout.empty()) throw Error("ONNX model " + options_.model_path + " has no output");
    out_name = gout[0].name;
  }
  std::vector<int64_t> in_dims = {-1, 3, -1, -1};
  if (options_.size_policy == "fixed") {
    in_dims[2] = options_.height;
    in_dims[3] = options_.width;
  }
  c.inputs = {{in_name, ElementType::kFloat32, in_dims}};
  int out_rank = 2;
  for (const auto& s : gout)
    if (s.name == out_name) out_rank = static_cast<int>(s.dims.size());
  const int64_t d = options_.dim > 0 ? options_.dim : -1;
  c.outputs = {{out_name, ElementType::kFloat32,
                out_rank == 1 ? std::vector<int64_t>{d} : std::vector<int64_t>{-1, d}}};
  model_ = std::make_unique<OnnxModel>(options_.model_path, c, options_.session);
  dim_ = options_.dim;
}

GlobalDescriptorModel::~GlobalDescriptorModel() = default;

Tensor GlobalDescriptorModel::Preprocess(const cv::Mat& bgr) const {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw Error("global model: expected an 8-bit BGR image");
  int w = options_.width, h = options_.height;
  if (options_.size_policy == "multiple") {
    const int m = options_.multiple;
    w = std::max(m, static_cast<int>(std::lround(static_cast<double>(bgr.cols) / m)) * m);
    h = std::max(m, static_cast<int>(std::lround(static_cast<double>(bgr.rows) / m)) * m);
  }
  const InputMapping map = InputMapping::Make(bgr.cols, bgr.rows, w, h, "stretch");
  const cv::Mat in = map.ToInput(bgr);
  const float* mean = options_.normalize ? options_.mean.data() : nullptr;
  const float* sd = options_.normalize ? options_.std.data() : nullptr;
  return Tensor::Float({1, 3, h, w}, BgrToNchw(in, options_.channel_order == "rgb", mean, sd));
}

Eigen::VectorXf GlobalDescriptorModel::Describe(const cv::Mat& bgr) const {
  const auto out = model_->Run({Preprocess(bgr)});
  const Tensor& t = out[0];
  if (t.shape.size() == 2 && t.shape[0] != 1)
    throw Error("ONNX model " + options_.model_path + ": output batch is " +
                std::to_string(t.shape[0]) + ", expected 1");
  Eigen::VectorXf v =
      Eigen::Map<const Eigen::VectorXf>(t.f.data(), static_cast<Eigen::Index>(t.f.size()));
  if (options_.dim > 0 && v.size() != options_.dim)
    throw Error("ONNX model " + options_.model_path + ": descriptor has " +
                std::to_string(v.size()) + " values, preset " + options_.preset + " expects " +
                std::to_string(options_.dim));
  if (!v.allFinite())
    throw Error("ONNX model " + options_.model_path + ": descriptor is not finite");
  if (options_.l2_normalize) {
    const float n = v.norm();
    if (n > 0) v /= n;
  }
  return v;
}

namespace fs = std::filesystem;

fs::path ResolveGlobalModelFile(const GlobalOptions& o) {
  if (!o.model.model_path.empty()) {
    if (!fs::is_regular_file(o.model.model_path))
      throw Error("global model file not found: " + o.model.model_path + " (--global-model)");
    return o.model.model_path;
  }
  const std::string family = o.type.substr(0, o.type.find('-'));
  if (o.model.model_dir.empty())
    throw Error("global descriptor '" + o.type + "' needs its model file: --global-model FILE, " +
                "or --models DIR holding one " + family + "*.onnx");
  std::vector<fs::path> found;
  if (fs::is_directory(o.model.model_dir))
    for (const auto& e : fs::directory_iterator(o.model.model_dir)) {
      const std::string n = e.path().filename().string();
      if (e.is_regular_file() && e.path().extension() == ".onnx" && n.rfind(family, 0) == 0)
        found.push_back(e.path());
    }
  std::sort(found.begin(), found.end());
  if (found.size() != 1) {
    std::ostringstream m;
    m << "global descriptor '" << o.type << "': " << found.size() << " files " << family
      << "*.onnx in " << o.model.model_dir;
    for (std::size_t i = 0; i < found.size(); ++i)
      m << (i == 0 ? " (" : ", ") << found[i].filename().string()
        << (i + 1 == found.size() ? ")" : "");
    m << "; name one with --global-model FILE";
    throw Error(m.str());
  }
  return found[0];
}

namespace {

GlobalModelOptions ModelOptions(const GlobalOptions& g, const fs::path& file) {
  GlobalModelOptions o = GlobalPreset(g.type);
  const auto& m = g.model;
  o.model_path = file.string();
  if (m.width > 0) {
    o.size_policy = "fixed";
    o.width = m.width;
    o.height = m.height;
  }
  if (m.multiple > 0) {
    o.size_policy = "multiple";
    o.multiple = m.multiple;
  }
  if (g.type == "custom" && m.width == 0 && m.multiple == 0)
    throw OptionError("global descriptor 'custom' needs --global-width/--global-height or " +
                      std::string("--global-multiple"));
  if (!m.mean.empty()) std::copy(m.mean.begin(), m.mean.end(), o.mean.begin());
  if (!m.std.empty()) std::copy(m.std.begin(), m.std.end(), o.std.begin());
  if (!m.channel_order.empty()) o.channel_order = m.channel_order;
  if (!m.output_name.empty()) o.output_name = m.output_name;
  o.session.threads = m.threads;
  o.session.provider = m.provider;
  return o;
}

std::string Num(float v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

class OnnxGlobal final : public GlobalDescriptor {
 public:
  explicit OnnxGlobal(const GlobalOptions& g) : name_(g.type) {
    const fs::path file = ResolveGlobalModelFile(g);
    const GlobalModelOptions o = ModelOptions(g, file);
    model_ = std::make_unique<GlobalDescriptorModel>(o);
    std::ostringstream t;
    t << name_ << ",";
    if (o.size_policy == "fixed")
      t << o.width << "x" << o.height;
    else
      t << "mult" << o.multiple;
    t << "," << o.channel_order;
    if (o.normalize)
      t << ",mean" << Num(o.mean[0]) << "/" << Num(o.mean[1]) << "/" << Num(o.mean[2]) << ",std"
        << Num(o.std[0]) << "/" << Num(o.std[1]) << "/" << Num(o.std[2]);
    if (!o.output_name.empty()) t << ",out=" << o.output_name;
    t << ",model=" << ModelFileId(file);
    tag_ = t.str();
  }
  std::string Name() const override { return name_; }
  std::string Tag() const override { return tag_; }
  bool UsesImage() const override { return true; }
  int Dim() const override { return model_->dim(); }
  Eigen::VectorXf Describe(const PreparedImage& image, const LocalFeatures&) const override {
    return model_->Describe(image.bgr);
  }

 private:
  std::string name_, tag_;
  std::unique_ptr<GlobalDescriptorModel> model_;
};

}  // namespace

std::unique_ptr<GlobalDescriptor> CreateGlobalDescriptorAdapter(const GlobalOptions& options) {
  return std::make_unique<OnnxGlobal>(options);
}

}  // namespace underloc::onnx
