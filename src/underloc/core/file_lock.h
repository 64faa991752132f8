#pragma once
// An advisory lock file (flock) that keeps two processes from writing one output folder at once.
// The kernel drops the lock when its holder exits or is killed, so a lock file left behind by a
// dead process is simply taken over; the file holds the holder's pid for the error message.
#include <filesystem>
#include <string>

namespace underloc {

class FileLock {
 public:
  enum class Mode {
    kExclusive,  // one writer
    kShared,     // writers of disjoint files (index shards) together, never with an exclusive one
  };
  // Takes the lock without waiting; throws underloc::Error "<what> <folder> is locked by pid N
  // (<lock file>)" when another process holds it. `what` names the folder's role ("index").
  FileLock(const std::filesystem::path& lock_file, Mode mode, const std::string& what);
  ~FileLock();
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace underloc
