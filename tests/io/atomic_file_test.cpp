#include "core/io/atomic_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "test_paths.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {
std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
}  // namespace

TEST(AtomicFileWriter, CommitPublishesContentAndRemovesTemp) {
  const auto dir = test::scratchDir("atomic_commit");
  const std::string path = (dir / "out.txt").string();
  {
    AtomicFileWriter w(path);
    EXPECT_TRUE(fs::exists(w.tempPath()));
    EXPECT_FALSE(fs::exists(path));  // nothing under the final name before commit
    w.write("hello ");
    w.write(std::string("world\n"));
    w.commit();
    EXPECT_FALSE(fs::exists(w.tempPath()));
  }
  EXPECT_EQ(slurp(path), "hello world\n");
}

TEST(AtomicFileWriter, DestructionWithoutCommitKeepsOldFileAndRemovesTemp) {
  const auto dir = test::scratchDir("atomic_abandon");
  const std::string path = (dir / "out.txt").string();
  writeFileAtomically(path, "old");
  std::string temp;
  {
    AtomicFileWriter w(path);
    temp = w.tempPath();
    w.write("new partial content");
  }
  EXPECT_FALSE(fs::exists(temp));
  EXPECT_EQ(slurp(path), "old");
  // Exactly one file left in the directory: no stray temporaries.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(AtomicFileWriter, ReplacesExistingFile) {
  const auto dir = test::scratchDir("atomic_replace");
  const std::string path = (dir / "a.bin").string();
  writeFileAtomically(path, std::string("first"));
  const std::string binary("\x00\x01\xff", 3);
  writeFileAtomically(path, binary);
  EXPECT_EQ(slurp(path), binary);
}

TEST(AtomicFileWriter, UnwritableDirectoryThrowsWithPath) {
  try {
    writeFileAtomically("/nonexistent_dir_superodom/x.txt", "x");
    FAIL() << "expected FileWriteError";
  } catch (const FileWriteError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent_dir_superodom/x.txt"), std::string::npos);
  }
}

TEST(AtomicFileWriter, WriteAfterCommitThrows) {
  const auto dir = test::scratchDir("atomic_after");
  AtomicFileWriter w((dir / "x").string());
  w.commit();
  EXPECT_THROW(w.write("late"), FileWriteError);
}

TEST(AtomicTempFile, CommitTempFileRenames) {
  const auto dir = test::scratchDir("atomic_tempfile");
  const std::string path = (dir / "bag.bag").string();
  const std::string tmp = atomicTempPath(path);
  { std::ofstream(tmp) << "payload"; }
  commitTempFile(tmp, path);
  EXPECT_FALSE(fs::exists(tmp));
  EXPECT_EQ(slurp(path), "payload");
  EXPECT_THROW(commitTempFile((dir / "missing").string(), path), FileWriteError);
}
