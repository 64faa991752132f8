// Homography files (geometry/homography.h): plain text matrices and JSON {"H": ...} / {"pairs":
// [...]}.
#include "fuzz/fuzz_support.h"
#include "underloc/geometry/homography.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto dir = underloc::fuzz::FreshDir();
  underloc::fuzz::WriteBytes(dir / "H.txt", underloc::fuzz::AsText(data, size));
  underloc::fuzz::RefuseCleanly("ReadHomographyFile",
                                [&] { (void)underloc::ReadHomographyFile(dir / "H.txt"); });
  return 0;
}
