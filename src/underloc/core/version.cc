#include "underloc/core/version.h"

namespace underloc {
std::string Version() { return UNDERLOC_VERSION; }
std::string GitRevision() { return UNDERLOC_GIT_REVISION; }
}  // namespace underloc
