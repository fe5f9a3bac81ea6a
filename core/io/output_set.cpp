#include "core/io/output_set.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

namespace superodom {

const char* const kOutputSetCommittingMarker = ".superodom-committing";
const char* const kOutputSetPartialPrefix = ".superodom-partial-";

namespace {

namespace fs = std::filesystem;

std::string osError(int e = errno) { return std::strerror(e); }

void (*g_commit_hook)(const char*) = nullptr;
void hook(const char* step) {
  if (g_commit_hook) g_commit_hook(step);
}

// ------------------------------------------------------------------ signal-handler registry
// The partial directories of this process's live sets, for discardUnpublishedOutputSets(): only
// atomics and fixed buffers, so that a signal handler can read them.
struct Slot {
  std::atomic<bool> used{false};    // claimed by an OutputSet
  std::atomic<bool> active{false};  // fields below valid
  std::atomic<bool> publishing{false};
  pid_t owner = 0;  // a child forked without exec must not discard its parent's sets
  int parent_fd = -1, dir_fd = -1;
  char name[64] = {0};
};
constexpr int kSlots = 16;
Slot g_slots[kSlots];

int claimSlot(int parent_fd, int dir_fd, const std::string& name) {
  if (name.size() >= sizeof(Slot::name)) return -1;
  for (int i = 0; i < kSlots; ++i) {
    bool expected = false;
    if (!g_slots[i].used.compare_exchange_strong(expected, true)) continue;
    Slot& s = g_slots[i];
    s.owner = ::getpid();
    s.parent_fd = parent_fd;
    s.dir_fd = dir_fd;
    std::memcpy(s.name, name.c_str(), name.size() + 1);
    s.publishing.store(false);
    s.active.store(true, std::memory_order_release);
    return i;
  }
  return -1;  // more live sets than slots: a second signal leaves this one to the next run
}

void releaseSlot(int i) {
  if (i < 0) return;
  g_slots[i].active.store(false, std::memory_order_release);
  g_slots[i].used.store(false, std::memory_order_release);
}

// ------------------------------------------------------------------ directory helpers
class DirFd {
 public:
  explicit DirFd(const std::string& path)
      : fd_(::open(path.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC)) {}
  ~DirFd() {
    if (fd_ >= 0) ::close(fd_);
  }
  DirFd(const DirFd&) = delete;
  DirFd& operator=(const DirFd&) = delete;
  int get() const { return fd_; }
  int release() {
    const int f = fd_;
    fd_ = -1;
    return f;
  }

 private:
  int fd_;
};

// An exclusive flock on a directory for one scope; a file system without flock (some network
// file systems) makes it a no-op: the protocol then relies on process ids alone.
class DirLock {
 public:
  explicit DirLock(int fd) : fd_(fd) {
    if (fd_ < 0) return;
    while (::flock(fd_, LOCK_EX) != 0 && errno == EINTR) {
    }
  }
  ~DirLock() {
    if (fd_ >= 0) ::flock(fd_, LOCK_UN);
  }
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;

