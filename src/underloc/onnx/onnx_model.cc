#include "underloc/onnx/onnx_model.h"

#include <onnxruntime_cxx_api.h>

#include <mutex>
#include <sstream>

#include "underloc/core/error.h"

namespace underloc::onnx {
namespace {

ElementType FromOrt(ONNXTensorElementDataType t) {
  switch (t) {
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT:
      return ElementType::kFloat32;
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_INT64:
      return ElementType::kInt64;
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_INT32:
      return ElementType::kInt32;
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_BOOL:
      return ElementType::kBool;
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_UINT8:
      return ElementType::kUint8;
    default:
      return ElementType::kOther;
  }
}

Ort::Env& GlobalEnv() {
  static Ort::Env env(ORT_LOGGING_LEVEL_ERROR, "underloc");
  return env;
}

std::vector<TensorSpec> ReadSpecs(const Ort::Session& s, bool inputs) {
  Ort::AllocatorWithDefaultOptions alloc;
  std::vector<TensorSpec> out;
  const size_t n = inputs ? s.GetInputCount() : s.GetOutputCount();
  for (size_t k = 0; k < n; ++k) {
    TensorSpec spec;
    spec.name =
        inputs ? s.GetInputNameAllocated(k, alloc).get() : s.GetOutputNameAllocated(k, alloc).get();
    Ort::TypeInfo ti = inputs ? s.GetInputTypeInfo(k) : s.GetOutputTypeInfo(k);
    if (ti.GetONNXType() != ONNX_TYPE_TENSOR) {
      spec.type = ElementType::kOther;
    } else {
      auto tt = ti.GetTensorTypeAndShapeInfo();
      spec.type = FromOrt(tt.GetElementType());
      spec.dims = tt.GetShape();
      for (auto& d : spec.dims)
        if (d < 0) d = -1;
    }
    out.push_back(std::move(spec));
  }
  return out;
}

bool DimsFit(const std::vector<int64_t>& have, const std::vector<int64_t>& want) {
  if (have.size() != want.size()) return false;
  for (size_t k = 0; k < have.size(); ++k)
    if (want[k] >= 0 && have[k] >= 0 && want[k] != have[k]) return false;
  return true;
}

std::string SpecText(const TensorSpec& s) {
  return s.name + " " + ElementTypeName(s.type) + " " + ShapeText(s.dims);
}

const TensorSpec* FindSpec(const std::vector<TensorSpec>& v, const std::string& name) {
  for (const auto& s : v)
    if (s.name == name) return &s;
  return nullptr;
}

Ort::Session OpenSession(const std::filesystem::path& path, const SessionOptions& options) {
  if (!std::filesystem::is_regular_file(path))
    throw Error("ONNX model file not found: " + path.string());
  Ort::SessionOptions so;
  so.SetIntraOpNumThreads(options.threads);
  so.SetInterOpNumThreads(1);
  so.SetExecutionMode(ExecutionMode::ORT_SEQUENTIAL);
  if (!options.spin) so.AddConfigEntry("session.intra_op.allow_spinning", "0");
  so.SetGraphOptimizationLevel(options.optimize ? GraphOptimizationLevel::ORT_ENABLE_ALL
                                                : GraphOptimizationLevel::ORT_DISABLE_ALL);
  if (options.provider == "cuda") {
#ifdef UNDERLOC_ONNX_WITH_CUDA
    OrtCUDAProviderOptions cuda{};
    cuda.device_id = options.cuda_device;
    try {
      so.AppendExecutionProvider_CUDA(cuda);
    } catch (const Ort::Exception& e) {
      throw Error(
          "ONNX model " + path.string() +
          ": the CUDA execution provider is not available in this ONNX Runtime: " + e.what());
    }
#else
    throw OptionError(
        "onnx provider 'cuda' requested but this build has no CUDA support (configure with "
        "-DUNDERLOC_ONNX_CUDA=ON against a CUDA build of ONNX Runtime)");
#endif
  }
  try {
    return Ort::Session(GlobalEnv(), path.c_str(), so);
  } catch (const Ort::Exception& e) {
    throw Error("cannot load ONNX model " + path.string() + ": " + e.what());
  }
}

}  // namespace

std::string ElementTypeName(ElementType t) {
  switch (t) {
    case ElementType::kFloat32:
      return "float32";
    case ElementType::kInt64:
      return "int64";
    case ElementType::kInt32:
      return "int32";
    case ElementType::kBool:
      return "bool";
    case ElementType::kUint8:
      return "uint8";
    default:
      return "other";
  }
}

std::string ShapeText(const std::vector<int64_t>& dims) {
  std::ostringstream s;
  s << "[";
  for (size_t k = 0; k < dims.size(); ++k) s << (k ? ", " : "") << dims[k];
  s << "]";
  return s.str();
}

std::string SpecsText(const std::vector<TensorSpec>& specs) {
  std::string out;
  for (const auto& s : specs) out += (out.empty() ? "" : "; ") + SpecText(s);
  return out.empty() ? "(none)" : out;
}

int64_t Tensor::numel() const {
  int64_t n = 1;
  for (auto d : shape) n *= d;
  return n;
}

Tensor Tensor::Float(std::vector<int64_t> shape, std::vector<float> data) {
  Tensor t;
  t.shape = std::move(shape);
  t.type = ElementType::kFloat32;
  t.f = std::move(data);
  return t;
}

Tensor Tensor::Int64(std::vector<int64_t> shape, std::vector<int64_t> data) {
  Tensor t;
  t.shape = std::move(shape);
  t.type = ElementType::kInt64;
  t.i = std::move(data);
  return t;
}

void SessionOptions::Check() const {
  if (threads < 1 || threads > 256)
    throw OptionError("onnx.threads must be in [1, 256], got " + std::to_string(threads));
  if (provider != "cpu" && provider != "cuda")
    throw OptionError("onnx.provider must be cpu or cuda, got '" + provider + "'");
  if (provider == "cuda" && !CudaCompiledIn())
    throw OptionError(
        "onnx.provider 'cuda' requested but this build has no CUDA support (configure with "
        "-DUNDERLOC_ONNX_CUDA=ON against a CUDA build of ONNX Runtime)");
  if (cuda_device < 0) throw OptionError("onnx.cuda_device must be >= 0");
}

bool CudaCompiledIn() {
#ifdef UNDERLOC_ONNX_WITH_CUDA
  return true;
#else
  return false;
#endif
}

std::string RuntimeVersion() { return Ort::GetVersionString(); }

struct OnnxModel::Impl {
  Ort::Session session{nullptr};
  std::vector<std::string> in_names, out_names;
};

OnnxModel::OnnxModel(const std::filesystem::path& path, ModelContract contract,
                     const SessionOptions& options)
    : path_(path), contract_(std::move(contract)), impl_(std::make_unique<Impl>()) {
  options.Check();
  impl_->session = OpenSession(path, options);
  graph_inputs_ = ReadSpecs(impl_->session, true);
  graph_outputs_ = ReadSpecs(impl_->session, false);
  const std::string why = ContractMismatch(graph_inputs_, graph_outputs_, contract_);
  if (!why.empty())
    throw Error("ONNX model " + path.string() + " does not fit the " + contract_.model +
                " contract: " + why + ". The file has inputs: " + SpecsText(graph_inputs_) +
                "; outputs: " + SpecsText(graph_outputs_) +
                ". Expected inputs: " + SpecsText(contract_.inputs) +
                "; outputs (at least): " + SpecsText(contract_.outputs));
  for (const auto& s : contract_.inputs) impl_->in_names.push_back(s.name);
  for (const auto& s : contract_.outputs) impl_->out_names.push_back(s.name);
}

OnnxModel::~OnnxModel() = default;

std::vector<int64_t> OnnxModel::InputDims(const std::string& name) const {
  const TensorSpec* s = FindSpec(graph_inputs_, name);
  if (!s) throw Error("ONNX model " + path_.string() + " has no input '" + name + "'");
  return s->dims;
}

void OnnxModel::Describe(const std::filesystem::path& path, std::vector<TensorSpec>* inputs,
                         std::vector<TensorSpec>* outputs) {
  SessionOptions o;
  o.threads = 1;
  o.optimize = false;
  Ort::Session s = OpenSession(path, o);
  if (inputs) *inputs = ReadSpecs(s, true);
  if (outputs) *outputs = ReadSpecs(s, false);
}

std::string OnnxModel::ContractMismatch(const std::vector<TensorSpec>& graph_inputs,
                                        const std::vector<TensorSpec>& graph_outputs,
                                        const ModelContract& contract) {
  std::vector<std::string> problems;
  auto check = [&](const std::vector<TensorSpec>& have, const TensorSpec& want, const char* kind) {
    const TensorSpec* h = FindSpec(have, want.name);
    if (!h) {
      problems.push_back(std::string("no ") + kind + " named '" + want.name + "'");
      return;
    }
    if (h->type != want.type)
      problems.push_back(std::string(kind) + " '" + want.name + "' is " + ElementTypeName(h->type) +
                         ", expected " + ElementTypeName(want.type));
    if (h->dims.size() != want.dims.size())
      problems.push_back(std::string(kind) + " '" + want.name + "' has rank " +
                         std::to_string(h->dims.size()) + " " + ShapeText(h->dims) +
                         ", expected rank " + std::to_string(want.dims.size()) + " " +
                         ShapeText(want.dims));
    else if (!DimsFit(h->dims, want.dims))
      problems.push_back(std::string(kind) + " '" + want.name + "' has dimensions " +
                         ShapeText(h->dims) + ", expected " + ShapeText(want.dims));
  };
  for (const auto& w : contract.inputs) check(graph_inputs, w, "input");
  for (const auto& h : graph_inputs)
    if (!FindSpec(contract.inputs, h.name))
      problems.push_back("unexpected input '" + h.name + "' (the caller would not feed it)");
  for (const auto& w : contract.outputs) check(graph_outputs, w, "output");
  std::string out;
  for (const auto& p : problems) out += (out.empty() ? "" : "; ") + p;
  return out;
}

std::vector<Tensor> OnnxModel::Run(const std::vector<Tensor>& inputs) const {
  if (inputs.size() != contract_.inputs.size())
    throw Error("ONNX model " + path_.string() + ": " + std::to_string(inputs.size()) +
                " inputs fed, the contract has " + std::to_string(contract_.inputs.size()));
  Ort::MemoryInfo mem = Ort::MemoryInfo::CreateCpu(OrtArenaAllocator, OrtMemTypeDefault);
  std::vector<Ort::Value> values;
  values.reserve(inputs.size());
  for (size_t k = 0; k < inputs.size(); ++k) {
    const Tensor& t = inputs[k];
    const TensorSpec& want = contract_.inputs[k];
    const TensorSpec* graph = FindSpec(graph_inputs_, want.name);
    if (!DimsFit(t.shape, want.dims) || (graph && !DimsFit(t.shape, graph->dims)))
      throw Error("ONNX model " + path_.string() + ": input '" + want.name + "' fed with shape " +
                  ShapeText(t.shape) + ", the model takes " +
                  ShapeText(graph ? graph->dims : want.dims));
    if (t.type != want.type)
      throw Error("ONNX model " + path_.string() + ": input '" + want.name + "' fed as " +
                  ElementTypeName(t.type) + ", expected " + ElementTypeName(want.type));
    const size_t n = static_cast<size_t>(t.numel());
    if (t.type == ElementType::kFloat32) {
      if (t.f.size() != n) throw Error("Tensor '" + want.name + "': data size != shape");
      values.push_back(Ort::Value::CreateTensor<float>(mem, const_cast<float*>(t.f.data()), n,
                                                       t.shape.data(), t.shape.size()));
    } else if (t.type == ElementType::kInt64) {
      if (t.i.size() != n) throw Error("Tensor '" + want.name + "': data size != shape");
      values.push_back(Ort::Value::CreateTensor<int64_t>(mem, const_cast<int64_t*>(t.i.data()), n,
                                                         t.shape.data(), t.shape.size()));
    } else {
      throw Error("ONNX model " + path_.string() + ": input '" + want.name +
                  "' has an element type this wrapper does not feed");
    }
  }
  std::vector<const char*> in_names, out_names;
  for (const auto& s : impl_->in_names) in_names.push_back(s.c_str());
  for (const auto& s : impl_->out_names) out_names.push_back(s.c_str());
  std::vector<Ort::Value> outs;
  try {
    outs = impl_->session.Run(Ort::RunOptions{nullptr}, in_names.data(), values.data(),
                              values.size(), out_names.data(), out_names.size());
  } catch (const Ort::Exception& e) {
    throw Error("ONNX model " + path_.string() + " failed to run: " + e.what());
  }
  std::vector<Tensor> result;
  for (size_t k = 0; k < outs.size(); ++k) {
    const TensorSpec& want = contract_.outputs[k];
    auto info = outs[k].GetTensorTypeAndShapeInfo();
    Tensor t;
    t.shape = info.GetShape();
    const size_t n = info.GetElementCount();
    const ElementType et = FromOrt(info.GetElementType());
    if (!DimsFit(t.shape, want.dims))
      throw Error("ONNX model " + path_.string() + ": output '" + want.name + "' has shape " +
                  ShapeText(t.shape) + ", expected " + ShapeText(want.dims));
    t.type = et;
    switch (et) {
      case ElementType::kFloat32: {
        const float* p = outs[k].GetTensorData<float>();
        t.f.assign(p, p + n);
        break;
      }
      case ElementType::kInt64: {
        const int64_t* p = outs[k].GetTensorData<int64_t>();
        t.i.assign(p, p + n);
        break;
      }
      case ElementType::kInt32: {
        const int32_t* p = outs[k].GetTensorData<int32_t>();
        t.i.assign(p, p + n);
        break;
      }
      case ElementType::kBool: {
        const bool* p = outs[k].GetTensorData<bool>();
        t.i.assign(p, p + n);
        break;
      }
      case ElementType::kUint8: {
        const uint8_t* p = outs[k].GetTensorData<uint8_t>();
        t.i.assign(p, p + n);
        break;
      }
      default:
        throw Error("ONNX model " + path_.string() + ": output '" + want.name +
                    "' has an element type this wrapper does not read");
    }
    result.push_back(std::move(t));
  }
  return result;
}

}  // namespace underloc::onnx
