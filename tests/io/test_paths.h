// Shared helpers for the io tests: data folder and a per-test scratch directory.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace superodom::test {

inline std::string dataDir() { return std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data"; }

// A fresh, empty directory under the build tree, unique per process and name.
inline std::filesystem::path scratchDir(const std::string& name) {
  namespace fs = std::filesystem;
  const fs::path d = fs::path(SUPERODOM_BINARY_DIR) / "test_scratch" /
                     (name + "_" + std::to_string(static_cast<long>(::getpid())));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

}  // namespace superodom::test
