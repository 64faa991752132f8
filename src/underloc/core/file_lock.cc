#include "underloc/core/file_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "underloc/core/error.h"

namespace underloc {

FileLock::FileLock(const std::filesystem::path& lock_file, Mode mode, const std::string& what) {
  fd_ = ::open(lock_file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    std::string m = "cannot open lock file ";
    m.append(lock_file.string()).append(": ").append(std::strerror(errno));
    throw Error(m);
  }
  const int op = (mode == Mode::kExclusive ? LOCK_EX : LOCK_SH) | LOCK_NB;
  int rc;
  while ((rc = ::flock(fd_, op)) != 0 && errno == EINTR) {
  }
  if (rc != 0) {
    const int err = errno;
    char buf[32] = {0};
    const ssize_t n = ::pread(fd_, buf, sizeof(buf) - 1, 0);
    ::close(fd_);
    fd_ = -1;
    std::string pid = n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
    while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
    std::string m = what;
    m.append(" ").append(lock_file.parent_path().string());
    if (err == EWOULDBLOCK) {
      m.append(" is locked by pid ")
          .append(pid.empty() ? std::string("?") : pid)
          .append(" (")
          .append(lock_file.string())
          .append("): another underloc run is writing it; wait for it or stop it");
    } else {
      m.append(": cannot lock ").append(lock_file.string()).append(": ").append(std::strerror(err));
    }
    throw Error(m);
  }
  // Whoever held it before is gone: the file now names this process.
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) < 0) {
    // The pid is only for messages; the lock itself is held.
  }
}

FileLock::~FileLock() {
  if (fd_ < 0) return;
  // Empty the file when no other holder remains (a shared holder may still be running).
  if (::flock(fd_, LOCK_EX | LOCK_NB) == 0 && ::ftruncate(fd_, 0) != 0) {
    // Nothing to do: the lock is released below all the same.
  }
  ::close(fd_);
}

}  // namespace underloc
