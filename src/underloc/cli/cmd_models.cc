// requires: underloc_onnx
// `underloc models`: the learned models UnderLoc can run through ONNX Runtime, with their contract,
// preprocessing, where to get the files (text only: nothing is downloaded) and licence.
// `--models DIR` lists the .onnx files there with their sha256; `--check` also loads each one
// against its contract and fails (exit 1) on a sha256 mismatch or a contract error.
#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/core/error.h"
#include "underloc/onnx/model_registry.h"
#include "underloc/onnx/onnx_model.h"
#include "underloc/onnx/superpoint.h"
#include "underloc/onnx/xfeat.h"

namespace underloc::cli {
namespace {

struct ModelsArgs {
  std::string models_dir;
  bool check = false;
  bool json = false;
};

// Loads `path` with the wrapper of `model`; empty string when it fits, else the error.
std::string TryLoad(const std::string& model, const std::string& path) {
  try {
    onnx::SessionOptions so;
    so.threads = 1;
    if (model == "xfeat") {
      onnx::XFeatOptions o;
      o.model_path = path;
      o.session = so;
      onnx::XFeatExtractor x(o);
    } else if (model == "lighterglue") {
      onnx::LighterGlueOptions o;
      o.model_path = path;
      o.session = so;
      onnx::LighterGlueMatcher m(o);
    } else if (model == "superpoint") {
      onnx::SuperPointOptions o;
      o.model_path = path;
      o.session = so;
      onnx::SuperPointExtractor x(o);
    } else if (model == "lightglue") {
      onnx::LightGlueOptions o;
      o.model_path = path;
      o.session = so;
      onnx::LightGlueMatcher m(o);
    } else if (model == "superpoint_lightglue") {
      onnx::LightGlueEndToEnd e(path, 0, 0, so);
    } else {
      return "";  // no fixed contract to check (global models take a preset at use)
    }
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

int Run(const ModelsArgs& a) {
  nlohmann::json j;
  j["onnxruntime"] = onnx::RuntimeVersion();
  j["cuda_compiled_in"] = onnx::CudaCompiledIn();
  j["models"] = nlohmann::json::array();
  for (const auto& m : onnx::ModelRegistry()) j["models"].push_back(onnx::ModelInfoToJson(m));
  bool failed = false;
  if (!a.models_dir.empty()) {
    j["files"] = nlohmann::json::array();
    for (const auto& c : onnx::CheckModelDir(a.models_dir)) {
      nlohmann::json f = {{"path", c.path.string()},
                          {"model", c.model},
                          {"sha256", c.sha256},
                          {"pinned_sha256", c.expected},
                          {"sha256_ok", c.ok()}};
      if (!c.ok()) failed = true;
      if (a.check) {
        const std::string err = TryLoad(c.model, c.path.string());
        f["contract_ok"] = err.empty();
        if (!err.empty()) {
          f["contract_error"] = err;
          failed = true;
        }
      }
      j["files"].push_back(f);
    }
  }
  if (a.json) {
    std::cout << j.dump(2) << "\n";
    return failed && a.check ? 1 : 0;
  }
  std::cout << "ONNX Runtime " << j["onnxruntime"].get<std::string>()
            << (onnx::CudaCompiledIn() ? " (CUDA provider compiled in)" : " (CPU)") << "\n"
            << "Nothing is downloaded: get the files from the sources below, put them in one "
               "folder and pass --models DIR.\n\n";
  for (const auto& m : onnx::ModelRegistry()) {
    std::cout << m.name << "  [" << m.kind << "]  " << m.use << "\n"
              << "  files:         " << m.file_pattern << "\n"
              << "  contract:      " << m.contract << "\n"
              << "  preprocessing: " << m.preprocessing << "\n"
              << "  source:        " << m.source << "\n"
              << "  licence:       " << m.licence << "\n";
    for (const auto& f : m.known_files)
      std::cout << "  sha256:        " << f.sha256 << "  " << f.name << "\n";
    std::cout << "\n";
  }
  if (j.contains("files")) {
    std::cout << "Files in " << a.models_dir << ":\n";
    if (j["files"].empty()) std::cout << "  (no .onnx files)\n";
    for (const auto& f : j["files"]) {
      std::cout << "  " << f["path"].get<std::string>() << "\n    model "
                << (f["model"].get<std::string>().empty() ? "(unknown)"
                                                          : f["model"].get<std::string>())
                << ", sha256 " << f["sha256"].get<std::string>();
      if (f["pinned_sha256"].get<std::string>().empty())
        std::cout << " (not pinned)";
      else
        std::cout << (f["sha256_ok"].get<bool>()
                          ? " (matches the pinned sum)"
                          : " (MISMATCH: pinned " + f["pinned_sha256"].get<std::string>() + ")");
      if (f.contains("contract_ok"))
        std::cout << (f["contract_ok"].get<bool>()
                          ? "\n    contract ok"
                          : "\n    CONTRACT ERROR: " + f["contract_error"].get<std::string>());
      std::cout << "\n";
    }
  }
  return failed && a.check ? 1 : 0;
}

CommandRegistrar reg("models", "List the learned models (ONNX): contracts, sources, licences",
                     [](CLI::App& app) {
                       auto a = std::make_shared<ModelsArgs>();
                       app.add_option("--models", a->models_dir,
                                      "Folder with .onnx files to list with their sha256");
                       app.add_flag("--check", a->check,
                                    "Also load each file against its contract; exit 1 on a "
                                    "sha256 mismatch or contract error");
                       app.add_flag("--json", a->json, "Print JSON");
                       return [a]() { return Run(*a); };
                     });

}  // namespace
}  // namespace underloc::cli
