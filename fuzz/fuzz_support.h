#pragma once
// Shared by the libFuzzer targets (one <parser>_fuzzer.cc per parser; docs/reliability.md).
//
// The rule every parser keeps on any input: refuse it with an exception that carries a message
// (underloc::Error, or a JSON/YAML/OpenCV error naming the problem), never crash, hang or allocate
// without bound. RefuseCleanly runs a parser and turns the forbidden outcomes into a crash that
// libFuzzer reports: std::bad_alloc / std::length_error (a size taken from the file and allocated
// without a limit) and anything not derived from std::exception.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <new>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace underloc::fuzz {

// A folder of this process (the parsers read files and folders, not memory), emptied on each call.
inline std::filesystem::path FreshDir() {
  static const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("underloc-fuzz-" + std::to_string(getpid()));
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  std::filesystem::create_directories(dir);
  return dir;
}

inline void WriteBytes(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Splits an input holding several files at kFileSeparator lines ("a\n%%%%\nb" → {"a", "b"});
// always returns `n` parts (missing ones empty, the last one keeps any further separators).
inline constexpr std::string_view kFileSeparator = "\n%%%%\n";
inline std::vector<std::string_view> SplitFiles(std::string_view data, std::size_t n) {
  std::vector<std::string_view> parts;
  while (parts.size() + 1 < n) {
    const std::size_t at = data.find(kFileSeparator);
    if (at == std::string_view::npos) break;
    parts.push_back(data.substr(0, at));
    data.remove_prefix(at + kFileSeparator.size());
  }
  parts.push_back(data);
  parts.resize(n);
  return parts;
}

template <typename F>
void RefuseCleanly(const char* what, F&& parse) {
  try {
    parse();
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: std::bad_alloc: a size read from the input was not limited\n", what);
    std::abort();
  } catch (const std::length_error& e) {
    std::fprintf(stderr, "%s: std::length_error (%s): a size read from the input was not limited\n",
                 what, e.what());
    std::abort();
  } catch (const std::exception&) {
    // A refusal with a message: what every parser must do with bad input.
  }
}

inline std::string_view AsText(const uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace underloc::fuzz