 private:
  int fd_;
};

void fsyncDir(int fd, const std::string& path) {
  if (fd >= 0 && ::fsync(fd) != 0 && errno != EINVAL)
    throw FileWriteError("fsync of directory '" + path + "' failed: " + osError());
}

bool plainName(const std::string& n) {
  return !n.empty() && n[0] != '.' && n.find('/') == std::string::npos &&
         n.find('\n') == std::string::npos && n.find('\0') == std::string::npos;
}

// The pid in "<prefix><pid>[-<n>]", 0 if none.
long pidIn(const std::string& name, const std::string& prefix) {
  if (name.rfind(prefix, 0) != 0) return 0;
  long pid = 0;
  size_t i = prefix.size();
  for (; i < name.size() && std::isdigit(static_cast<unsigned char>(name[i])); ++i)
    pid = pid * 10 + (name[i] - '0');
  return i > prefix.size() ? pid : 0;
}

bool pidDead(long pid) {
  return pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

// Whether the writer of a partial directory is gone: its flock can be taken (the kernel dropped
// it when the writer ended), or, without flock support, its process no longer exists.
bool writerGone(const std::string& partial, long pid) {
  const DirFd fd(partial);
  if (fd.get() < 0) return pidDead(pid);
  if (::flock(fd.get(), LOCK_EX | LOCK_NB) == 0) {
    ::flock(fd.get(), LOCK_UN);
    return true;
  }
  if (errno == EWOULDBLOCK) return false;
  return pidDead(pid);
}

// The publication steps of a manifest, executed in order. In recovery (`recovering`), a missing
// source of a rename is one an interrupted publication had already moved; and once `last` has
// left the partial directory every rename was done (it is renamed last), so nothing is redone
// (its "unlink last" would remove the new file).
struct Manifest {
  std::string partial, last;
  long pid = 0;
  std::vector<std::pair<std::string, std::string>> ops;  // ("unlink"|"rename", name)
};

std::string manifestText(const Manifest& m) {
  std::string s = "superodom output set 1\npartial " + m.partial + "\npid " +
                  std::to_string(m.pid) + "\nlast " + m.last + "\n";
  for (const auto& [op, name] : m.ops) s += op + " " + name + "\n";
  return s;
}

bool parseManifest(const std::string& text, Manifest& m) {
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line) || line != "superodom output set 1") return false;
  while (std::getline(in, line)) {
    const size_t sp = line.find(' ');
    if (sp == std::string::npos) return false;
    const std::string key = line.substr(0, sp), value = line.substr(sp + 1);
    if (key == "partial") {
      if (pidIn(value, kOutputSetPartialPrefix) == 0 || value.find('/') != std::string::npos)
        return false;
      m.partial = value;
    } else if (key == "pid") {
      m.pid = std::atol(value.c_str());
    } else if (key == "last") {
      if (!plainName(value)) return false;
      m.last = value;
    } else if (key == "unlink" || key == "rename") {
      if (!plainName(value)) return false;
      m.ops.emplace_back(key, value);
    } else {
      return false;
    }
  }
  return !m.partial.empty() && !m.last.empty();
}

void applyManifest(const Manifest& m, const std::string& dir, int dir_fd, int partial_fd,
                   bool recovering) {
  const auto fail = [&](const std::string& what, const std::string& name, int e) {
    throw FileWriteError("publishing the outputs in '" + dir + "' stopped half-way: cannot " +
                         what + " '" + name + "': " + osError(e) + "; the set is marked " +
                         "incomplete (" + kOutputSetCommittingMarker +
                         ") and the next run into this directory completes it");
  };
  if (recovering) {
    struct stat st {};
    if (partial_fd < 0 || ::fstatat(partial_fd, m.last.c_str(), &st, 0) != 0) return;
  }
  bool unlinked = false;
  for (const auto& [op, name] : m.ops) {
    if (op == "unlink") {
      if (::unlinkat(dir_fd, name.c_str(), 0) != 0 && errno != ENOENT) fail("remove", name, errno);
      continue;
    }
    if (!unlinked) {
      unlinked = true;
      hook("unlinked");
    }
    if (::renameat(partial_fd, name.c_str(), dir_fd, name.c_str()) != 0) {
      if (!(recovering && errno == ENOENT)) fail("rename into place", name, errno);
    }
    hook(("renamed " + name).c_str());
  }
  fsyncDir(dir_fd, dir);
}

// What dead writers left in `dir` (the caller holds the directory's flock): an interrupted
// publication is finished, a partial directory removed, a temporary file of an older superodom
// ("<member>.tmp.<pid>") removed.
void recover(const std::string& dir, int dir_fd, const std::vector<std::string>& members,
             const OutputSet::Log& log) {
  const auto say = [&](const std::string& s) {
    if (log) log("outputs: " + dir + ": " + s);
  };
  const fs::path marker = fs::path(dir) / kOutputSetCommittingMarker;
  std::error_code ec;
  if (fs::exists(marker, ec)) {
    std::ifstream in(marker);
    std::stringstream text;
    text << in.rdbuf();
    Manifest m;
    if (!parseManifest(text.str(), m))
      throw FileWriteError(marker.string() +
                           ": not a superodom publication manifest; remove it if the files in '" +
                           dir + "' are what you expect");
    const std::string partial = (fs::path(dir) / m.partial).string();
    {
      const DirFd pfd(partial);
      applyManifest(m, dir, dir_fd, pfd.get(), true);
    }
    fs::remove(marker, ec);
    fs::remove_all(partial, ec);
    fsyncDir(dir_fd, dir);
    say("finished publishing the output set of run pid " + std::to_string(m.pid) +
        ", which was stopped while publishing it (" + kOutputSetCommittingMarker + ")");
  }
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    const long pid = pidIn(name, kOutputSetPartialPrefix);
    if (pid != 0) {
      if (!writerGone(e.path().string(), pid)) continue;  // a live run writes here too
      std::error_code rm;
      fs::remove_all(e.path(), rm);
      say("removed " + name + ", the unpublished outputs of run pid " + std::to_string(pid) +
          ", which ended without publishing them (killed?)");
      continue;
    }
    for (const auto& member : members) {
      const long tpid = pidIn(name, member + ".tmp.");
      if (tpid != 0 && name == member + ".tmp." + std::to_string(tpid) && pidDead(tpid)) {
        std::error_code rm;
        fs::remove(e.path(), rm);
        say("removed " + name + ", a temporary file of run pid " + std::to_string(tpid) +
            ", which no longer exists");
      }
    }
  }
}

}  // namespace

