#pragma once
// Companions of WriteFileAtomic (core/fs.h), which writes a temporary `<path>.tmp.<pid>.<n>` in
// the same folder, fsyncs it and renames it over `path`: a killed process leaves at most such a
// temporary, never a half-written file under the final name. A failure (ENOSPC, a read-only file
// system, a parent folder that is a file, ...) throws underloc::Error naming `path` and the
// system's reason; `path` is then untouched and the temporary removed. Fault-injection sites
// `write`, `fsync`, `rename` and, in ReadFileToString, `read` (core/fault.h).
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <string_view>

namespace underloc {

// Writes one file in pieces, atomically, for files too large to build in memory first: the
// constructor opens the temporary, WriteAt writes at an offset (pwrite; several threads may write
// disjoint ranges at once), Commit fsyncs it and renames it over `path`. A writer destroyed
// without Commit removes its temporary, so an error or exception leaves `path` untouched. The
// fault site `write` is counted once per file, at Commit (an abort there leaves the temporary cut
// to half its length, as a kill in the middle of the write would); `fsync` and `rename` as
// WriteFileAtomic. WriteFileAtomic is this with one WriteAt.
class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(std::filesystem::path path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  void WriteAt(std::uint64_t offset, std::string_view data);
  void Commit();
  const std::filesystem::path& path() const { return path_; }

 private:
  [[noreturn]] void Fail(const char* step, int err);
  std::filesystem::path path_, tmp_;
  int fd_ = -1;
  std::atomic<std::uint64_t> size_{0};  // the end of the furthest byte written
  bool committed_ = false;
};

// Copies `from` to `to` the same way (a temporary beside `to`, then a rename).
void CopyFileAtomic(const std::filesystem::path& from, const std::filesystem::path& to);

// True for the name of a temporary WriteFileAtomic leaves behind when the process is killed.
bool IsAtomicWriteTemporary(const std::filesystem::path& path);

}  // namespace underloc
