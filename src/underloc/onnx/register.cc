#include "underloc/onnx/register.h"

#include <mutex>

#include "underloc/features/features.h"
#include "underloc/matching/matcher.h"
#include "underloc/onnx/global_model.h"
#include "underloc/onnx/superpoint.h"
#include "underloc/onnx/xfeat.h"

namespace underloc {
namespace onnx {
namespace {
std::mutex& DefaultsMutex() {
  static std::mutex m;
  return m;
}
SessionOptions& Defaults() {
  static SessionOptions o;
  return o;
}
}  // namespace

void SetDefaultSessionOptions(const SessionOptions& options) {
  options.Check();
  std::lock_guard<std::mutex> lock(DefaultsMutex());
  Defaults() = options;
}

SessionOptions DefaultSessionOptions() {
  std::lock_guard<std::mutex> lock(DefaultsMutex());
  return Defaults();
}
}  // namespace onnx

void RegisterOnnxModels() {
  static std::once_flag once;
  std::call_once(once, [] {
    RegisterFeatureExtractor("xfeat", [](const FeatureOptions& o) {
      onnx::XFeatOptions x;
      x.model_dir = o.model_dir;
      x.max_keypoints = o.max_keypoints;
      x.session = onnx::DefaultSessionOptions();
      return std::unique_ptr<FeatureExtractor>(new onnx::XFeatExtractor(x));
    });
    RegisterFeatureExtractor("superpoint", [](const FeatureOptions& o) {
      onnx::SuperPointOptions s;
      s.model_dir = o.model_dir;
      s.max_keypoints = o.max_keypoints;
      s.session = onnx::DefaultSessionOptions();
      return std::unique_ptr<FeatureExtractor>(new onnx::SuperPointExtractor(s));
    });
    RegisterMatcher("lighterglue", [](const MatcherOptions& o) {
      onnx::LighterGlueOptions l;
      l.model_dir = o.model_dir;
      l.session = onnx::DefaultSessionOptions();
      return std::unique_ptr<Matcher>(new onnx::LighterGlueMatcher(l));
    });
    RegisterMatcher("lightglue", [](const MatcherOptions& o) {
      onnx::LightGlueOptions l;
      l.model_dir = o.model_dir;
      l.session = onnx::DefaultSessionOptions();
      return std::unique_ptr<Matcher>(new onnx::LightGlueMatcher(l));
    });
    for (const auto& preset : onnx::GlobalPresetNames())
      RegisterGlobalDescriptor(preset, onnx::CreateGlobalDescriptorAdapter);
  });
}

}  // namespace underloc