// ------------------------------------------------------------------ OutputSet
void OutputSet::File::write(const void* data, size_t size) {
  if (file_ == nullptr) throw FileWriteError("write to output '" + name_ + "' after it was closed");
  if (size > 0 && std::fwrite(data, 1, size, file_) != size)
    throw FileWriteError("write to '" + path_ + "' (output " + name_ + ") failed: " + osError());
}

OutputSet::OutputSet(const std::string& directory, std::vector<std::string> members, Log log)
    : dir_(directory), members_(std::move(members)), log_(std::move(log)) {
  if (dir_.empty()) throw FileWriteError("output directory: empty path");
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) throw FileWriteError("cannot create output directory '" + dir_ + "': " + ec.message());
  DirFd dfd(dir_);
  if (dfd.get() < 0)
    throw FileWriteError("cannot open output directory '" + dir_ + "': " + osError());
  {
    DirLock lock(dfd.get());
    recover(dir_, dfd.get(), members_, log_);
  }
  // .superodom-partial-<pid>, or -<pid>-<n> for a further set of this process.
  const std::string base = kOutputSetPartialPrefix + std::to_string(static_cast<long>(::getpid()));
  for (int n = 0; partial_.empty(); ++n) {
    const std::string name = n == 0 ? base : base + "-" + std::to_string(n);
    const std::string path = (fs::path(dir_) / name).string();
    if (::mkdir(path.c_str(), 0755) == 0) {
      partial_name_ = name;
      partial_ = path;
    } else if (errno != EEXIST || n > 1000) {
      throw FileWriteError("cannot create '" + path + "': " + osError());
    }
  }
  DirFd pfd(partial_);
  if (pfd.get() < 0 || (::flock(pfd.get(), LOCK_EX | LOCK_NB) != 0 && errno != ENOLCK &&
                        errno != EOPNOTSUPP && errno != EINVAL)) {
    const std::string e = osError();
    fs::remove_all(partial_, ec);
    throw FileWriteError("cannot open and lock '" + partial_ + "': " + e);
  }
  partial_fd_ = pfd.release();
  dir_fd_ = dfd.release();
  slot_ = claimSlot(dir_fd_, partial_fd_, partial_name_);
}

OutputSet::~OutputSet() {
  if (!committed_) abandon();
}

void OutputSet::abandon() noexcept {
  releaseSlot(slot_);
  slot_ = -1;
  for (auto& f : files_) {
    if (f->file_) std::fclose(f->file_);
    f->file_ = nullptr;
  }
  // A publication that failed half-way keeps the rest of the set for the next run's recovery.
  if (!publishing_ && !partial_.empty()) {
    std::error_code ec;
    fs::remove_all(partial_, ec);
  }
  closeFds();
}

OutputSet::File& OutputSet::open(const std::string& name) {
  if (committed_) throw FileWriteError("output set '" + dir_ + "' already published");
  if (!plainName(name)) throw FileWriteError("output file name '" + name + "' is not a plain name");
  if (std::find(names_.begin(), names_.end(), name) != names_.end())
    throw FileWriteError("output '" + name + "' written twice into '" + dir_ + "'");
  auto f = std::make_unique<File>();
  f->name_ = name;
  f->path_ = (fs::path(partial_) / name).string();
  f->file_ = std::fopen(f->path_.c_str(), "wbe");
  if (f->file_ == nullptr)
    throw FileWriteError("cannot create '" + f->path_ + "' (output " + name + "): " + osError());
  names_.push_back(name);
  files_.push_back(std::move(f));
  return *files_.back();
}

