#pragma once
// Registers the learned models of this stage with the feature/matcher registries:
//   features "xfeat", "superpoint"; matchers "lighterglue", "lightglue"; global descriptors
//   megaloc, megaloc-native, megaloc-colmap, mixvpr, cosplace, netvlad, cricavpr, custom.
// FeatureOptions::model_dir / MatcherOptions::model_dir (CLI --models DIR) name the folder that
// holds the .onnx files (file names per `underloc models`). Idempotent; call once from main().
#include "underloc/onnx/onnx_model.h"

namespace underloc {

void RegisterOnnxModels();

namespace onnx {
// Session settings (threads, provider) the registered factories use; defaults: 2 threads, CPU.
void SetDefaultSessionOptions(const SessionOptions& options);
SessionOptions DefaultSessionOptions();
}  // namespace onnx

}  // namespace underloc
