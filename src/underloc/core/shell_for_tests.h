#pragma once
// Header-only helper of the tests that run the `underloc` binary: a shell command's exit status,
// whether SIGKILL ended it (the fault hook's abort, core/fault.h) and its output.
#include <signal.h>
#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace underloc::testing {

struct ShellResult {
  int code = -1;        // exit status; -1 when a signal ended it
  bool killed = false;  // by SIGKILL
  std::string out;      // stdout and stderr
};

// Runs `cmd` with sh, capturing stdout and stderr. Start `cmd` with `exec` for the status of the
// program itself rather than of the shell.
inline ShellResult RunShell(const std::string& cmd) {
  ShellResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  while (std::fgets(buf, sizeof(buf), p)) r.out += buf;
  const int st = pclose(p);
  r.killed = WIFSIGNALED(st) && WTERMSIG(st) == SIGKILL;
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

}  // namespace underloc::testing
