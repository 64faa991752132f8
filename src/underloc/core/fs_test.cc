#include "underloc/core/fs.h"

#include <gtest/gtest.h>

#include "underloc/core/error.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

TEST(Fs, AtomicWriteLeavesNoTemporaries) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "fs_test";
  fs::remove_all(dir);
  WriteFileAtomic(dir / "a.txt", "hello");
  WriteFileAtomic(dir / "a.txt", "world");
  EXPECT_EQ(ReadFileToString(dir / "a.txt"), "world");
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  EXPECT_EQ(n, 1);
}

TEST(Fs, MissingFileNamesThePath) {
  try {
    ReadFileToString("/nonexistent/x.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/x.json"), std::string::npos);
  }
}

TEST(Fs, CsvEscape) {
  EXPECT_EQ(CsvEscape("abc"), "abc");
  EXPECT_EQ(CsvEscape("a,b"), "\"a,b\"");
  EXPECT_EQ(CsvEscape("say \"hi\""), "\"say \"\"hi\"\"\"");
}

}  // namespace
}  // namespace underloc
