#pragma once
// Descriptor matching between two images' local features.
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "underloc/features/features.h"

namespace underloc {

struct FeatureMatch {
  int i0 = 0;         // keypoint index in the first image
  int i1 = 0;         // keypoint index in the second image
  float score = 0.f;  // matcher-specific: descriptor distance (classical) or probability (learned)
};

struct MatcherOptions {
  std::string type = "mnn";  // mnn: mutual nearest neighbour + ratio (classical); learned via onnx
  double ratio = 0.8;        // Lowe ratio test: d1 < ratio * d2; 1.0 disables it (in (0, 1])
  bool mutual = true;        // keep only mutual nearest neighbours
  std::string backend =
      "gemm";             // float descriptors: gemm (exact, Eigen) | flann (approximate kd-tree)
  std::string model_dir;  // learned matchers: folder with model files
  // gemm backend: row blocks of one pair on up to this many threads (OpenMP; one thread when
  // called inside an active parallel region). Any value gives the same matches. In [1, 1024].
  int threads = 1;

  void Check() const;
  // The options that change the matches (type, ratio, mutual, backend; threads never do). For
  // learned matchers the model file is not part of it: MatcherTag adds it.
  std::string Tag() const;
  nlohmann::json ToJson() const;  // every field
  // Inverse of ToJson, FromJson(o.ToJson()) == o: missing keys keep the in-class defaults, a key
  // of the wrong type throws Error naming "matcher.<key>", unknown keys are ignored; OptionError
  // when Check() refuses the values.
  static MatcherOptions FromJson(const nlohmann::json& j);
  bool operator==(const MatcherOptions&) const = default;
};

class Matcher {
 public:
  virtual ~Matcher() = default;
  // Thread-safe: may be called concurrently for different pairs.
  virtual std::vector<FeatureMatch> Match(const LocalFeatures& a, const LocalFeatures& b) const = 0;
  virtual std::string Name() const = 0;
  // Identity of the model file behind a learned matcher, "<file name>@<first 16 hex digits of
  // its sha256>" (as FeatureExtractor::ModelId); empty for the classical matcher.
  virtual std::string ModelId() const { return {}; }
};

// Description of the matches `matcher`, created from `options`, makes: options.Tag(), then
// ";model=" + ModelId() when the matcher has a model file (exactly options.Tag() otherwise).
std::string MatcherTag(const Matcher& matcher, const MatcherOptions& options);

using MatcherFactory = std::function<std::unique_ptr<Matcher>(const MatcherOptions&)>;
void RegisterMatcher(const std::string& type, MatcherFactory factory);
std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options);

// The classical matcher as a free function (exact, deterministic).
std::vector<FeatureMatch> MatchMutualNearestNeighbour(const LocalFeatures& a,
                                                      const LocalFeatures& b,
                                                      const MatcherOptions& options);

}  // namespace underloc
