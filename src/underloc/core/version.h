#pragma once
#include <string>

namespace underloc {

// Project version (from CMake's project() VERSION).
std::string Version();
// Git revision the binary was built from ("unknown" outside a git checkout).
std::string GitRevision();

}  // namespace underloc
