#pragma once
// Deterministic fault injection for tests: makes the n-th write, fsync, rename or read at a named
// site fail as the real system call would, or kills the process there.
//
//   UNDERLOC_FAULT=<site>:<n>[:<action>]
//
// <site> is one of the sites below, optionally narrowed to one kind of artefact by the file
// extension: `write` counts every atomic file write, `write.ulf` only those of feature files,
// `rename.json` only the renames of JSON files. <n> (1-based) is the matching call that faults;
// the calls before and after it run normally. <action>:
//   abort   (default) SIGKILL the process there; a `write` abort first writes half of the data to
//           the temporary file, so a half-written file is left behind as a real kill would;
//   fail    the call fails with EIO;  enospc, erofs, eacces, enotdir: with that errno;
//   stop    SIGSTOP the process there (a test sees it stopped, e.g. holding a lock, and sends
//           SIGCONT); the call then runs normally.
//
// Sites: `write` and `fsync` (the temporary file of WriteFileAtomic / CopyFileAtomic), `rename`
// (its rename over the final name), `read` (ReadFileToString), `download` (a body chunk written to
// a `.part` file), `download-rename` (`.part` → final name).
//
// The variable is read once, on the first call; a malformed value throws underloc::Error so a
// typo cannot make a test pass without its fault. Counting is thread-safe; with several threads
// the n-th call is whichever thread gets there n-th.
#include <filesystem>
#include <string_view>

namespace underloc::fault {

enum class Action { kNone, kAbort, kFail };

struct Hit {
  Action action = Action::kNone;
  int error = 0;  // errno to fail with (kFail)
  explicit operator bool() const { return action != Action::kNone; }
};

// Counts one call at `site` on `path` and says whether it faults (a `stop` happens inside and
// returns no fault). Cheap when UNDERLOC_FAULT is
// unset (one atomic load after the first call).
Hit At(std::string_view site, const std::filesystem::path& path);

// Kills the process now, as `kill -9` would (no destructors, no buffered output flushed).
[[noreturn]] void Kill();

}  // namespace underloc::fault
