#include "underloc/core/fault.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <mutex>
#include <optional>
#include <string>

#include "underloc/core/error.h"

namespace underloc::fault {
namespace {

struct Spec {
  std::string site;  // "write" or "write.ulf"
  long n = 0;
  Hit hit;
  bool stop = false;  // SIGSTOP instead of a fault
};

// Parses UNDERLOC_FAULT; nullopt when unset or empty.
std::optional<Spec> Parse(const char* env) {
  if (!env || !*env) return std::nullopt;
  const std::string v = env;
  const auto bad = [&](const std::string& why) {
    return Error("UNDERLOC_FAULT='" + v + "': " + why +
                 " (expected <site>:<n>[:abort|fail|enospc|erofs|eacces|enotdir|stop])");
  };
  const auto c1 = v.find(':');
  if (c1 == std::string::npos || c1 == 0) throw bad("no site");
  const auto c2 = v.find(':', c1 + 1);
  Spec s;
  s.site = v.substr(0, c1);
  const std::string base = s.site.substr(0, s.site.find('.'));
  if (base != "write" && base != "fsync" && base != "rename" && base != "read" &&
      base != "download" && base != "download-rename")
    throw bad("unknown site '" + base + "'");
  const std::string n = v.substr(c1 + 1, c2 == std::string::npos ? std::string::npos : c2 - c1 - 1);
  char* end = nullptr;
  s.n = std::strtol(n.c_str(), &end, 10);
  if (n.empty() || *end != '\0' || s.n < 1) throw bad("n must be a whole number >= 1");
  const std::string action = c2 == std::string::npos ? "abort" : v.substr(c2 + 1);
  if (action == "abort") {
    s.hit = {Action::kAbort, 0};
  } else if (action == "stop") {
    s.stop = true;
  } else if (action == "fail") {
    s.hit = {Action::kFail, EIO};
  } else if (action == "enospc") {
    s.hit = {Action::kFail, ENOSPC};
  } else if (action == "erofs") {
    s.hit = {Action::kFail, EROFS};
  } else if (action == "eacces") {
    s.hit = {Action::kFail, EACCES};
  } else if (action == "enotdir") {
    s.hit = {Action::kFail, ENOTDIR};
  } else {
    throw bad("unknown action '" + action + "'");
  }
  return s;
}

const std::optional<Spec>& TheSpec() {
  static const std::optional<Spec> spec = Parse(std::getenv("UNDERLOC_FAULT"));
  return spec;
}

std::atomic<long> calls{0};

}  // namespace

Hit At(std::string_view site, const std::filesystem::path& path) {
  const auto& spec = TheSpec();
  if (!spec) return {};
  if (spec->site != site) {
    // "write.ulf": the site, a dot, and the extension of the file (without its temporary suffix).
    const std::string ext = path.extension().string();
    if (ext.empty() || spec->site.size() != site.size() + ext.size() ||
        spec->site.compare(0, site.size(), site) != 0 ||
        spec->site.compare(site.size(), std::string::npos, ext) != 0)
      return {};
  }
  if (++calls != spec->n) return {};
  if (spec->stop) {
    ::raise(SIGSTOP);
    return {};
  }
  return spec->hit;
}

void Kill() {
  ::raise(SIGKILL);
  std::_Exit(137);  // not reached
}

}  // namespace underloc::fault
