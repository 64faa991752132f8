#include "underloc/core/fs.h"

#include <gtest/gtest.h>

#include "underloc/core/atomic_file.h"
#include "underloc/core/error.h"
#include "underloc/core/input_limits.h"
#include "underloc/core/safe_path.h"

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

// Pieces written out of order land at their offsets; the file appears only at Commit, and a
// writer dropped without Commit leaves neither the file nor its temporary.
TEST(Fs, AtomicFileWriterWritesPiecesAndCommitsOnce) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "fs_test_writer";
  fs::remove_all(dir);
  {
    AtomicFileWriter w(dir / "f.bin");
    w.WriteAt(6, "world");
    w.WriteAt(0, "hello ");
    EXPECT_FALSE(fs::exists(dir / "f.bin"));
    w.Commit();
    EXPECT_THROW(w.Commit(), Error);
    EXPECT_THROW(w.WriteAt(0, "x"), Error);
  }
  EXPECT_EQ(ReadFileToString(dir / "f.bin"), "hello world");
  {
    AtomicFileWriter w(dir / "f.bin");
    w.WriteAt(0, "dropped");
  }
  EXPECT_EQ(ReadFileToString(dir / "f.bin"), "hello world");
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

TEST(Fs, CopyFileAtomicAndTemporaryNames) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "fs_test_copy";
  fs::remove_all(dir);
  WriteFileAtomic(dir / "a.bin", std::string("x\0y", 3));
  CopyFileAtomic(dir / "a.bin", dir / "sub" / "b.bin");
  EXPECT_EQ(ReadFileToString(dir / "sub" / "b.bin"), std::string("x\0y", 3));
  EXPECT_TRUE(IsAtomicWriteTemporary("idx/index.json.tmp.123.0"));
  EXPECT_FALSE(IsAtomicWriteTemporary("idx/index.json"));
  EXPECT_FALSE(IsAtomicWriteTemporary("idx/a.tmp.x.1"));
  EXPECT_FALSE(IsAtomicWriteTemporary(".tmp.1.2"));
}

// A parent that is a file: the error names the path and the reason.
TEST(Fs, WriteUnderAFileNamesThePath) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "fs_test_notdir";
  fs::remove_all(dir);
  WriteFileAtomic(dir / "f", "x");
  try {
    WriteFileAtomic(dir / "f" / "g.json", "{}");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "f" / "g.json").string()), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("Not a directory"), std::string::npos) << e.what();
  }
}

TEST(SafePath, OneRuleForEveryUntrustedName) {
  for (const char* ok : {"a.jpg", "img 1.jpg", "..a.jpg", "a..jpg", "é.jpg"})
    EXPECT_EQ(UnsafePathReason(ok, PathShape::kFlat), "") << ok;
  EXPECT_EQ(UnsafePathReason("2015/images/q.jpg", PathShape::kSubfolders), "");
  const std::pair<std::string, std::string> bad[] = {
      {"", "empty"},
      {"..", "'..' component"},
      {".", "'.' component"},
      {"../x.jpg", "folder separator"},
      {"/etc/passwd", "absolute path"},
      {"a\\b.jpg", "backslash"},
      {std::string("a\0b", 3), "NUL"},
      {"a\nb", "control character"},
      {"a\x7f", "control character"},
  };
  for (const auto& [name, why] : bad)
    EXPECT_NE(UnsafePathReason(name, PathShape::kFlat).find(why), std::string::npos) << name;
  EXPECT_NE(UnsafePathReason("a/../../b", PathShape::kSubfolders).find("'..'"), std::string::npos);
  EXPECT_NE(UnsafePathReason("a//b", PathShape::kSubfolders).find("empty"), std::string::npos);
  EXPECT_THROW(SafeJoin("/out", "../x", PathShape::kSubfolders), UnsafePathError);
  EXPECT_EQ(SafeJoin("/out", "a/b.jpg", PathShape::kSubfolders), fs::path("/out/a/b.jpg"));
  // A symbolic link inside the output tree.
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "fs_test_symlink";
  fs::remove_all(dir);
  fs::create_directories(dir / "out");
  fs::create_symlink("/tmp", dir / "out" / "sub");
  EXPECT_THROW(SafeJoinForWriting(dir / "out", "sub/x.jpg", PathShape::kSubfolders),
               UnsafePathError);
  EXPECT_EQ(SafeJoinForWriting(dir / "out", "new/x.jpg", PathShape::kSubfolders),
            dir / "out" / "new" / "x.jpg");
}

TEST(InputLimits, JsonDepthAndSize) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "fs_test_limits";
  fs::remove_all(dir);
  WriteFileAtomic(dir / "deep.json", std::string(65, '[') + std::string(65, ']'));
  try {
    ReadJsonFile(dir / "deep.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("deep.json: nested deeper than 64"), std::string::npos)
        << e.what();
  }
  // Brackets inside strings are text.
  WriteFileAtomic(dir / "text.json", "{\"a\": \"" + std::string(100, '[') + "\\\"\"}");
  EXPECT_EQ(ReadJsonFile(dir / "text.json")["a"].get<std::string>().size(), 101u);
  WriteFileAtomic(dir / "ok.json", std::string(64, '[') + std::string(64, ']'));
  EXPECT_NO_THROW(ReadJsonFile(dir / "ok.json"));
  EXPECT_THROW(ReadJsonFileLimited(dir / "text.json", {.max_bytes = 10, .max_depth = 64}), Error);
}

TEST(Fs, CsvEscape) {
  EXPECT_EQ(CsvEscape("abc"), "abc");
  EXPECT_EQ(CsvEscape("a,b"), "\"a,b\"");
  EXPECT_EQ(CsvEscape("say \"hi\""), "\"say \"\"hi\"\"\"");
}

}  // namespace
}  // namespace underloc
