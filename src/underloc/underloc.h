#pragma once
// UnderLoc's library API in one include: `#include <underloc/underloc.h>` with the CMake package
// (find_package(UnderLoc) + target_link_libraries(app UnderLoc::underloc)).
//
//   RegisterImages (pipeline/registration.h)  two BGR images -> homography, accepted or why not
//   Index          (pipeline/index.h)         build / open an index of database images
//   Relocalizer    (pipeline/query.h)         query images against an index
//   Error          (core/error.h)             what every entry point throws for bad input
//
// Learned models (features "xfeat", "superpoint", matchers "lighterglue", "lightglue", learned
// global descriptors) exist when the package was built with ONNX Runtime (HasLearnedModels()).
// libunderloc.so registers them itself when it is loaded, so programs linking UnderLoc::underloc
// need no initialisation call; Initialize() does the same explicitly (idempotent, thread-safe),
// for programs that link the static stage libraries of a build tree instead.
#include "underloc/core/error.h"
#include "underloc/core/version.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"
#include "underloc/pipeline/registration.h"

namespace underloc {

// Makes the learned models selectable by name (a no-op without ONNX Runtime). Idempotent.
void Initialize();

// Whether this build has the learned models (ONNX Runtime).
bool HasLearnedModels();

}  // namespace underloc
