#include "underloc/features/features.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <mutex>
#include <numeric>
#include <opencv2/features2d.hpp>
#include <set>
#include <sstream>
#include <tuple>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/json_fields.h"

namespace underloc {

void FeatureOptions::Check() const {
  if (type.empty()) throw OptionError("features.type must not be empty");
  if (max_keypoints < 16 || max_keypoints > 100000)
    throw OptionError("features.max_keypoints must be in [16, 100000], got " +
                      std::to_string(max_keypoints));
  if (!(sift_contrast_threshold > 0 && sift_contrast_threshold < 1))
    throw OptionError("features.sift_contrast_threshold must be in (0, 1)");
  if (orb_fast_threshold < 1 || orb_fast_threshold > 255)
    throw OptionError("features.orb_fast_threshold must be in [1, 255]");
  if (!(akaze_threshold > 0)) throw OptionError("features.akaze_threshold must be > 0");
}

std::string FeatureOptions::Tag() const {
  std::ostringstream s;
  s << type << ",n" << max_keypoints;
  if (type == "sift" || type == "rootsift" || type == "asift")
    s << ",ct" << sift_contrast_threshold;
  if (type == "orb") s << ",fast" << orb_fast_threshold;
  if (type == "akaze") s << ",th" << akaze_threshold;
  return s.str();
}

nlohmann::json FeatureOptions::ToJson() const {
  return {{"type", type},
          {"max_keypoints", max_keypoints},
          {"sift_contrast_threshold", sift_contrast_threshold},
          {"orb_fast_threshold", orb_fast_threshold},
          {"akaze_threshold", akaze_threshold},
          {"model_dir", model_dir},
          {"tag", Tag()}};
}

FeatureOptions FeatureOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "features");
  FeatureOptions o;
  f.Get("type", o.type);
  f.Get("max_keypoints", o.max_keypoints);
  f.Get("sift_contrast_threshold", o.sift_contrast_threshold);
  f.Get("orb_fast_threshold", o.orb_fast_threshold);
  f.Get("akaze_threshold", o.akaze_threshold);
  f.Get("model_dir", o.model_dir);
  o.Check();
  return o;
}

std::string ExtractorTag(const FeatureExtractor& extractor, const FeatureOptions& options) {
  const std::string model = extractor.ModelId();
  return model.empty() ? options.Tag() : options.Tag() + ";model=" + model;
}

