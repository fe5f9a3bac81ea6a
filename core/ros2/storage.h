// The storage layer of ROS 2 bags: one split file (MCAP or sqlite3), read as topics and
// time-ordered serialized messages, or written from them. mcap.h and db3.h implement it;
// rosbag2_reader.h puts the splits of a bag together.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom::ros2 {

// A file that is not what it claims to be; what() is "<file>: <problem>", with "at byte N"
// where an offset applies.
class BagFormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Random access to the bytes of one file, or of a buffer (fuzzing, decompressed splits).
class ByteSource {
 public:
  virtual ~ByteSource();
  virtual uint64_t size() const = 0;
  // Exactly n bytes at `offset`; throws BagFormatError past the end or on a read error. Safe to
  // call from several threads at once.
  virtual void read(uint64_t offset, size_t n, uint8_t* out) const = 0;
  // The bytes themselves when they are in memory (then read() is a copy), else nullptr.
  virtual const uint8_t* memory() const { return nullptr; }
  const std::string& name() const { return name_; }

 protected:
  explicit ByteSource(std::string name) : name_(std::move(name)) {}

 private:
  std::string name_;
};

// Throws BagFormatError naming the path when it cannot be opened.
std::unique_ptr<ByteSource> openFileSource(const std::string& path);
std::unique_ptr<ByteSource> memorySource(std::vector<uint8_t> bytes, std::string name);

constexpr int64_t kNoTime = std::numeric_limits<int64_t>::min();

struct StorageTopic {
  std::string name;                  // "/imu/data"
  std::string type;                  // "sensor_msgs/msg/Imu" (MCAP: the schema name)
  std::string serialization_format;  // "cdr"
  std::string offered_qos_profiles;  // YAML text as rosbag2 stores it, may be empty
  // Where `type` is stored, for messages: "the Schema record at byte N" (MCAP), "the 'topics' row
  // with id N" (sqlite3); a bag directory adds "of <split>".
  std::string type_origin;
  uint64_t messages = 0;
  int64_t first_log_time = kNoTime, last_log_time = kNoTime;  // [ns]
};

struct StorageMessage {
  size_t topic = 0;      // index into topics()
  int64_t log_time = 0;  // receive time [ns]
  const uint8_t* data = nullptr;
  size_t size = 0;
  uint64_t position = 0;  // byte offset of the record (MCAP: of its chunk) / row id (sqlite3)
};

class StorageReader {
 public:
  virtual ~StorageReader();
  virtual const std::string& name() const = 0;  // the file, for messages
  virtual const std::vector<StorageTopic>& topics() const = 0;
  // Restricts next() to these topic indices (empty: every topic) and to log times in
  // [begin, end] [ns], and starts over.
  virtual void select(const std::vector<size_t>& topics, int64_t begin, int64_t end) = 0;
  // The next selected message in log-time order (equal times: file order). The data stays valid
  // until the next call. Throws BagFormatError for corrupt data met on the way; the messages
  // before it have been returned.
  virtual bool next(StorageMessage& out) = 0;
};

class StorageWriter {
 public:
  virtual ~StorageWriter();
  // Returns the topic's index for write(). `message_definition` is the ros2msg text.
  virtual size_t addTopic(const StorageTopic& topic, const std::string& message_definition) = 0;
  virtual void write(size_t topic, int64_t log_time, const uint8_t* data, size_t size) = 0;
  // Completes the file. Throws BagWriteError (core/io/rosbag_writer.h).
  virtual void close() = 0;
  virtual uint64_t bytesWritten() const = 0;
};

}  // namespace superodom::ros2
