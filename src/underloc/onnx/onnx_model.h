#pragma once
// One ONNX model run through ONNX Runtime, checked against the contract its caller declares.
//
// A contract lists the inputs and outputs the caller relies on: name, element type and dimensions
// (-1 = any size, e.g. a symbolic "num_keypoints"). Loading a file whose graph does not fit throws
// underloc::Error naming the file, what it has and what was expected; Run() checks the tensors the
// caller feeds and the tensors it gets back the same way. Tensors cross this interface as plain
// row-major buffers (Tensor), so no ONNX Runtime header leaks into the rest of the project.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace underloc::onnx {

enum class ElementType { kFloat32, kInt64, kInt32, kBool, kUint8, kOther };
std::string ElementTypeName(ElementType t);

struct TensorSpec {
  std::string name;                          // input/output name in the graph
  ElementType type = ElementType::kFloat32;  // element type
  std::vector<int64_t> dims;                 // rank = dims.size(); -1 = any size
};

struct ModelContract {
  std::string model;                // what the model is, for messages (e.g. "XFeat extractor")
  std::vector<TensorSpec> inputs;   // every graph input must be listed (none may be left unfed)
  std::vector<TensorSpec> outputs;  // the outputs used; the graph may have more
};

// A dense row-major tensor. Float data lives in `f`, integer data (int64, int32, bool, uint8) in
// `i`, converted to int64.
struct Tensor {
  std::vector<int64_t> shape;
  ElementType type = ElementType::kFloat32;
  std::vector<float> f;
  std::vector<int64_t> i;

  int64_t numel() const;
  static Tensor Float(std::vector<int64_t> shape, std::vector<float> data);
  static Tensor Int64(std::vector<int64_t> shape, std::vector<int64_t> data);
};

std::string ShapeText(const std::vector<int64_t>& dims);  // "[1, 3, -1, -1]"

struct SessionOptions {
  int threads = 2;               // intra-op threads (>= 1); inter-op runs sequentially
  std::string provider = "cpu";  // cpu | cuda (cuda only when built with UNDERLOC_ONNX_CUDA)
  int cuda_device = 0;           // CUDA device index (provider cuda)
  bool optimize = true;          // ONNX Runtime graph optimisations (ORT_ENABLE_ALL)
  bool spin = true;              // intra-op threads busy-wait between ops (ONNX Runtime default)

  void Check() const;  // throws OptionError naming the field
};

// True when this build can use the CUDA execution provider (compiled with UNDERLOC_ONNX_CUDA).
bool CudaCompiledIn();
// The ONNX Runtime library version actually loaded, e.g. "1.30.0".
std::string RuntimeVersion();

class OnnxModel {
 public:
  // Loads `path` and checks it against `contract`. Throws Error naming the file when it is
  // missing, not a valid model, or does not fit the contract.
  OnnxModel(const std::filesystem::path& path, ModelContract contract,
            const SessionOptions& options = {});
  ~OnnxModel();
  OnnxModel(const OnnxModel&) = delete;
  OnnxModel& operator=(const OnnxModel&) = delete;

  // Feeds `inputs` in the contract's input order; returns the contract's outputs in its order.
  // Thread-safe (ONNX Runtime sessions allow concurrent Run calls).
  std::vector<Tensor> Run(const std::vector<Tensor>& inputs) const;

  const std::filesystem::path& path() const { return path_; }
  const ModelContract& contract() const { return contract_; }
  // What the file declares, as the graph has it (symbolic dimensions as -1).
  const std::vector<TensorSpec>& graph_inputs() const { return graph_inputs_; }
  const std::vector<TensorSpec>& graph_outputs() const { return graph_outputs_; }
  // The declared dims of one graph input (by name); throws Error when there is none.
  std::vector<int64_t> InputDims(const std::string& name) const;

  // Reads only the graph's inputs/outputs of a file (no contract), e.g. to pick a contract.
  static void Describe(const std::filesystem::path& path, std::vector<TensorSpec>* inputs,
                       std::vector<TensorSpec>* outputs);
  // Returns an empty string when the graph fits `contract`, else why not (one line per problem).
  static std::string ContractMismatch(const std::vector<TensorSpec>& graph_inputs,
                                      const std::vector<TensorSpec>& graph_outputs,
                                      const ModelContract& contract);

 private:
  struct Impl;
  std::filesystem::path path_;
  ModelContract contract_;
  std::vector<TensorSpec> graph_inputs_, graph_outputs_;
  std::unique_ptr<Impl> impl_;
};

// "name float32 [1, 3, 640, 360]; ..." for messages.
std::string SpecsText(const std::vector<TensorSpec>& specs);

}  // namespace underloc::onnx
