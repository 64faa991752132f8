// calibration.yaml of VSLAM-LAB sequences (datasets/vslamlab.h), both dialects: YAML 1.2 with a
// `cameras:` list and OpenCV's `%YAML:1.0` with `Camera.fx` keys.
#include "fuzz/fuzz_support.h"
#include "underloc/datasets/vslamlab.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc::datasets;
  const auto dir = underloc::fuzz::FreshDir();
  underloc::fuzz::WriteBytes(dir / "calibration.yaml", underloc::fuzz::AsText(data, size));
  underloc::fuzz::RefuseCleanly("ReadCalibrationYaml", [&] {
    if (const auto c = ReadCalibrationYaml(dir / "calibration.yaml")) (void)c->HasDistortion();
  });
  return 0;
}
