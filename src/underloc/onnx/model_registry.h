#pragma once
// The registry of learned models UnderLoc knows (printed by `underloc models`): for each, the
// contract, preprocessing, where a user gets the file (text only: nothing is downloaded), the
// licence, and known sha256 sums of released files (optional check).
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace underloc::onnx {

struct KnownFile {
  std::string name;    // file name as released
  std::string sha256;  // hex; empty when not pinned
};

struct ModelInfo {
  std::string name;           // registry key, e.g. "xfeat", "lighterglue", "megaloc"
  std::string kind;           // "local features" | "matcher" | "global descriptor"
  std::string use;            // how UnderLoc selects it (flags)
  std::string file_pattern;   // what `--models DIR` must hold, e.g. "xfeat_<K>_640x360.onnx"
  std::string contract;       // inputs -> outputs
  std::string preprocessing;  // what the C++ side does before/after the graph
  std::string source;         // where to get the file (URL as text)
  std::string licence;        // licence of the weights
  std::vector<KnownFile> known_files;  // released files with pinned sha256
};

const std::vector<ModelInfo>& ModelRegistry();
nlohmann::json ModelInfoToJson(const ModelInfo& m);

// SHA-256 of a file as 64 lowercase hex digits. Throws Error naming the file when unreadable.
std::string Sha256File(const std::filesystem::path& path);
// SHA-256 of a byte string (for tests).
std::string Sha256Hex(const std::string& bytes);

struct ModelFileCheck {
  std::filesystem::path path;
  std::string model;     // registry entry whose file pattern the name fits ("" = none)
  std::string sha256;    // computed
  std::string expected;  // pinned sum for this file name ("" = not pinned)
  bool ok() const { return expected.empty() || expected == sha256; }
};
// Lists the .onnx files in `dir` (sorted) with their sums and the registry's pinned sums.
std::vector<ModelFileCheck> CheckModelDir(const std::filesystem::path& dir);

}  // namespace underloc::onnx
