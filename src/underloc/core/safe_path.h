#pragma once
// Names from untrusted files (CSV rows, URLs, COLMAP images.txt, folder listings) become paths
// under a folder the user chose. One rule for all of them: a name is refused when it is empty,
// absolute, has a `..` (or `.`) component, a backslash, a NUL or another control character, or —
// for a flat name — any folder separator at all. Where the path is written, a symbolic link
// between the folder and the file (in the output tree) is refused too, so a write can never land
// outside the folder.
#include <filesystem>
#include <string>
#include <string_view>

#include "underloc/core/error.h"

namespace underloc {

// Thrown for a refused name; what() says why ("file name '../x' has a '..' component").
class UnsafePathError : public Error {
 public:
  using Error::Error;
};

enum class PathShape {
  kFlat,        // one file name, no folder: a download's destination
  kSubfolders,  // a relative path that may go into subfolders: a COLMAP or CSV image name
};

// The reason `name` is refused, empty when it is safe.
std::string UnsafePathReason(std::string_view name, PathShape shape);

// Throws UnsafePathError "<where>: refused: <reason>" for an unsafe `name` (`where` names the file
// and row it came from).
void RequireSafeName(std::string_view name, PathShape shape, const std::string& where);

// `root / name`, after checking `name` with UnsafePathReason; throws UnsafePathError.
std::filesystem::path SafeJoin(const std::filesystem::path& root, std::string_view name,
                               PathShape shape);

// SafeJoin for a path that is about to be written: also refuses a symbolic link at any existing
// component below `root` (the file itself included).
std::filesystem::path SafeJoinForWriting(const std::filesystem::path& root, std::string_view name,
                                         PathShape shape);

}  // namespace underloc
