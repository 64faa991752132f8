// Float matrix files (retrieval/vlad.h): global.bin (read, and mapped as Index::Open does),
// vocabulary.bin (through the vlad global descriptor's Load) and pca.bin (PcaWhitening::Read).
#include "fuzz/fuzz_support.h"
#include "underloc/retrieval/global_descriptor.h"
#include "underloc/retrieval/pca.h"
#include "underloc/retrieval/vlad.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto dir = underloc::fuzz::FreshDir();
  const std::string_view bytes = underloc::fuzz::AsText(data, size);
  underloc::fuzz::WriteBytes(dir / "global.bin", bytes);
  underloc::fuzz::RefuseCleanly("ReadMatrixFile", [&] {
    std::vector<std::string> names;
    nlohmann::json provenance;
    (void)underloc::ReadMatrixFile(dir / "global.bin", &names, &provenance);
  });
  // The mapped reader (Index::Open's) touches every value it maps: a wrong size is a crash.
  underloc::fuzz::RefuseCleanly("MappedMatrixFile::Open", [&] {
    std::vector<std::string> names;
    nlohmann::json provenance;
    const auto m = underloc::MappedMatrixFile::Open(dir / "global.bin", &names, &provenance);
    volatile float sum = m.matrix().sum();
    (void)sum;
  });
  underloc::fuzz::RefuseCleanly("PcaWhitening::Read",
                                [&] { (void)underloc::PcaWhitening::Read(dir / "global.bin"); });
  std::filesystem::rename(dir / "global.bin", dir / "vocabulary.bin");
  underloc::fuzz::RefuseCleanly("vlad Load", [&] {
    underloc::GlobalOptions options;
    options.vlad.num_clusters = 4;
    (void)underloc::CreateGlobalDescriptor(options)->Load(dir);
  });
  return 0;
}
