// Atomic file output: everything superodom writes (trajectories, reports, plots, bags) appears
// under its final name only when complete, so a crash or a full disk never leaves a truncated
// file that a later step would read as valid.
#pragma once

#include <cstdio>
#include <stdexcept>
#include <string>

namespace superodom {

// Thrown when a file cannot be created, written, flushed or renamed; what() names the path and
// the OS error.
class FileWriteError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Writes to "<path>.tmp.<pid>" and renames it onto `path` in commit() after fsync (rename(2)
// within one directory is atomic on POSIX). Destroying the writer without commit() removes the
// temporary file and leaves any previous `path` untouched.
class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(const std::string& path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  void write(const void* data, size_t size);
  void write(const std::string& text) { write(text.data(), text.size()); }
  // Flushes, fsyncs, closes and renames onto the final path. Throws FileWriteError.
  void commit();

  const std::string& path() const { return path_; }
  const std::string& tempPath() const { return temp_path_; }

 private:
  void abandon() noexcept;

  std::string path_;
  std::string temp_path_;
  std::FILE* file_ = nullptr;
  bool committed_ = false;
};

// Writes `content` to `path` atomically (see AtomicFileWriter).
void writeFileAtomically(const std::string& path, const std::string& content);

// Returns a unique temporary name for a file that must be produced by another library (e.g. a
// ROS bag or cv::imwrite) and then committed with commitTempFile(): "<path>.tmp.<pid>".
std::string atomicTempPath(const std::string& path);
// fsyncs `temp_path` and renames it onto `path`. Throws FileWriteError (and removes the temp).
void commitTempFile(const std::string& temp_path, const std::string& path);

// The temporary files of this process not yet committed or removed: AtomicFileWriter keeps its
// own there; code producing a file under atomicTempPath() registers it while it writes
// (commitTempFile() unregisters it). A process ended by a signal would leave them behind:
// removeUncommittedTempFiles() is async-signal-safe, for a handler that then ends the process.
void registerTempFile(const std::string& temp_path);
// A temporary directory (a ROS 2 bag directory being built): its entries and itself removed.
void registerTempDirectory(const std::string& temp_dir);
void unregisterTempFile(const std::string& temp_path);
void removeUncommittedTempFiles() noexcept;

// Async-signal-safe (getdents64 + unlinkat, no allocation): removes the entries of the open
// directory `fd` (not its subdirectories' contents).
void removeDirectoryEntriesNoAlloc(int fd) noexcept;

// What SIGKILL or a crash leaves while `path` is written: "<path>.tmp.<pid>" (a file or a
// directory) of a process that no longer exists. Removed by the next writer of `path` (AtomicFileWriter, the bag writers);
// returns how many. A temporary of a live process (another run writing the same file) stays.
int removeDeadTempFiles(const std::string& path) noexcept;

}  // namespace superodom
