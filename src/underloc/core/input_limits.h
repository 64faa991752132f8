#pragma once
// Size and nesting limits for structured text read from files (JSON, YAML), checked before the
// parser runs, so a hostile or broken file is refused with a message naming it instead of
// exhausting memory or the stack.
#include <cstddef>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string_view>

namespace underloc {

struct InputLimits {
  std::size_t max_bytes = std::size_t{512} << 20;  // an index.json of 10^6 images is ~250 MB
  int max_depth = 64;                              // nesting of objects/arrays (flow collections)
};

// Throws underloc::Error "<path>: ... deeper than N levels" / "... larger than N bytes" when
// `text` breaks `limits`. Counts JSON and YAML flow brackets outside quoted strings.
void CheckInputLimits(std::string_view text, const std::filesystem::path& path,
                      const InputLimits& limits = {});

// ReadJsonFile (core/fs.h) with explicit limits; ReadJsonFile uses the defaults.
nlohmann::json ReadJsonFileLimited(const std::filesystem::path& path, const InputLimits& limits);

}  // namespace underloc
