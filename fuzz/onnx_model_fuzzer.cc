// The ONNX model contract check (onnx/onnx_model.h) on malformed .onnx files: opening the file
// (ONNX Runtime's parser), reading its inputs/outputs and checking them against a contract.
#include "fuzz/fuzz_support.h"
#include "underloc/onnx/onnx_model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc::onnx;
  const auto dir = underloc::fuzz::FreshDir();
  underloc::fuzz::WriteBytes(dir / "m.onnx", underloc::fuzz::AsText(data, size));
  // The contract of the add_one.onnx seed (tests: onnx/onnx_model_test.cc).
  const ModelContract contract{
      "add-one test model",
      {{"x", ElementType::kFloat32, {2, -1}}},
      {{"y", ElementType::kFloat32, {2, -1}}, {"z", ElementType::kFloat32, {2, -1}}}};
  underloc::fuzz::RefuseCleanly("OnnxModel", [&] {
    SessionOptions options;
    options.threads = 1;
    options.optimize = false;
    const OnnxModel model(dir / "m.onnx", contract, options);
    (void)OnnxModel::ContractMismatch(model.graph_inputs(), model.graph_outputs(), contract);
  });
  return 0;
}
