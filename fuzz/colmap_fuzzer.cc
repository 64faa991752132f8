// COLMAP text models (datasets/colmap.h): cameras.txt and images.txt separated by a
// kFileSeparator line.
#include "fuzz/fuzz_support.h"
#include "underloc/datasets/colmap.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc::datasets;
  const auto parts = underloc::fuzz::SplitFiles(underloc::fuzz::AsText(data, size), 2);
  const auto dir = underloc::fuzz::FreshDir();
  underloc::fuzz::WriteBytes(dir / "cameras.txt", parts[0]);
  underloc::fuzz::WriteBytes(dir / "images.txt", parts[1]);
  ColmapOptions options;
  options.images_dir = dir;
  options.require_images_exist = false;
  underloc::fuzz::RefuseCleanly("ReadColmapText", [&] { (void)ReadColmapText(dir, options); });
  return 0;
}
