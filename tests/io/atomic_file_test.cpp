#include "core/io/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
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

// What a signal handler calls before the process ends: every uncommitted temporary file goes,
// committed files and the previous content stay.
TEST(AtomicFileWriter, UncommittedTemporariesAreRemovedForASignalHandler) {
  const auto dir = test::scratchDir("atomic_signal");
  const std::string path = (dir / "out.txt").string();
  writeFileAtomically(path, "old");
  const std::string other = (dir / "bag").string();
  const pid_t pid = fork();
  if (pid == 0) {
    AtomicFileWriter w(path);
    w.write("new partial content");
    const std::string temp = atomicTempPath(other);  // a file another library produces
    registerTempFile(temp);
    std::FILE* f = std::fopen(temp.c_str(), "wb");
    if (f) std::fclose(f);
    removeUncommittedTempFiles();
    _exit(0);  // as the handler's re-raise would end it: no destructor runs
  }
  int st = 0;
  waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(slurp(path), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

// A child forked without exec (e.g. an out-of-process plugin host) inherits the registry; its
// cleanup must not remove the parent's temporaries.
TEST(AtomicFileWriter, AForkedChildDoesNotRemoveItsParentsTemporaries) {
  const auto dir = test::scratchDir("atomic_fork");
  const std::string path = (dir / "out.txt").string();
  AtomicFileWriter w(path);
  w.write("parent's content");
  const pid_t pid = fork();
  if (pid == 0) {
    removeUncommittedTempFiles();
    _exit(0);
  }
  int st = 0;
  waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_TRUE(fs::exists(w.tempPath()));
  w.commit();
  EXPECT_EQ(slurp(path), "parent's content");
}

// SIGKILL while a file is written leaves "<path>.tmp.<pid>" (no handler runs); the next writer of
// that path removes it. Temporaries of live processes, of other files, and names that only look
// alike stay.
TEST(AtomicFileWriter, TheNextWriterRemovesTheTemporaryOfAKilledOne) {
  const auto dir = test::scratchDir("atomic_dead");
  const std::string path = (dir / "out.txt").string();
  writeFileAtomically(path, "old");
  const pid_t pid = fork();
  if (pid == 0) {
    AtomicFileWriter w(path);
    w.write("half of it");
    std::fflush(nullptr);
    ::raise(SIGKILL);
    _exit(1);
  }
  int st = 0;
  waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFSIGNALED(st) && WTERMSIG(st) == SIGKILL);
  const std::string dead = path + ".tmp." + std::to_string(pid);
  ASSERT_TRUE(fs::exists(dead));
  EXPECT_EQ(slurp(path), "old");
  // A live process's temporary (this test's parent), another file's, a non-numeric suffix.
  const std::string live = path + ".tmp." + std::to_string(static_cast<long>(getppid()));
  const std::string other = (dir / "other.txt").string() + ".tmp." + std::to_string(pid);
  const std::string alike = path + ".tmp." + std::to_string(pid) + "x";
  for (const auto& f : {live, other, alike}) std::ofstream(f) << "x";
  writeFileAtomically(path, "new");
  EXPECT_EQ(slurp(path), "new");
  EXPECT_FALSE(fs::exists(dead));
  for (const auto& f : {live, other, alike}) EXPECT_TRUE(fs::exists(f)) << f;
  EXPECT_EQ(removeDeadTempFiles(path), 0);
}
