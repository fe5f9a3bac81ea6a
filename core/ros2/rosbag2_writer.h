// Writes ROS 2 bags: one .mcap or .db3 file, or a rosbag2 bag directory (metadata.yaml, version
// 5 as ROS 2 Humble writes it, and the splits <dir name>_<k>.<ext>). Messages are the ROS 1
// message structs serialized as ROS 2 CDR (ros2_messages.h); each topic is registered with its
// ROS 2 type name on its first message. Output goes to temporary names first and appears under
// the final path only in close() (a directory is renamed into place whole), so an interrupted
// writer leaves no half-written bag; destroying a writer without close() removes them.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/ros2/compression.h"
#include "core/ros2/ros2_messages.h"

namespace superodom::ros2 {

struct Rosbag2WriteOptions {
  std::string storage = "mcap";                  // "mcap" | "sqlite3"
  Compression compression = Compression::kNone;  // of the MCAP chunks (rosbag2's default)
  size_t chunk_size = 4u << 20;                  // MCAP uncompressed chunk size [bytes]
  bool directory = false;                        // the rosbag2 directory layout with metadata.yaml
  double split_duration_s = 0.0;                 // directory: a new split after this much log time
};

class Rosbag2Writer {
 public:
  // Throws BagWriteError (core/io/rosbag_writer.h) naming the path.
  Rosbag2Writer(const std::string& path, const Rosbag2WriteOptions& options);
  ~Rosbag2Writer();
  Rosbag2Writer(const Rosbag2Writer&) = delete;
  Rosbag2Writer& operator=(const Rosbag2Writer&) = delete;

  // log_time: the receive time [ns] (> 0), non-decreasing for a bag that rosbag2 plays in order.
  template <typename Msg>
  void write(const std::string& topic, int64_t log_time, const Msg& msg) {
    writeSerialized(topic, kindOf(msg), log_time, encode(msg));
  }
  void writeSerialized(const std::string& topic, MsgKind kind, int64_t log_time,
                       const std::vector<uint8_t>& cdr);
  // Completes every file and moves the bag onto its path. Throws BagWriteError.
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace superodom::ros2
