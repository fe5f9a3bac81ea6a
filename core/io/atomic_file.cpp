#include "core/io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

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

}  // namespace

std::string atomicTempPath(const std::string& path) {
  return path + ".tmp." + std::to_string(static_cast<long>(::getpid()));
}

void commitTempFile(const std::string& temp_path, const std::string& path) {
  try {
    fsyncPath(temp_path);
  } catch (...) {
    std::remove(temp_path.c_str());
    throw;
  }
  if (std::rename(temp_path.c_str(), path.c_str()) != 0) {
    const std::string err = osError();
    std::remove(temp_path.c_str());
    throw FileWriteError("cannot rename '" + temp_path + "' to '" + path + "': " + err);
  }
}

AtomicFileWriter::AtomicFileWriter(const std::string& path)
    : path_(path), temp_path_(atomicTempPath(path)) {
  if (path.empty()) throw FileWriteError("AtomicFileWriter: empty output path");
  file_ = std::fopen(temp_path_.c_str(), "wb");
  if (file_ == nullptr) {
    throw FileWriteError("cannot create '" + temp_path_ + "' (for '" + path_ + "'): " + osError());
  }
}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) abandon();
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
  committed_ = true;
}

void writeFileAtomically(const std::string& path, const std::string& content) {
  AtomicFileWriter w(path);
  w.write(content);
  w.commit();
}

}  // namespace superodom