namespace {

// Keeps the `n` strongest keypoints, strongest first (ties broken by index: deterministic).
void KeepStrongest(std::vector<cv::KeyPoint>& kps, cv::Mat* desc, int n) {
  std::vector<int> idx(kps.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::stable_sort(idx.begin(), idx.end(),
                   [&](int a, int b) { return kps[a].response > kps[b].response; });
  n = std::min<int>(n, static_cast<int>(kps.size()));
  idx.resize(n);
  std::vector<cv::KeyPoint> k2;
  cv::Mat d2(n, desc->cols, desc->type());
  for (int i = 0; i < n; ++i) {
    k2.push_back(kps[idx[i]]);
    desc->row(idx[i]).copyTo(d2.row(i));
  }
  kps.swap(k2);
  *desc = d2;
}

LocalFeatures Pack(const std::string& type, const std::vector<cv::KeyPoint>& kps, cv::Mat desc,
                   const ImageFrame& frame) {
  LocalFeatures f;
  f.type = type;
  f.frame = frame;
  f.keypoints.reserve(kps.size());
  for (const auto& k : kps) {
    f.keypoints.push_back(k.pt);
    f.scores.push_back(k.response);
  }
  f.descriptors =
      desc.empty() ? cv::Mat(0, type == "orb" ? 32 : 128, type == "orb" ? CV_8U : CV_32F) : desc;
  return f;
}

class OpenCvExtractor : public FeatureExtractor {
 public:
  explicit OpenCvExtractor(const FeatureOptions& o) : opt_(o) {
    if (o.type == "sift" || o.type == "rootsift") {
      // Detect more than needed, keep the strongest: SIFT's own nfeatures cut is by response too.
      detector_ = cv::SIFT::create(o.max_keypoints, 3, o.sift_contrast_threshold, 10.0, 1.6);
    } else if (o.type == "asift") {
      // Affine-covariant SIFT (ASIFT, Morel & Yu 2009): SIFT on simulated tilts (up to 4, steps of
      // sqrt 2) and rotations of the image, keypoints mapped back. Each view keeps its strongest
      // max_keypoints / 8; the strongest max_keypoints of all views are kept.
      detector_ = cv::AffineFeature::create(cv::SIFT::create(std::max(256, o.max_keypoints / 8), 3,
                                                             o.sift_contrast_threshold, 10.0, 1.6),
                                            5, 0, 1.4142135623730951, 72);
    } else if (o.type == "orb") {
      detector_ = cv::ORB::create(o.max_keypoints, 1.2f, 8, 31, 0, 2, cv::ORB::HARRIS_SCORE, 31,
                                  o.orb_fast_threshold);
    } else if (o.type == "akaze") {
      detector_ = cv::AKAZE::create(cv::AKAZE::DESCRIPTOR_MLDB, 0, 3,
                                    static_cast<float>(o.akaze_threshold));
    } else {
      throw OptionError("unknown built-in feature type: " + o.type);
    }
  }
  std::string Name() const override { return opt_.type; }

  LocalFeatures Extract(const PreparedImage& img) override {
    std::vector<cv::KeyPoint> kps;
    cv::Mat desc;
    const cv::Mat& mask = img.mask;  // empty: everywhere
    if (img.upright && (opt_.type == "sift" || opt_.type == "rootsift")) {
      // Upright SIFT: orientation fixed to the image's up. SIFT lists a point once per dominant
      // orientation; fixed to one, the copies are one keypoint (the strongest is kept).
      detector_->detect(img.gray, kps, mask);
      for (auto& k : kps) k.angle = 0;
      std::stable_sort(kps.begin(), kps.end(), [](const cv::KeyPoint& a, const cv::KeyPoint& b) {
        return a.response > b.response;
      });
      std::vector<cv::KeyPoint> unique;
      std::set<std::tuple<float, float, float, int>> seen;
      for (const auto& k : kps)
        if (seen.insert({k.pt.x, k.pt.y, k.size, k.octave}).second) unique.push_back(k);
      kps.swap(unique);
      if (static_cast<int>(kps.size()) > opt_.max_keypoints) kps.resize(opt_.max_keypoints);
      detector_->compute(img.gray, kps, desc);
    } else {
      detector_->detectAndCompute(img.gray, mask, kps, desc);
    }
    if (!kps.empty()) KeepStrongest(kps, &desc, opt_.max_keypoints);
    if ((opt_.type == "rootsift" || opt_.type == "asift") && !desc.empty()) {
      // RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, then element-wise sqrt; the result
      // has unit L2 norm, so Euclidean distance compares Hellinger kernels.
      for (int i = 0; i < desc.rows; ++i) {
        float* r = desc.ptr<float>(i);
        double l1 = 0;
        for (int j = 0; j < desc.cols; ++j) l1 += std::abs(r[j]);
        const float inv = l1 > 0 ? static_cast<float>(1.0 / l1) : 0.f;
        for (int j = 0; j < desc.cols; ++j) r[j] = std::sqrt(std::abs(r[j]) * inv);
      }
    }
    if (opt_.type == "sift" || opt_.type == "rootsift") {
      // OpenCV 4.6 SIFT detects on the image upsampled 2x and divides coordinates by 2 without the
      // half-pixel shift, so every keypoint sits 0.25 px right of and below its true position in
      // the pixel-centre convention (u_2x = 2u + 0.5). Found with the simulator's exact truth.
      for (auto& k : kps) k.pt -= cv::Point2f(0.25f, 0.25f);
    }
    return Pack(opt_.type, kps, desc, img.frame);
  }

 private:
  FeatureOptions opt_;
  cv::Ptr<cv::Feature2D> detector_;
};

std::mutex& RegistryMutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, FeatureExtractorFactory>& Registry() {
  static std::map<std::string, FeatureExtractorFactory> r = [] {
    std::map<std::string, FeatureExtractorFactory> m;
    for (const char* t : {"sift", "rootsift", "orb", "akaze", "asift"})
      m[t] = [](const FeatureOptions& o) { return std::make_unique<OpenCvExtractor>(o); };
    return m;
  }();
  return r;
}

}  // namespace

LocalFeatures ExtractFeatures(FeatureExtractor& extractor, const PreparedImage& image) {
  LocalFeatures f = extractor.Extract(image);
  if (!image.is_view()) return f;
  // Back from view pixels to working pixels; keypoints off the working image (learned extractors
  // do not read the mask) are dropped.
  const cv::Matx33d w = image.view_from_working.inv();
  const double xmax = image.frame.work_width - 0.5, ymax = image.frame.work_height - 0.5;
  std::vector<int> keep;
  for (int i = 0; i < f.size(); ++i) {
    const cv::Point2f p = f.keypoints[i];
    const double x = w(0, 0) * p.x + w(0, 1) * p.y + w(0, 2);
    const double y = w(1, 0) * p.x + w(1, 1) * p.y + w(1, 2);
    f.keypoints[i] = cv::Point2f(static_cast<float>(x), static_cast<float>(y));
    if (x >= -0.5 && y >= -0.5 && x <= xmax && y <= ymax) keep.push_back(i);
  }
  if (static_cast<int>(keep.size()) == f.size()) return f;
  LocalFeatures g;
  g.type = f.type;
  g.frame = f.frame;
  g.descriptors.create(static_cast<int>(keep.size()), f.descriptors.cols, f.descriptors.type());
  for (std::size_t j = 0; j < keep.size(); ++j) {
    g.keypoints.push_back(f.keypoints[keep[j]]);
    g.scores.push_back(f.scores[keep[j]]);
    f.descriptors.row(keep[j]).copyTo(g.descriptors.row(static_cast<int>(j)));
  }
  return g;
}

void SortByScore(LocalFeatures* f) {
  const int n = f->size();
  bool sorted = true;
  for (int i = 1; i < n && sorted; ++i) sorted = f->scores[i - 1] >= f->scores[i];
  if (sorted) return;
  std::vector<int> idx(n);
  std::iota(idx.begin(), idx.end(), 0);
  std::stable_sort(idx.begin(), idx.end(),
                   [&](int a, int b) { return f->scores[a] > f->scores[b]; });
  LocalFeatures g;
  g.type = f->type;
  g.frame = f->frame;
  g.descriptors.create(n, f->descriptors.cols, f->descriptors.type());
  for (int i = 0; i < n; ++i) {
    g.keypoints.push_back(f->keypoints[idx[i]]);
    g.scores.push_back(f->scores[idx[i]]);
    f->descriptors.row(idx[i]).copyTo(g.descriptors.row(i));
  }
  *f = std::move(g);
}

LocalFeatures Strongest(const LocalFeatures& f, int n) {
  if (n <= 0 || n >= f.size()) return f;
  LocalFeatures g;
  g.type = f.type;
  g.frame = f.frame;
  g.keypoints.assign(f.keypoints.begin(), f.keypoints.begin() + n);
  g.scores.assign(f.scores.begin(), f.scores.begin() + n);
  g.descriptors = f.descriptors.rowRange(0, n);  // shares memory, no copy
  return g;
}

void RegisterFeatureExtractor(const std::string& type, FeatureExtractorFactory factory) {
  std::lock_guard lock(RegistryMutex());
  Registry()[type] = std::move(factory);
}

std::vector<std::string> FeatureExtractorTypes() {
  std::lock_guard lock(RegistryMutex());
  std::vector<std::string> out;
  for (const auto& [k, v] : Registry()) out.push_back(k);
  return out;
}

std::unique_ptr<FeatureExtractor> CreateFeatureExtractor(const FeatureOptions& options) {
  options.Check();
  FeatureExtractorFactory f;
  {
    std::lock_guard lock(RegistryMutex());
    auto it = Registry().find(options.type);
    if (it == Registry().end()) {
      std::string known;
      for (const auto& [k, v] : Registry()) known += (known.empty() ? "" : ", ") + k;
      throw OptionError("unknown feature type '" + options.type + "' (known: " + known + ")");
    }
    f = it->second;
  }
  return f(options);
}

// ---- feature files ---------------------------------------------------------------------------

namespace {
constexpr char kMagic[8] = {'U', 'L', 'F', 'E', 'A', 'T', '\0', '\0'};
// Largest counts a feature file header may claim; reading refuses more, naming the file.
constexpr int64_t kMaxFeatureFileKeypoints = int64_t{1} << 24;
constexpr int64_t kMaxFeatureFileDescriptorDim = int64_t{1} << 16;
template <typename T>
void Append(std::string& s, const T& v) {
  s.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
}  // namespace

double DescriptorQuantisationScale(const cv::Mat& descriptors) {
  if (descriptors.type() != CV_32F || descriptors.empty()) return 0;
  float hi = 0;
  for (int r = 0; r < descriptors.rows; ++r) {
    const float* p = descriptors.ptr<float>(r);
    for (int c = 0; c < descriptors.cols; ++c) {
      if (!(p[c] >= 0.f && p[c] <= 1.f)) return 0;  // negative, above 1 or NaN
      hi = std::max(hi, p[c]);
    }
  }
  return hi > 0 ? 255.0 / hi : 255.0;
}

namespace {
// The bytes of CV_32F descriptors stored with `scale` (row by row): value = byte / scale, rounded
// to nearest, so the error is at most 0.5 / scale per value.
void QuantiseDescriptors(const cv::Mat& desc, double scale, uint8_t* out) {
  std::size_t k = 0;
  for (int r = 0; r < desc.rows; ++r) {
    const float* p = desc.ptr<float>(r);
    for (int c = 0; c < desc.cols; ++c)
      out[k++] =
          static_cast<uint8_t>(std::min(255.0, std::round(static_cast<double>(p[c]) * scale)));
  }
}

// The CV_32F values of bytes stored with `scale` into `desc` (continuous, of their size).
void DequantiseDescriptors(const uint8_t* q, double scale, cv::Mat* desc) {
  const float inv = static_cast<float>(1.0 / scale);
  auto* out = desc->ptr<float>();
  for (std::size_t k = 0; k < desc->total(); ++k) out[k] = q[k] * inv;
}
}  // namespace

void RoundTripDescriptors(LocalFeatures* f) {
  if (f->binary() || f->descriptors.empty()) return;
  cv::Mat desc = f->descriptors.isContinuous() ? f->descriptors : f->descriptors.clone();
  const double scale = DescriptorQuantisationScale(desc);
  if (!(scale > 0)) return;
  std::vector<uint8_t> q(desc.total());
  QuantiseDescriptors(desc, scale, q.data());
  cv::Mat back(desc.rows, desc.cols, CV_32F);
  DequantiseDescriptors(q.data(), scale, &back);
  f->descriptors = back;
}

void WriteFeatureFile(const std::filesystem::path& path, const LocalFeatures& f,
                      const nlohmann::json& provenance) {
  cv::Mat desc = f.descriptors.isContinuous() ? f.descriptors : f.descriptors.clone();
  const double scale = f.binary() ? 0 : DescriptorQuantisationScale(desc);
  nlohmann::json h = {{"schema_version", kFeatureFileSchema},
                      {"type", f.type},
                      {"num_keypoints", f.size()},
                      {"descriptor_dim", desc.cols},
                      {"descriptor_dtype", f.binary() ? "uint8" : "float32"},
                      {"descriptor_encoding", scale > 0 ? "uint8_scaled" : "raw"},
                      {"frame", f.frame.ToJson()},
                      {"provenance", provenance}};
  if (scale > 0) h["descriptor_scale"] = scale;
  const std::string header = h.dump();
  std::string out(kMagic, sizeof(kMagic));
  Append(out, static_cast<uint32_t>(header.size()));
  out += header;
  out.append(reinterpret_cast<const char*>(f.keypoints.data()), f.keypoints.size() * 8);
  out.append(reinterpret_cast<const char*>(f.scores.data()), f.scores.size() * 4);
  if (scale > 0) {
    std::string q(desc.total(), '\0');
    QuantiseDescriptors(desc, scale, reinterpret_cast<uint8_t*>(q.data()));
    out += q;
  } else {
    out.append(reinterpret_cast<const char*>(desc.data), desc.total() * desc.elemSize());
  }
  WriteFileAtomic(path, out);
}

LocalFeatures ReadFeatureFile(const std::filesystem::path& path, nlohmann::json* provenance) {
  const std::string s = ReadFileToString(path);
  const auto fail = [&](const std::string& why) {
    return Error("corrupt feature file " + path.string() + ": " + why);
  };
  if (s.size() < 12 || std::memcmp(s.data(), kMagic, 8) != 0) throw fail("bad magic");
  uint32_t hlen;
  std::memcpy(&hlen, s.data() + 8, 4);
  if (12 + static_cast<std::size_t>(hlen) > s.size()) throw fail("header past end of file");
  nlohmann::json h;
  try {
    h = nlohmann::json::parse(s.substr(12, hlen));
  } catch (const std::exception& e) {
    throw fail(e.what());
  }
  if (!h.is_object()) throw fail("header is not a JSON object");
  const nlohmann::json version = h.value("schema_version", nlohmann::json(-1));
  // Schema 1 is schema 2 with every descriptor stored raw (no "descriptor_encoding").
  if (version != kFeatureFileSchema && version != 1)
    throw Error("feature file " + path.string() + " has schema version " + version.dump() +
                ", this build reads versions 1 and " + std::to_string(kFeatureFileSchema) +
                ": rebuild the index");
  LocalFeatures f;
  int64_t n = 0, d = 0;
  bool binary = false;
  double scale = 0;  // > 0: float descriptors stored as bytes, value = byte / scale
  try {
    // Counts are range-checked and the file size is checked against them before anything is
    // allocated, so a corrupt header cannot ask for more memory than the file holds.
    const auto count = [&](const char* key, int64_t max) {
      const nlohmann::json& v = h.at(key);
      const int64_t x = v.is_number_integer() ? v.get<int64_t>() : -1;
      if (x < 0 || x > max)
        throw fail(std::string(key) + " " + v.dump() + " is not an integer in [0, " +
                   std::to_string(max) + "]");
      return x;
    };
    n = count("num_keypoints", kMaxFeatureFileKeypoints);
    d = count("descriptor_dim", kMaxFeatureFileDescriptorDim);
    const std::string dtype = h.at("descriptor_dtype");
    if (dtype != "uint8" && dtype != "float32")
      throw fail("descriptor_dtype \"" + dtype + "\" is neither uint8 nor float32");
    binary = dtype == "uint8";
    const std::string encoding =
        version == 1 ? "raw" : h.value("descriptor_encoding", std::string("raw"));
    if (encoding == "uint8_scaled") {
      const nlohmann::json& v = h.at("descriptor_scale");
      if (binary || !v.is_number() || !(v.get<double>() > 0) || !std::isfinite(v.get<double>()))
        throw fail("descriptor_scale " + v.dump() + " of a " + dtype +
                   " uint8_scaled encoding is not a positive number of float descriptors");
      scale = v.get<double>();
    } else if (encoding != "raw") {
      throw fail("descriptor_encoding \"" + encoding + "\" is neither raw nor uint8_scaled");
    }
    f.type = h.at("type");
    f.frame = ImageFrame::FromJson(h.at("frame"));
  } catch (const nlohmann::json::exception& e) {
    throw fail(e.what());
  }
  const std::size_t esz = binary || scale > 0 ? 1 : 4;
  const std::size_t need = 12 + hlen + static_cast<std::size_t>(n) * (12 + d * esz);
  if (s.size() != need)
    throw fail("size " + std::to_string(s.size()) + " != " + std::to_string(need));
  const char* p = s.data() + 12 + hlen;
  f.keypoints.resize(n);
  f.scores.resize(n);
  if (n > 0) {  // memcpy from/to the null data() of an empty vector is undefined
    std::memcpy(f.keypoints.data(), p, n * 8);
    p += n * 8;
    std::memcpy(f.scores.data(), p, n * 4);
    p += n * 4;
  }
  f.descriptors.create(n, d, binary ? CV_8U : CV_32F);
  if (scale > 0 && n > 0) {
    DequantiseDescriptors(reinterpret_cast<const uint8_t*>(p), scale, &f.descriptors);
  } else if (n > 0) {
    std::memcpy(f.descriptors.data, p, n * d * esz);
  }
  if (provenance) *provenance = h.value("provenance", nlohmann::json::object());
  return f;
}

}  // namespace underloc
