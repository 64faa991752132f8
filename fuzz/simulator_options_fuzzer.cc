// Simulator YAML configs (simulate/options.h): a config file on top of a preset (its own
// `preset:` key chooses it), then the options' Check().
#include "fuzz/fuzz_support.h"
#include "underloc/simulate/options.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc;
  const auto dir = fuzz::FreshDir();
  fuzz::WriteBytes(dir / "sim.yaml", fuzz::AsText(data, size));
  fuzz::RefuseCleanly("LoadSimulatorOptions", [&] {
    const auto options = simulate::LoadSimulatorOptions("", dir / "sim.yaml");
    options.Check();
  });
  return 0;
}
