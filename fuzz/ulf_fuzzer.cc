// Feature files (.ulf, features/features.h).
#include "fuzz/fuzz_support.h"
#include "underloc/features/features.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto dir = underloc::fuzz::FreshDir();
  underloc::fuzz::WriteBytes(dir / "f.ulf", underloc::fuzz::AsText(data, size));
  underloc::fuzz::RefuseCleanly("ReadFeatureFile", [&] {
    nlohmann::json provenance;
    (void)underloc::ReadFeatureFile(dir / "f.ulf", &provenance);
  });
  return 0;
}
