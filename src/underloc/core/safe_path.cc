#include "underloc/core/safe_path.h"

#include <cstdio>

namespace underloc {
namespace fs = std::filesystem;

namespace {

// `name` as it is quoted in messages: control characters as \xNN, so the message stays one line.
std::string Printable(std::string_view name) {
  std::string out;
  for (const char c : name) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) {
      char hex[5];
      std::snprintf(hex, sizeof(hex), "\\x%02x", u);
      out.append(hex);
    } else {
      out.push_back(c);
    }
  }
  return out;
}

}  // namespace

std::string UnsafePathReason(std::string_view name, PathShape shape) {
  std::string quoted = "'";
  quoted.append(Printable(name)).append("'");
  auto refuse = [&](const char* why) {
    std::string m = "file name ";
    m.append(quoted).append(" ").append(why);
    return m;
  };
  if (name.empty()) return "empty file name";
  for (const char c : name) {
    const auto u = static_cast<unsigned char>(c);
    if (u == 0) return refuse("has a NUL character");
    if (u < 0x20 || u == 0x7f) return refuse("has a control character");
  }
  if (name.find('\\') != std::string_view::npos) return refuse("has a backslash");
  if (name.front() == '/') return refuse("is an absolute path");
  if (shape == PathShape::kFlat && name.find('/') != std::string_view::npos)
    return refuse("has a folder separator");
  std::size_t b = 0;
  while (b <= name.size()) {
    const std::size_t e = std::min(name.find('/', b), name.size());
    const std::string_view part = name.substr(b, e - b);
    if (part == "..") return refuse("has a '..' component");
    if (part == "." || part.empty()) return refuse("has an empty or '.' component");
    b = e + 1;
  }
  return "";
}

void RequireSafeName(std::string_view name, PathShape shape, const std::string& where) {
  if (const std::string why = UnsafePathReason(name, shape); !why.empty()) {
    std::string m = where;
    m.append(": refused: ").append(why);
    throw UnsafePathError(m);
  }
}

fs::path SafeJoin(const fs::path& root, std::string_view name, PathShape shape) {
  if (const std::string why = UnsafePathReason(name, shape); !why.empty())
    throw UnsafePathError(why);
  return root / fs::path(std::string(name));
}

fs::path SafeJoinForWriting(const fs::path& root, std::string_view name, PathShape shape) {
  const fs::path full = SafeJoin(root, name, shape);
  fs::path at = root;
  for (const auto& part : fs::path(std::string(name))) {
    at /= part;
    std::error_code ec;
    if (fs::is_symlink(fs::symlink_status(at, ec))) {
      std::string m = "file name '";
      m.append(Printable(name))
          .append("': ")
          .append(at.string())
          .append(" is a symbolic link (refused: a write through it could leave ");
      m.append(root.string()).append(")");
      throw UnsafePathError(m);
    }
  }
  return full;
}

}  // namespace underloc
