#include "underloc/core/fs.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "underloc/core/atomic_file.h"
#include "underloc/core/error.h"
#include "underloc/core/fault.h"
#include "underloc/core/input_limits.h"

namespace underloc {
namespace fs = std::filesystem;

namespace {

constexpr std::string_view kTempMarker = ".tmp.";

[[noreturn]] void ThrowWriteError(const fs::path& path, const char* step, int err) {
  std::string m = "cannot write ";
  m.append(path.string()).append(" (").append(step).append("): ").append(std::strerror(err));
  throw Error(m);
}

// Writes all of `data` to `fd`; false with errno set on failure.
bool WriteAll(int fd, std::string_view data) {
  while (!data.empty()) {
    const ssize_t n = ::write(fd, data.data(), data.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    data.remove_prefix(static_cast<std::size_t>(n));
  }
  return true;
}

// Applies a fault of fault::At(site, path): kills the process, or sets errno and says "fail".
bool Faulted(std::string_view site, const fs::path& path) {
  const fault::Hit h = fault::At(site, path);
  if (h.action == fault::Action::kAbort) fault::Kill();
  if (h.action == fault::Action::kFail) {
    errno = h.error;
    return true;
  }
  return false;
}

}  // namespace

void WriteFileAtomic(const fs::path& path, std::string_view data) {
  static std::atomic<unsigned> counter{0};
  if (path.has_parent_path()) {
    std::error_code ec;
    fs::create_directories(path.parent_path(), ec);
    if (ec) {
      std::string m = "cannot write ";
      m.append(path.string())
          .append(": cannot create its folder ")
          .append(path.parent_path().string())
          .append(": ")
          .append(ec.message());
      throw Error(m);
    }
  }
  fs::path tmp = path;
  tmp += std::string(kTempMarker) + std::to_string(::getpid()) + "." + std::to_string(counter++);
  // O_NOFOLLOW: a symbolic link planted at the temporary's name is not written through.
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd < 0) ThrowWriteError(path, "open", errno);
  auto fail = [&](const char* step) {
    const int err = errno;
    ::close(fd);
    std::error_code ec;
    fs::remove(tmp, ec);
    ThrowWriteError(path, step, err);
  };
  {
    const fault::Hit h = fault::At("write", path);
    if (h.action == fault::Action::kAbort) {
      // Killed in the middle of the write: half of the data reaches the temporary file.
      WriteAll(fd, data.substr(0, data.size() / 2));
      fault::Kill();
    }
    if (h.action == fault::Action::kFail) {
      errno = h.error;
      fail("write");
    }
  }
  if (!WriteAll(fd, data)) fail("write");
  if (Faulted("fsync", path) || ::fsync(fd) != 0) fail("fsync");
  if (::close(fd) != 0) {
    const int err = errno;
    std::error_code ec;
    fs::remove(tmp, ec);
    ThrowWriteError(path, "close", err);
  }
  if (Faulted("rename", path) || ::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::error_code ec;
    fs::remove(tmp, ec);
    ThrowWriteError(path, "rename", err);
  }
  // The rename itself reaches the disk with its folder's entry.
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

void WriteJsonAtomic(const fs::path& path, const nlohmann::json& j) {
  WriteFileAtomic(path, j.dump(2) + "\n");
}

void CopyFileAtomic(const fs::path& from, const fs::path& to) {
  WriteFileAtomic(to, ReadFileToString(from));
}

bool IsAtomicWriteTemporary(const fs::path& path) {
  // <name>.tmp.<pid>.<n>: the two last dot-separated parts are numbers.
  const std::string n = path.filename().string();
  const auto at = n.rfind(kTempMarker);
  if (at == std::string::npos || at == 0) return false;
  const std::string rest = n.substr(at + kTempMarker.size());
  const auto dot = rest.find('.');
  if (dot == std::string::npos || dot == 0 || dot + 1 == rest.size()) return false;
  for (std::size_t i = 0; i < rest.size(); ++i)
    if (i != dot && (rest[i] < '0' || rest[i] > '9')) return false;
  return true;
}

std::string ReadFileToString(const fs::path& path) {
  if (Faulted("read", path)) {
    std::string m = "cannot read file: ";
    m.append(path.string()).append(": ").append(std::strerror(errno));
    throw Error(m);
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot read file: " + path.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw Error("cannot read file: " + path.string());
  return ss.str();
}

namespace {
[[noreturn]] void ThrowTooLarge(const fs::path& path, std::uintmax_t size, std::size_t max) {
  std::string m = path.string();
  m.append(": ").append(std::to_string(size)).append(" bytes, larger than the limit of ");
  m.append(std::to_string(max)).append(" bytes for this kind of file");
  throw Error(m);
}
}  // namespace

void CheckInputLimits(std::string_view text, const fs::path& path, const InputLimits& limits) {
  if (text.size() > limits.max_bytes) ThrowTooLarge(path, text.size(), limits.max_bytes);
  int depth = 0;
  char quote = 0;  // inside a string: its quote character
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quote) {
      if (c == '\\' && quote == '"') {
        ++i;
      } else if (c == quote) {
        quote = 0;
      }
    } else if (c == '"' || c == '\'') {
      quote = c;
    } else if (c == '[' || c == '{') {
      if (++depth > limits.max_depth) {
        std::string m = path.string();
        m.append(": nested deeper than ").append(std::to_string(limits.max_depth));
        m.append(" levels (at byte ").append(std::to_string(i)).append(")");
        throw Error(m);
      }
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
}

nlohmann::json ReadJsonFileLimited(const fs::path& path, const InputLimits& limits) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (!ec && size > limits.max_bytes) ThrowTooLarge(path, size, limits.max_bytes);
  const std::string text = ReadFileToString(path);
  CheckInputLimits(text, path, limits);
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error("invalid JSON in " + path.string() + ": " + e.what());
  }
}

nlohmann::json ReadJsonFile(const fs::path& path) { return ReadJsonFileLimited(path, {}); }

std::string CsvEscape(std::string_view field) {
  if (field.find_first_of(",\"\n\r") == std::string_view::npos) return std::string(field);
  std::string out = "\"";
  for (char c : field) {
    if (c == '"') out += '"';
    out += c;
  }
  out += '"';
  return out;
}

}  // namespace underloc
