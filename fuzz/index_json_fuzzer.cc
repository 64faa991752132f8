// index.json (pipeline/index.h): Index::Open on an index folder whose index.json is the input, and
// IndexOptions::FromJson on its producer options. With UNDERLOC_FUZZ_INDEX_FIXTURE set (a real
// index, written by make_seeds; scripts/run-fuzzers.sh sets it) the folder holds that index's
// other artefacts, so a valid manifest opens the whole index; without it only index.json exists.
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "fuzz/fuzz_support.h"
#include "underloc/pipeline/index.h"

namespace {
std::filesystem::path g_dir;
}

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_dir = underloc::fuzz::FreshDir();
  if (const char* fixture = std::getenv("UNDERLOC_FUZZ_INDEX_FIXTURE"))
    std::filesystem::copy(fixture, g_dir, std::filesystem::copy_options::recursive);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text = underloc::fuzz::AsText(data, size);
  underloc::fuzz::WriteBytes(g_dir / "index.json", text);
  underloc::fuzz::RefuseCleanly("Index::Open", [&] { (void)underloc::Index::Open(g_dir); });
  underloc::fuzz::RefuseCleanly("IndexOptions::FromJson", [&] {
    const auto j = nlohmann::json::parse(text);
    const nlohmann::json& o = j.is_object() && j.contains("producer") &&
                                      j["producer"].is_object() && j["producer"].contains("options")
                                  ? j["producer"]["options"]
                                  : j;
    (void)underloc::IndexOptions::FromJson(o);
  });
  return 0;
}
