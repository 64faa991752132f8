#include "underloc/onnx/xfeat.h"

#include <algorithm>
#include <map>
#include <mutex>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <regex>
#include <tuple>

#include "underloc/core/error.h"
#include "underloc/onnx/model_registry.h"

namespace underloc::onnx {

namespace fs = std::filesystem;

InputMapping InputMapping::Make(int work_width, int work_height, int input_width, int input_height,
                                const std::string& orientation) {
  if (work_width <= 0 || work_height <= 0 || input_width <= 0 || input_height <= 0)
    throw Error("InputMapping: sizes must be positive");
  if (orientation != "auto" && orientation != "stretch")
    throw OptionError("orientation must be auto or stretch, got '" + orientation + "'");
  InputMapping m;
  m.work_width = work_width;
  m.work_height = work_height;
  m.input_width = input_width;
  m.input_height = input_height;
  const bool work_landscape = work_width > work_height;
  const bool work_portrait = work_width < work_height;
  const bool in_landscape = input_width > input_height;
  const bool in_portrait = input_width < input_height;
  m.transposed =
      orientation == "auto" && ((work_landscape && in_portrait) || (work_portrait && in_landscape));
  const int tw = m.transposed ? work_height : work_width;
  const int th = m.transposed ? work_width : work_height;
  m.sx = static_cast<double>(input_width) / tw;
  m.sy = static_cast<double>(input_height) / th;
  return m;
}

cv::Point2d InputMapping::InputToWorking(cv::Point2d p) const {
  const cv::Point2d t((p.x + 0.5) / sx - 0.5, (p.y + 0.5) / sy - 0.5);
  return transposed ? cv::Point2d(t.y, t.x) : t;
}

cv::Point2d InputMapping::WorkingToInput(cv::Point2d p) const {
  const cv::Point2d t = transposed ? cv::Point2d(p.y, p.x) : p;
  return {(t.x + 0.5) * sx - 0.5, (t.y + 0.5) * sy - 0.5};
}

cv::Mat InputMapping::ToInput(const cv::Mat& working) const {
  if (working.cols != work_width || working.rows != work_height)
    throw Error("InputMapping: image is " + std::to_string(working.cols) + "x" +
                std::to_string(working.rows) + ", mapping made for " + std::to_string(work_width) +
                "x" + std::to_string(work_height));
  cv::Mat t = transposed ? working.t() : working;
  if (t.cols == input_width && t.rows == input_height) return t.clone();
  const bool shrink = input_width < t.cols && input_height < t.rows;
  cv::Mat out;
  cv::resize(t, out, cv::Size(input_width, input_height), 0, 0,
             shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

std::vector<float> BgrToNchw(const cv::Mat& bgr, bool rgb, const float mean[3],
                             const float std[3]) {
  if (bgr.type() != CV_8UC3) throw Error("BgrToNchw: expected an 8-bit 3-channel image");
  const int h = bgr.rows, w = bgr.cols;
  std::vector<float> out(static_cast<size_t>(3) * h * w);
  for (int y = 0; y < h; ++y) {
    const cv::Vec3b* row = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        const int src = rgb ? 2 - c : c;
        float v = row[x][src] / 255.f;
        if (mean) v -= mean[c];
        if (std) v /= std[c];
        out[(static_cast<size_t>(c) * h + y) * w + x] = v;
      }
    }
  }
  return out;
}

void XFeatOptions::Check() const {
  if (model_path.empty() && model_dir.empty())
    throw OptionError("xfeat: model_path or model_dir (--models DIR) must be given");
  if (max_keypoints < 16 || max_keypoints > 100000)
    throw OptionError("xfeat.max_keypoints must be in [16, 100000], got " +
                      std::to_string(max_keypoints));
  if (orientation != "auto" && orientation != "stretch")
    throw OptionError("xfeat.orientation must be auto or stretch, got '" + orientation + "'");
  session.Check();
}

fs::path FindModelFile(const fs::path& dir, const std::string& prefix, const std::string& what) {
  if (!fs::is_directory(dir)) throw Error(what + ": model folder not found: " + dir.string());
  std::vector<fs::path> hits;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (e.is_regular_file() && name.rfind(prefix, 0) == 0 && e.path().extension() == ".onnx")
      hits.push_back(e.path());
  }
  if (hits.empty())
    throw Error(what + ": no " + prefix + "*.onnx in " + dir.string() +
                " (see `underloc models` for where to get it)");
  std::sort(hits.begin(), hits.end());
  return hits.front();
}

std::string ModelFileId(const fs::path& path) {
  // Cache key: absolute path, size, modification time; value: the sha256 hex.
  using Key = std::tuple<std::string, std::uintmax_t, fs::file_time_type::rep>;
  static std::mutex mutex;
  static std::map<Key, std::string> cache;
  std::error_code ec;
  const std::uintmax_t size = fs::file_size(path, ec);
  const auto mtime = ec ? 0 : fs::last_write_time(path, ec).time_since_epoch().count();
  if (ec) throw Error("cannot read model file " + path.string() + ": " + ec.message());
  const Key key{fs::absolute(path).lexically_normal().string(), size, mtime};
  // Hashing under the lock: concurrent constructions of the same model wait for one hash.
  std::lock_guard lock(mutex);
  auto it = cache.find(key);
  if (it == cache.end()) it = cache.emplace(key, Sha256File(path)).first;
  return path.filename().string() + "@" + it->second.substr(0, 16);
}

