#pragma once
#include <filesystem>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace underloc {

// Writes `data` to `path` atomically: a temporary file in the same folder is written, flushed and
// renamed over `path`, so a killed process never leaves a half-written file under the final name.
void WriteFileAtomic(const std::filesystem::path& path, std::string_view data);
void WriteJsonAtomic(const std::filesystem::path& path, const nlohmann::json& j);

// Reads a whole file; throws underloc::Error naming the file when it cannot be read.
std::string ReadFileToString(const std::filesystem::path& path);
nlohmann::json ReadJsonFile(const std::filesystem::path& path);

// Quotes a CSV field when needed (RFC 4180).
std::string CsvEscape(std::string_view field);

}  // namespace underloc
