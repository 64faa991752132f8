// VSLAM-LAB sequences (datasets/vslamlab.h), both layouts. The input is up to four files separated
// by kFileSeparator lines: the image list, groundtruth, calibration.yaml, and a layout selector
// whose first character picks the file names: '0' rgb.csv + groundtruth.csv (current), '1'
// rgb.txt + groundtruth.txt (legacy TUM), '2' rgb.txt + groundtruth.csv (legacy, seconds).
#include "fuzz/fuzz_support.h"
#include "underloc/datasets/vslamlab.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc::datasets;
  const auto parts = underloc::fuzz::SplitFiles(underloc::fuzz::AsText(data, size), 4);
  const char layout = parts[3].empty() ? '0' : parts[3][0];
  const char* rgb = layout == '0' ? "rgb.csv" : "rgb.txt";
  const char* gt = layout == '1' ? "groundtruth.txt" : "groundtruth.csv";
  const auto dir = underloc::fuzz::FreshDir();
  underloc::fuzz::WriteBytes(dir / rgb, parts[0]);
  if (!parts[1].empty()) underloc::fuzz::WriteBytes(dir / gt, parts[1]);
  if (!parts[2].empty()) underloc::fuzz::WriteBytes(dir / "calibration.yaml", parts[2]);
  VslamLabOptions options;
  options.require_images_exist = false;
  underloc::fuzz::RefuseCleanly("ReadVslamLab", [&] { (void)ReadVslamLab(dir, options); });
  return 0;
}
