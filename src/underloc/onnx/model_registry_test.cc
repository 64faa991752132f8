#include "underloc/onnx/model_registry.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>

#include "underloc/core/error.h"

namespace fs = std::filesystem;
using namespace underloc;
using namespace underloc::onnx;

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, FileMatchesString) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "onnx_registry";
  fs::create_directories(dir);
  std::string data(200000, '\0');
  for (size_t k = 0; k < data.size(); ++k) data[k] = static_cast<char>(k * 7 + 3);
  { std::ofstream(dir / "x.onnx", std::ios::binary) << data; }
  EXPECT_EQ(Sha256File(dir / "x.onnx"), Sha256Hex(data));
  EXPECT_THROW(Sha256File(dir / "missing.onnx"), Error);
  const auto checks = CheckModelDir(dir);
  ASSERT_EQ(checks.size(), 1u);
  EXPECT_TRUE(checks[0].ok());  // not pinned
}

TEST(ModelRegistry, EntriesAreCompleteAndSuperPointIsNonCommercial) {
  std::set<std::string> names;
  for (const auto& m : ModelRegistry()) {
    EXPECT_TRUE(names.insert(m.name).second) << m.name;
    EXPECT_FALSE(m.contract.empty()) << m.name;
    EXPECT_FALSE(m.preprocessing.empty()) << m.name;
    EXPECT_FALSE(m.source.empty()) << m.name;
    EXPECT_FALSE(m.licence.empty()) << m.name;
    for (const auto& f : m.known_files) EXPECT_EQ(f.sha256.size(), 64u) << f.name;
    EXPECT_EQ(ModelInfoToJson(m)["name"], m.name);
  }
  for (const char* n : {"xfeat", "lighterglue", "superpoint", "lightglue", "megaloc", "mixvpr",
                        "cosplace", "netvlad", "cricavpr", "custom"})
    EXPECT_TRUE(names.count(n)) << n;
  for (const auto& m : ModelRegistry())
    if (m.name == "superpoint") {
      EXPECT_NE(m.licence.find("NON-COMMERCIAL"), std::string::npos);
    }
}

TEST(ModelRegistry, PinnedSumsOfTheSharedXFeatFiles) {
  const fs::path dir = fs::path(UNDERLOC_SHARED_DATA) / "models" / "xfeat";
  if (!fs::exists(dir / "lighterglue_L3.onnx")) GTEST_SKIP() << "needs " << dir;
  const auto checks = CheckModelDir(dir);
  ASSERT_EQ(checks.size(), 3u);
  for (const auto& c : checks) {
    EXPECT_FALSE(c.expected.empty()) << c.path;
    EXPECT_TRUE(c.ok()) << c.path << " " << c.sha256;
  }
}

TEST(ModelsCommand, ListsRegistryAndChecksFiles) {
  const fs::path cli = UNDERLOC_CLI_PATH;
  if (!fs::exists(cli)) GTEST_SKIP() << "build underloc_cli first (" << cli << ")";
  const fs::path out = fs::path(UNDERLOC_TEST_TMP) / "onnx_registry" / "models.json";
  fs::create_directories(out.parent_path());
  std::string cmd = cli.string() + " models --json > " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream in(out);
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["models"].size(), ModelRegistry().size());
  EXPECT_FALSE(j["onnxruntime"].get<std::string>().empty());
  const fs::path dir = fs::path(UNDERLOC_SHARED_DATA) / "models" / "xfeat";
  if (!fs::exists(dir / "lighterglue_L3.onnx")) return;
  cmd = cli.string() + " models --check --json --models " + dir.string() + " > " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream in2(out);
  const nlohmann::json k = nlohmann::json::parse(in2);
  ASSERT_EQ(k["files"].size(), 3u);
  for (const auto& f : k["files"]) {
    EXPECT_TRUE(f["sha256_ok"].get<bool>()) << f.dump();
    EXPECT_TRUE(f["contract_ok"].get<bool>()) << f.dump();
  }
}
