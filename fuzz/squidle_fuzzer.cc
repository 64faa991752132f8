// SQUIDLE+ media export CSV (datasets/squidle.h), images not required to exist.
#include "fuzz/fuzz_support.h"
#include "underloc/datasets/squidle.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc::datasets;
  const auto dir = underloc::fuzz::FreshDir();
  underloc::fuzz::WriteBytes(dir / "export.csv", underloc::fuzz::AsText(data, size));
  SquidleOptions options;
  options.check_images = false;
  underloc::fuzz::RefuseCleanly("ReadSquidleExport",
                                [&] { (void)ReadSquidleExport(dir / "export.csv", options); });
  return 0;
}
