// Reading a configuration file (deployment, sweep spec, params) whole, but only when it is one:
// a regular file of bounded size. A FIFO would block the reader until some writer appears, a
// device such as /dev/zero never ends, and a file of hundreds of megabytes is no configuration
// (and would be held in memory twice while parsed); each is refused with one clear line instead.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>

namespace superodom {

// "<path>: <problem>", e.g. "d.json: is a FIFO, expected a regular file".
class TextFileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Largest configuration file read [bytes]: the bundled deployments are under 4 KiB.
constexpr size_t kMaxConfigFileBytes = 16u << 20;  // 16 MiB

// The contents of `path`. `what` names the file's role in messages ("deployment file").
// Throws TextFileError: not found, a directory, not a regular file (FIFO, socket, device),
// larger than `max_bytes` (checked before reading and while reading, in case it grows),
// unreadable. Never blocks on a FIFO: it is opened non-blocking and refused.
std::string readConfigFile(const std::string& path, const std::string& what,
                           size_t max_bytes = kMaxConfigFileBytes);

}  // namespace superodom
