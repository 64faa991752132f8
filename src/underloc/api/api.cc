// The functions of the umbrella header underloc/underloc.h, compiled into libunderloc.so only.
#include "underloc/underloc.h"

#ifdef UNDERLOC_HAVE_ONNX
#include "underloc/onnx/register.h"
#endif

namespace underloc {

void Initialize() {
#ifdef UNDERLOC_HAVE_ONNX
  RegisterOnnxModels();
#endif
}

bool HasLearnedModels() {
#ifdef UNDERLOC_HAVE_ONNX
  return true;
#else
  return false;
#endif
}

namespace {
// Registers the learned models when the shared library is loaded, before any API call. Safe
// during static initialisation: the registries it fills are function-local statics, made on
// first use whatever the order in which the library's objects are initialised.
struct InitializeOnLoad {
  InitializeOnLoad() { Initialize(); }
};
[[maybe_unused]] const InitializeOnLoad initialize_on_load;
}  // namespace

}  // namespace underloc