fs::path FindXFeatModel(const fs::path& dir, int max_keypoints) {
  if (!fs::is_directory(dir)) throw Error("xfeat: model folder not found: " + dir.string());
  static const std::regex re("xfeat_([0-9]+)_.*\\.onnx");
  std::vector<std::pair<int, fs::path>> found;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::smatch m;
    const std::string name = e.path().filename().string();
    if (e.is_regular_file() && std::regex_match(name, m, re))
      found.emplace_back(std::stoi(m[1].str()), e.path());
  }
  if (found.empty())
    throw Error("xfeat: no xfeat_<K>_<W>x<H>.onnx in " + dir.string() +
                " (see `underloc models` for where to get it)");
  std::sort(found.begin(), found.end());
  const std::pair<int, fs::path>* best = nullptr;
  for (const auto& f : found)
    if (f.first <= max_keypoints) best = &f;  // largest K <= max (exact match included)
  return best ? best->second : found.front().second;
}

XFeatExtractor::XFeatExtractor(const XFeatOptions& options) : options_(options) {
  options_.Check();
  const fs::path path = !options_.model_path.empty()
                            ? fs::path(options_.model_path)
                            : FindXFeatModel(options_.model_dir, options_.max_keypoints);
  ModelContract c;
  c.model = "XFeat extractor";
  c.inputs = {{"images", ElementType::kFloat32, {1, 3, -1, -1}}};
  c.outputs = {{"keypoints", ElementType::kFloat32, {-1, 2}},
               {"descriptors", ElementType::kFloat32, {-1, -1}},
               {"scores", ElementType::kFloat32, {-1}}};
  model_ = std::make_unique<OnnxModel>(path, c, options_.session);
  const auto dims = model_->InputDims("images");
  if (dims[2] <= 0 || dims[3] <= 0)
    throw Error("ONNX model " + path.string() +
                ": XFeat input 'images' must have a fixed size [1, 3, H, W], has " +
                ShapeText(dims));
  in_h_ = static_cast<int>(dims[2]);
  in_w_ = static_cast<int>(dims[3]);
  model_id_ = ModelFileId(path);
}

LocalFeatures XFeatExtractor::Extract(const PreparedImage& image) {
  if (image.bgr.empty() || image.bgr.type() != CV_8UC3)
    throw Error("xfeat: PreparedImage.bgr must be an 8-bit BGR image");
  const InputMapping map =
      InputMapping::Make(image.bgr.cols, image.bgr.rows, in_w_, in_h_, options_.orientation);
  const cv::Mat input = map.ToInput(image.bgr);
  std::vector<Tensor> in;
  in.push_back(Tensor::Float({1, 3, in_h_, in_w_}, BgrToNchw(input, true, nullptr, nullptr)));
  const std::vector<Tensor> out = model_->Run(in);
  const Tensor& kp = out[0];
  const Tensor& desc = out[1];
  const Tensor& sc = out[2];
  const int64_t n = kp.shape[0];
  if (desc.shape[0] != n || sc.shape[0] != n)
    throw Error("ONNX model " + model_->path().string() +
                ": keypoints, descriptors and scores differ in length (" + std::to_string(n) +
                ", " + std::to_string(desc.shape[0]) + ", " + std::to_string(sc.shape[0]) + ")");
  const int d = static_cast<int>(desc.shape[1]);
  // The graph resizes to multiples of 32 and multiplies by W/W32 (no half-pixel term).
  double cx = 0, cy = 0;
  if (options_.resize_correction) {
    const int w32 = in_w_ / 32 * 32, h32 = in_h_ / 32 * 32;
    if (w32 > 0) cx = 0.5 * (static_cast<double>(in_w_) / w32 - 1.0);
    if (h32 > 0) cy = 0.5 * (static_cast<double>(in_h_) / h32 - 1.0);
  }
  std::vector<int> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return sc.f[a] > sc.f[b]; });
  if (static_cast<int>(order.size()) > options_.max_keypoints) order.resize(options_.max_keypoints);

  LocalFeatures f;
  f.type = "xfeat";
  f.frame = image.frame;
  f.descriptors.create(static_cast<int>(order.size()), d, CV_32F);
  for (size_t k = 0; k < order.size(); ++k) {
    const int i = order[k];
    const cv::Point2d p = map.InputToWorking({kp.f[2 * i] + cx, kp.f[2 * i + 1] + cy});
    f.keypoints.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
    f.scores.push_back(sc.f[i]);
    std::copy(desc.f.begin() + static_cast<size_t>(i) * d,
              desc.f.begin() + static_cast<size_t>(i + 1) * d,
              f.descriptors.ptr<float>(static_cast<int>(k)));
  }
  return f;
}

}  // namespace underloc::onnx