void OutputSet::closeFile(File& f) {
  if (f.file_ == nullptr) return;
  std::FILE* file = f.file_;
  f.file_ = nullptr;
  if (std::fflush(file) != 0 || ::fsync(::fileno(file)) != 0) {
    const std::string e = osError();
    std::fclose(file);
    throw FileWriteError("write to '" + f.path_ + "' (output " + f.name_ + ") failed: " + e);
  }
  if (std::fclose(file) != 0)
    throw FileWriteError("close of '" + f.path_ + "' (output " + f.name_ +
                         ") failed: " + osError());
}

void OutputSet::add(const std::string& name, const std::string& content) {
  File& f = open(name);
  f.write(content);
  closeFile(f);
}

void OutputSet::commit(const std::string& last) {
  if (committed_) return;
  if (std::find(names_.begin(), names_.end(), last) == names_.end())
    throw FileWriteError("output set '" + dir_ + "': its last file '" + last + "' was not written");
  // 1. Every byte on disk before any name in the directory changes.
  for (auto& f : files_) closeFile(*f);
  fsyncDir(partial_fd_, partial_);
  Manifest m;
  m.partial = partial_name_;
  m.pid = static_cast<long>(::getpid());
  m.last = last;
  m.ops.emplace_back("unlink", last);
  for (const auto& member : members_)
    if (std::find(names_.begin(), names_.end(), member) == names_.end())
      m.ops.emplace_back("unlink", member);
  for (const auto& n : names_)
    if (n != last) m.ops.emplace_back("rename", n);
  m.ops.emplace_back("rename", last);
  {
    const std::string text = manifestText(m);
    const std::string path = partial_ + "/.manifest";
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    const bool ok = fd >= 0 &&
                    ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) &&
                    ::fsync(fd) == 0;
    const std::string e = osError();
    if (fd >= 0) ::close(fd);
    if (!ok) throw FileWriteError("write to '" + path + "' failed: " + e);
  }
  hook("written");
  {
    DirLock lock(dir_fd_);
    // 2. The marker: from here the publication completes, now or in the next run's recovery.
    publishing_ = true;
    if (slot_ >= 0) g_slots[slot_].publishing.store(true);
    if (::renameat(partial_fd_, ".manifest", dir_fd_, kOutputSetCommittingMarker) != 0) {
      const std::string e = osError();
      publishing_ = false;
      if (slot_ >= 0) g_slots[slot_].publishing.store(false);
      throw FileWriteError("cannot publish the outputs in '" + dir_ + "': " + e);
    }
    fsyncDir(dir_fd_, dir_);
    hook("marker");
    // 3. Unlink, rename.
    applyManifest(m, dir_, dir_fd_, partial_fd_, false);
    hook("published");
    // 4. Marker and partial directory gone.
    ::unlinkat(dir_fd_, kOutputSetCommittingMarker, 0);
    ::unlinkat(dir_fd_, partial_name_.c_str(), AT_REMOVEDIR);
    fsyncDir(dir_fd_, dir_);
  }
  committed_ = true;
  releaseSlot(slot_);
  slot_ = -1;
  closeFds();
  hook("cleaned");
}

void OutputSet::closeFds() noexcept {
  if (partial_fd_ >= 0) ::close(partial_fd_);
  if (dir_fd_ >= 0) ::close(dir_fd_);
  partial_fd_ = dir_fd_ = -1;
}

std::string outputSetProblem(const std::string& directory) {
  const fs::path marker = fs::path(directory) / kOutputSetCommittingMarker;
  std::error_code ec;
  if (!fs::exists(marker, ec)) return "";
  std::ifstream in(marker);
  std::stringstream text;
  text << in.rdbuf();
  Manifest m;
  const std::string who =
      parseManifest(text.str(), m) ? "a run (pid " + std::to_string(m.pid) + ")" : "a run";
  return "the output set in '" + directory + "' is incomplete: " + who +
         " was stopped while publishing it (" + kOutputSetCommittingMarker +
         "); the next `superodom run` into this directory completes it";
}

void discardUnpublishedOutputSets() noexcept {
  const pid_t self = ::getpid();
  for (auto& s : g_slots) {
    if (!s.active.load(std::memory_order_acquire) || s.publishing.load() || s.owner != self)
      continue;
    removeDirectoryEntriesNoAlloc(s.dir_fd);
    ::unlinkat(s.parent_fd, s.name, AT_REMOVEDIR);
  }
}

void setOutputSetCommitHookForTesting(void (*h)(const char* step)) { g_commit_hook = h; }

}  // namespace superodom
