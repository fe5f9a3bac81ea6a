#include "core/config/text_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace superodom {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& problem) {
  throw TextFileError(path + ": " + problem);
}

const char* kindOf(mode_t m) {
  if (S_ISFIFO(m)) return "a FIFO (named pipe)";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISSOCK(m)) return "a socket";
  return "not a regular file";
}

std::string mib(size_t bytes) { return std::to_string(bytes >> 20) + " MiB"; }

// Closes the descriptor on every path out.
struct Fd {
  int fd;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

}  // namespace

std::string readConfigFile(const std::string& path, const std::string& what, size_t max_bytes) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT || errno == ENOTDIR) fail(path, what + " not found");
    fail(path, std::string("cannot access ") + what + ": " + std::strerror(errno));
  }
  if (S_ISDIR(st.st_mode)) fail(path, "is a directory, expected a " + what + " (.json)");
  if (!S_ISREG(st.st_mode))
    fail(path,
         std::string("is ") + kindOf(st.st_mode) + ", expected a " + what + " (a regular file)");
  if (static_cast<unsigned long long>(st.st_size) > max_bytes)
    fail(path, "is " + std::to_string(st.st_size) + " bytes, larger than any " + what + " (limit " +
                   mib(max_bytes) + ")");
  // O_NONBLOCK: should the path have become a FIFO since the stat, open() does not wait for a
  // writer; fstat below then refuses it.
  Fd f{::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC)};
  if (f.fd < 0) fail(path, "cannot open " + what + " for reading: " + std::strerror(errno));
  if (::fstat(f.fd, &st) != 0 || !S_ISREG(st.st_mode))
    fail(path,
         std::string("is ") + kindOf(st.st_mode) + ", expected a " + what + " (a regular file)");
  std::string text;
  text.reserve(static_cast<size_t>(st.st_size));
  char buf[65536];
  while (true) {
    const ssize_t n = ::read(f.fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      fail(path, "read error: " + std::string(std::strerror(errno)));
    }
    if (n == 0) break;
    if (text.size() + static_cast<size_t>(n) > max_bytes)
      fail(path, "grew beyond " + mib(max_bytes) + " while being read, larger than any " + what);
    text.append(buf, static_cast<size_t>(n));
  }
  return text;
}

}  // namespace superodom
