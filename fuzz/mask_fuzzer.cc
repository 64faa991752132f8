// Mask images (change/masks.h) of every kind, and the image loader (io/image.h) on the same bytes.
// The first byte picks the mask kind and the file extension; the rest is the file.
#include "fuzz/fuzz_support.h"
#include "underloc/change/masks.h"
#include "underloc/io/image.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc;
  using namespace underloc::change;
  if (size == 0) return 0;
  static const char* const kExtensions[] = {".png", ".tif", ".pgm", ".jpg"};
  const auto dir = fuzz::FreshDir();
  const auto path = dir / (std::string("mask") + kExtensions[(data[0] >> 2) % 4]);
  fuzz::WriteBytes(path, fuzz::AsText(data + 1, size - 1));
  ClassTable table;
  table.classes = {{0, "sand", {0, 0, 0}}, {1, "coral", {0, 0, 255}}, {2, "algae", {0, 255, 0}}};
  const MaskKind kind = static_cast<MaskKind>(data[0] % 3);
  fuzz::RefuseCleanly("ReadMaskFile", [&] { (void)ReadMaskFile(path, kind, {}, &table); });
  fuzz::RefuseCleanly("LoadImageBgr", [&] { (void)LoadImageBgr(path); });
  return 0;
}
