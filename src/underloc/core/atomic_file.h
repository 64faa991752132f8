#pragma once
// Companions of WriteFileAtomic (core/fs.h), which writes a temporary `<path>.tmp.<pid>.<n>` in
// the same folder, fsyncs it and renames it over `path`: a killed process leaves at most such a
// temporary, never a half-written file under the final name. A failure (ENOSPC, a read-only file
// system, a parent folder that is a file, ...) throws underloc::Error naming `path` and the
// system's reason; `path` is then untouched and the temporary removed. Fault-injection sites
// `write`, `fsync`, `rename` and, in ReadFileToString, `read` (core/fault.h).
#include <filesystem>

namespace underloc {

// Copies `from` to `to` the same way (a temporary beside `to`, then a rename).
void CopyFileAtomic(const std::filesystem::path& from, const std::filesystem::path& to);

// True for the name of a temporary WriteFileAtomic leaves behind when the process is killed.
bool IsAtomicWriteTemporary(const std::filesystem::path& path);

}  // namespace underloc
