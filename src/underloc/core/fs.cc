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

AtomicFileWriter::AtomicFileWriter(fs::path path) : path_(std::move(path)) {
  static std::atomic<unsigned> counter{0};
  if (path_.has_parent_path()) {
    std::error_code ec;
    fs::create_directories(path_.parent_path(), ec);
    if (ec) {
      std::string m = "cannot write ";
      m.append(path_.string())
          .append(": cannot create its folder ")
          .append(path_.parent_path().string())
          .append(": ")
          .append(ec.message());
      throw Error(m);
    }
  }
  tmp_ = path_;
  tmp_ += std::string(kTempMarker) + std::to_string(::getpid()) + "." + std::to_string(counter++);
  // O_NOFOLLOW: a symbolic link planted at the temporary's name is not written through.
  fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd_ < 0) ThrowWriteError(path_, "open", errno);
}

AtomicFileWriter::~AtomicFileWriter() {
  if (committed_) return;
  if (fd_ >= 0) ::close(fd_);
  std::error_code ec;
  fs::remove(tmp_, ec);
}

void AtomicFileWriter::Fail(const char* step, int err) {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  std::error_code ec;
  fs::remove(tmp_, ec);
  committed_ = true;  // nothing left for the destructor
  ThrowWriteError(path_, step, err);
}

void AtomicFileWriter::WriteAt(std::uint64_t offset, std::string_view data) {
  if (committed_) throw Error("AtomicFileWriter: write after commit of " + path_.string());
  std::uint64_t at = offset;
  while (!data.empty()) {
    const ssize_t n = ::pwrite(fd_, data.data(), data.size(), static_cast<off_t>(at));
    if (n < 0) {
      if (errno == EINTR) continue;
      ThrowWriteError(path_, "write", errno);  // the destructor removes the temporary
    }
    data.remove_prefix(static_cast<std::size_t>(n));
    at += static_cast<std::uint64_t>(n);
  }
  std::uint64_t have = size_.load();
  while (have < at && !size_.compare_exchange_weak(have, at)) {
  }
}

void AtomicFileWriter::Commit() {
  if (committed_) throw Error("AtomicFileWriter: committed twice: " + path_.string());
  {
    const fault::Hit h = fault::At("write", path_);
    if (h.action == fault::Action::kAbort) {
      // Killed in the middle of the write: half of the data reaches the temporary file.
      if (::ftruncate(fd_, static_cast<off_t>(size_.load() / 2)) != 0) {
        // The kill follows either way.
      }
      fault::Kill();
    }
    if (h.action == fault::Action::kFail) Fail("write", h.error);
  }
  if (Faulted("fsync", path_) || ::fsync(fd_) != 0) Fail("fsync", errno);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) Fail("close", errno);
  if (Faulted("rename", path_) || ::rename(tmp_.c_str(), path_.c_str()) != 0) Fail("rename", errno);
  committed_ = true;
  // The rename itself reaches the disk with its folder's entry.
  const fs::path dir = path_.has_parent_path() ? path_.parent_path() : fs::path(".");
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

void WriteFileAtomic(const fs::path& path, std::string_view data) {
  AtomicFileWriter out(path);
  out.WriteAt(0, data);
  out.Commit();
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
