#include "core/io/atomic_file.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>

namespace superodom {
namespace {

std::string osError() { return std::strerror(errno); }

// fsync of the file makes its bytes durable before the rename publishes it.
void fsyncPath(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) throw FileWriteError("cannot open '" + path + "' to sync: " + osError());
  const int rc = ::fsync(fd);
  const std::string err = rc != 0 ? osError() : std::string();
  ::close(fd);
  if (rc != 0) throw FileWriteError("fsync of '" + path + "' failed: " + err);
}

// The registry of uncommitted temporary files: fixed slots of atomics and character buffers, so
// that a signal handler can read it. A path that does not fit (or a 65th file) is not
// registered: a signal then leaves it behind, as without the registry. Each slot names the
// process that registered it: a child forked without exec inherits the registry but must not
// remove its parent's files.
struct TempSlot {
  std::atomic<int> state{0};  // 0 free, 1 being filled or cleared, 2 valid
  pid_t owner = 0;
  bool directory = false;
  char path[1024];
};
constexpr int kTempSlots = 64;
TempSlot g_temp_slots[kTempSlots];

}  // namespace

namespace {

void registerTemp(const std::string& temp_path, bool directory) {
  if (temp_path.size() >= sizeof(TempSlot::path)) return;
  for (auto& s : g_temp_slots) {
    int expected = 0;
    if (!s.state.compare_exchange_strong(expected, 1)) continue;
    std::memcpy(s.path, temp_path.c_str(), temp_path.size() + 1);
    s.owner = ::getpid();
    s.directory = directory;
    s.state.store(2, std::memory_order_release);
    return;
  }
}

// The kernel's directory entry layout for getdents64 (glibc's readdir allocates: not
// async-signal-safe).
struct LinuxDirent64 {
  uint64_t d_ino;
  int64_t d_off;
  unsigned short d_reclen;
  unsigned char d_type;
  char d_name[1];
};

}  // namespace

void registerTempFile(const std::string& temp_path) { registerTemp(temp_path, false); }
void registerTempDirectory(const std::string& temp_dir) { registerTemp(temp_dir, true); }

void removeDirectoryEntriesNoAlloc(int fd) noexcept {
  alignas(8) static char buf[4096];
  // Unlinking while reading moves entries: read from the start until nothing is left.
  for (int round = 0; round < 64; ++round) {
    if (::lseek(fd, 0, SEEK_SET) < 0) return;
    const long n = ::syscall(SYS_getdents64, fd, buf, sizeof(buf));
    if (n <= 0) return;
    bool removed = false;
    for (long off = 0; off < n;) {
      const auto* d = reinterpret_cast<const LinuxDirent64*>(buf + off);
      off += d->d_reclen;
      const char* nm = d->d_name;
      if (nm[0] == '.' && (nm[1] == 0 || (nm[1] == '.' && nm[2] == 0))) continue;
      removed |= ::unlinkat(fd, nm, 0) == 0;
    }
    if (!removed) return;
  }
}

void unregisterTempFile(const std::string& temp_path) {
  for (auto& s : g_temp_slots) {
    int expected = 2;
    if (s.state.load(std::memory_order_acquire) != 2 || temp_path != s.path) continue;
    if (s.state.compare_exchange_strong(expected, 1)) s.state.store(0, std::memory_order_release);
    return;
  }
}

void removeUncommittedTempFiles() noexcept {
  const pid_t self = ::getpid();  // async-signal-safe
  for (auto& s : g_temp_slots) {
    if (s.state.load(std::memory_order_acquire) != 2 || s.owner != self) continue;
    if (!s.directory) {
      ::unlink(s.path);
      continue;
    }
    const int fd = ::open(s.path, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) continue;
    removeDirectoryEntriesNoAlloc(fd);
    ::close(fd);
    ::rmdir(s.path);
  }
}

