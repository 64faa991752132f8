#pragma once
// Local features: keypoints + descriptors of one image, and the extractors that make them.
//
// Keypoints are stored in WORKING-image pixel coordinates (after preprocessing), pixel centres at
// integer coordinates; ImageFrame (io/image.h) converts them to original pixels.
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/io/image.h"

namespace underloc {

// Extractors return keypoints strongest first (descending score); SortByScore enforces it for
// extractors that do not, so Strongest(f, n) is a prefix.
struct LocalFeatures {
  std::string type;                    // producer, e.g. "rootsift", "orb", "xfeat"
  std::vector<cv::Point2f> keypoints;  // working-image pixels
  std::vector<float> scores;           // detector response, same length as keypoints
  cv::Mat descriptors;                 // N x D, CV_32F (float) or CV_8U (binary, Hamming)
  ImageFrame frame;                    // working <-> original geometry

  int size() const { return static_cast<int>(keypoints.size()); }
  bool binary() const { return descriptors.type() == CV_8U; }
};

struct FeatureOptions {
  // rootsift | sift | orb | akaze | asift (affine-covariant RootSIFT: slow, for wide baselines;
  // learned ones via the onnx stage)
  std::string type = "rootsift";
  // Strongest kept (>= 16). 2048: measured on the simulator (docs/benchmarks.md) as accurate as
  // 4096 for retrieval and the rerank at ~60 % of the cost; 4096 registers strongly slanted pairs
  // more precisely (graf1->graf3 at native resolution).
  int max_keypoints = 2048;
  double sift_contrast_threshold = 0.02;  // SIFT: lower finds more keypoints in low-contrast water
  int orb_fast_threshold = 10;            // ORB FAST threshold
  double akaze_threshold = 0.0005;        // AKAZE detector threshold
  std::string model_dir;                  // learned extractors: folder with model files

  void Check() const;
  // Stable description of every option that changes the output. For learned extractors the model
  // file is not part of it: artefacts are tagged with ExtractorTag, which adds it.
  std::string Tag() const;
  nlohmann::json ToJson() const;  // every field, plus the derived "tag"
  // Inverse of ToJson, FromJson(o.ToJson()) == o: missing keys keep the in-class defaults, a key
  // of the wrong type throws Error naming "features.<key>", unknown keys and "tag" are ignored;
  // OptionError when Check() refuses the values.
  static FeatureOptions FromJson(const nlohmann::json& j);
  bool operator==(const FeatureOptions&) const = default;
};

class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;
  // `image` is the preprocessed working image; extractors use image.gray or image.bgr.
  virtual LocalFeatures Extract(const PreparedImage& image) = 0;
  virtual std::string Name() const = 0;
  // Identity of the model file behind a learned extractor: "<file name>@<first 16 hex digits of
  // its sha256>", the file name without its folder (an index can move). Empty for extractors
  // whose output the options alone determine (the built-in classical ones).
  virtual std::string ModelId() const { return {}; }
};

// The producer tag of features made by `extractor`, created from `options`: options.Tag(), then
// ";model=" + ModelId() when the extractor has a model file, e.g.
// "xfeat,n2048;model=xfeat_4096_640x360.onnx@0123456789abcdef". Feature artefacts store this, so
// features of two different model files never mix; for the classical extractors it is exactly
// options.Tag() (their existing artefacts stay valid).
std::string ExtractorTag(const FeatureExtractor& extractor, const FeatureOptions& options);

// Sorts keypoints (and their scores and descriptors) by descending score, stable.
void SortByScore(LocalFeatures* f);
// The n strongest keypoints of score-sorted features (all when n <= 0 or n >= size); the
// descriptors share memory with `f`.
LocalFeatures Strongest(const LocalFeatures& f, int n);

using FeatureExtractorFactory =
    std::function<std::unique_ptr<FeatureExtractor>(const FeatureOptions&)>;
// Local features of a prepared image in working-image pixels, the one way the pipeline extracts:
// the extractor runs on the image as prepared (its navigation-normalised view when it has one,
// io/image.h) and keypoints are mapped back to the working image; those off it are dropped.
LocalFeatures ExtractFeatures(FeatureExtractor& extractor, const PreparedImage& image);

// Registers an extractor type (used by optional stages such as onnx); built-ins are always there.
void RegisterFeatureExtractor(const std::string& type, FeatureExtractorFactory factory);
std::vector<std::string> FeatureExtractorTypes();
// Throws OptionError naming the type and the known types when it is unknown.
std::unique_ptr<FeatureExtractor> CreateFeatureExtractor(const FeatureOptions& options);

// Feature file (.ulf): magic "ULFEAT", uint32 header length, JSON header (schema_version, type,
// frame, num_keypoints, descriptor_dim, descriptor_dtype, descriptor_encoding, provenance), then
// raw keypoints (float32 x,y), scores (float32) and descriptors. Written atomically.
// descriptor_dtype is the type in memory (uint8: binary, float32: float); descriptor_encoding how
// the descriptors are stored: "raw" (as in memory) or "uint8_scaled" (float descriptors with every
// value in [0, 1], e.g. RootSIFT: one byte per value, value = byte / descriptor_scale, read back
// as CV_32F). WriteFeatureFile picks uint8_scaled whenever DescriptorQuantisationScale allows it,
// so float descriptors with negative or larger values (learned extractors) stay float32.
// ReadFeatureFile also reads schema 1, the same layout with every descriptor raw.
inline constexpr int kFeatureFileSchema = 2;
// The descriptor_scale WriteFeatureFile stores CV_32F descriptors with: 255 / (largest value) when
// every value is in [0, 1] (255 when all are 0), so the largest maps to byte 255 and a value read
// back differs from the one written by at most 0.5 / scale <= 0.5 / 255; 0 (stored raw) when a
// value is outside [0, 1] or not finite, for empty descriptors and for other types.
double DescriptorQuantisationScale(const cv::Mat& descriptors);
// Replaces `f`'s descriptors by what a feature file of them reads back (the one-byte values of
// uint8_scaled; unchanged when they would be stored raw), so features used from memory and from
// a file give the same matches.
void RoundTripDescriptors(LocalFeatures* f);
void WriteFeatureFile(const std::filesystem::path& path, const LocalFeatures& f,
                      const nlohmann::json& provenance);
// Throws Error naming the file when it is corrupt or of another schema version.
LocalFeatures ReadFeatureFile(const std::filesystem::path& path,
                              nlohmann::json* provenance = nullptr);

}  // namespace underloc
