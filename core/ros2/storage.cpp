#include "core/ros2/storage.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace superodom::ros2 {
namespace {

class FileSource : public ByteSource {
 public:
  FileSource(const std::string& path, int fd, uint64_t size)
      : ByteSource(path), fd_(fd), size_(size) {}
  ~FileSource() override { ::close(fd_); }
  uint64_t size() const override { return size_; }
  void read(uint64_t offset, size_t n, uint8_t* out) const override {
    if (offset > size_ || n > size_ - offset) {
      throw BagFormatError(name() + ": read of " + std::to_string(n) + " bytes at byte " +
                           std::to_string(offset) + " runs past the end of the file (" +
                           std::to_string(size_) + " bytes)");
    }
    size_t done = 0;
    while (done < n) {
      const ssize_t r = ::pread(fd_, out + done, n - done, static_cast<off_t>(offset + done));
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) {
        throw BagFormatError(name() + ": read error at byte " + std::to_string(offset + done) +
                             ": " + (r < 0 ? std::strerror(errno) : "unexpected end of file"));
      }
      done += static_cast<size_t>(r);
    }
  }

 private:
  int fd_;
  uint64_t size_;
};

class MemorySource : public ByteSource {
 public:
  MemorySource(std::vector<uint8_t> bytes, std::string name)
      : ByteSource(std::move(name)), bytes_(std::move(bytes)) {}
  uint64_t size() const override { return bytes_.size(); }
  void read(uint64_t offset, size_t n, uint8_t* out) const override {
    if (offset > bytes_.size() || n > bytes_.size() - offset) {
      throw BagFormatError(name() + ": read of " + std::to_string(n) + " bytes at byte " +
                           std::to_string(offset) + " runs past the end of the data (" +
                           std::to_string(bytes_.size()) + " bytes)");
    }
    if (n > 0) std::memcpy(out, bytes_.data() + offset, n);
  }
  const uint8_t* memory() const override { return bytes_.data(); }

 private:
  std::vector<uint8_t> bytes_;
};

}  // namespace

ByteSource::~ByteSource() = default;
StorageReader::~StorageReader() = default;
StorageWriter::~StorageWriter() = default;

std::unique_ptr<ByteSource> openFileSource(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw BagFormatError(path + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    const std::string why = S_ISDIR(st.st_mode) ? "is a directory" : std::strerror(errno);
    ::close(fd);
    throw BagFormatError(path + ": cannot read: " + why);
  }
  return std::make_unique<FileSource>(path, fd, static_cast<uint64_t>(st.st_size));
}

std::unique_ptr<ByteSource> memorySource(std::vector<uint8_t> bytes, std::string name) {
  return std::make_unique<MemorySource>(std::move(bytes), std::move(name));
}

}  // namespace superodom::ros2