int removeDeadTempFiles(const std::string& path) noexcept {
  const size_t slash = path.rfind('/');
  const std::string dir = slash == std::string::npos ? "." : path.substr(0, slash + 1);
  const std::string prefix =
      (slash == std::string::npos ? path : path.substr(slash + 1)) + ".tmp.";
  DIR* d = ::opendir(dir.c_str());
  if (d == nullptr) return 0;
  int removed = 0;
  const long self = static_cast<long>(::getpid());
  while (const dirent* e = ::readdir(d)) {
    const std::string name = e->d_name;
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
    long pid = 0;
    bool digits = true;
    for (size_t i = prefix.size(); i < name.size() && digits; ++i) {
      digits = name[i] >= '0' && name[i] <= '9' && pid < (1L << 40);
      pid = pid * 10 + (name[i] - '0');
    }
    // kill(pid, 0) fails with ESRCH only when no such process exists (EPERM: it exists).
    if (!digits || pid <= 0 || pid == self) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;
    std::error_code ec;
    removed += std::filesystem::remove_all(dir + name, ec) > 0;
  }
  ::closedir(d);
  return removed;
}

std::string atomicTempPath(const std::string& path) {
  return path + ".tmp." + std::to_string(static_cast<long>(::getpid()));
}

void commitTempFile(const std::string& temp_path, const std::string& path) {
  // Registered until renamed or removed: a signal during the fsync still removes it (after the
  // rename, the handler's unlink of the old name finds nothing).
  try {
    fsyncPath(temp_path);
  } catch (...) {
    std::remove(temp_path.c_str());
    unregisterTempFile(temp_path);
    throw;
  }
  if (std::rename(temp_path.c_str(), path.c_str()) != 0) {
    const std::string err = osError();
    std::remove(temp_path.c_str());
    unregisterTempFile(temp_path);
    throw FileWriteError("cannot rename '" + temp_path + "' to '" + path + "': " + err);
  }
  unregisterTempFile(temp_path);
}

AtomicFileWriter::AtomicFileWriter(const std::string& path)
    : path_(path), temp_path_(atomicTempPath(path)) {
  if (path.empty()) throw FileWriteError("AtomicFileWriter: empty output path");
  removeDeadTempFiles(path_);
  registerTempFile(temp_path_);
  file_ = std::fopen(temp_path_.c_str(), "wb");
  if (file_ == nullptr) {
    const std::string err = osError();
    unregisterTempFile(temp_path_);
    throw FileWriteError("cannot create '" + temp_path_ + "' (for '" + path_ + "'): " + err);
  }
}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) {
    abandon();
    unregisterTempFile(temp_path_);
  }
}

void AtomicFileWriter::abandon() noexcept {
  if (file_ != nullptr) {
    std::fclose(file_);
    file_ = nullptr;
  }
  std::remove(temp_path_.c_str());
}

void AtomicFileWriter::write(const void* data, size_t size) {
  if (committed_ || file_ == nullptr) {
    throw FileWriteError("write to '" + path_ + "' after commit");
  }
  if (size > 0 && std::fwrite(data, 1, size, file_) != size) {
    throw FileWriteError("write to '" + temp_path_ + "' failed: " + osError());
  }
}

void AtomicFileWriter::commit() {
  if (committed_) return;
  if (file_ == nullptr) throw FileWriteError("commit of '" + path_ + "' without an open file");
  if (std::fflush(file_) != 0 || ::fsync(::fileno(file_)) != 0) {
    const std::string err = osError();
    abandon();
    throw FileWriteError("flush of '" + temp_path_ + "' failed: " + err);
  }
  if (std::fclose(file_) != 0) {
    file_ = nullptr;
    const std::string err = osError();
    abandon();
    throw FileWriteError("close of '" + temp_path_ + "' failed: " + err);
  }
  file_ = nullptr;
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    const std::string err = osError();
    abandon();
    throw FileWriteError("cannot rename '" + temp_path_ + "' to '" + path_ + "': " + err);
  }
  unregisterTempFile(temp_path_);
  committed_ = true;
}

void writeFileAtomically(const std::string& path, const std::string& content) {
  AtomicFileWriter w(path);
  w.write(content);
  w.commit();
}

}  // namespace superodom
