// A ROS 2 bag as rosbag2 lays it out: a directory with metadata.yaml naming one or more split
// files (relative_file_paths), each an MCAP (.mcap) or sqlite3 (.db3) file, or one such file
// alone. The storage of each split is recognised by its content (the MCAP magic, the SQLite
// header), not by its name. metadata.yaml's legacy compression is handled: compression_mode
// FILE (each split a zstd file, read into memory) and MESSAGE (each message a zstd frame).
//
// Topics are merged over the splits by name (one type per topic, or an error); messages come
// split after split, each split's in log-time order. A split named in metadata.yaml that is
// missing, a topic whose type differs between metadata.yaml and its split, or a storage that is
// not the one metadata.yaml names is an error naming metadata.yaml and the split.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/ros2/storage.h"

namespace superodom::ros2 {

// True for a directory holding metadata.yaml or a file starting with the MCAP magic or the
// SQLite header (no error: false when it is neither, or cannot be read).
bool isRos2Bag(const std::string& path);

// "" when `t`'s type is a well-formed ROS 2 message type name (ros2_messages.h checkTypeName),
// else "type <what is wrong>; read from <where it is stored>", for "<bag>: topic <name>: " + that.
std::string checkTopicType(const StorageTopic& t);

class Rosbag2Reader {
 public:
  // Throws BagFormatError (what() names the file and the problem).
  explicit Rosbag2Reader(const std::string& path);
  ~Rosbag2Reader();
  Rosbag2Reader(const Rosbag2Reader&) = delete;
  Rosbag2Reader& operator=(const Rosbag2Reader&) = delete;

  const std::string& path() const;
  bool hasMetadata() const;                       // a directory with metadata.yaml
  const std::vector<std::string>& files() const;  // the splits, in order
  const std::vector<StorageTopic>& topics() const;
  int topicIndex(const std::string& name) const;  // -1 when absent
  // Disagreements between metadata.yaml and the splits that do not stop reading (message counts).
  const std::vector<std::string>& notes() const;

  // Restricts next() to these topics (indices into topics(); empty: all) and log times
  // [begin, end] [ns], and starts over from the first split.
  void select(const std::vector<size_t>& topics, int64_t begin, int64_t end);
  // Next message; data valid until the next call. Throws BagFormatError for corrupt data; the
  // messages before it have been returned.
  bool next(StorageMessage& out);
  // "<split file>, byte N" (MCAP: of the record or chunk) or "<split file>, row N" (sqlite3) of
  // the message last returned.
  std::string lastPosition() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace superodom::ros2
