// rosbag2's sqlite3 storage (.db3): the `topics` table (id, name, type, serialization_format,
// offered_qos_profiles, and type_description_hash from Iron on) and the `messages` table (id,
// topic_id, timestamp [ns], data), with the `schema` table naming the layout version.
//
// Reading opens the file read-only and immutable (no journal or lock files next to a bag on
// read-only storage), checks that it is an SQLite database with both tables and the columns
// used, and iterates `messages` in (timestamp, id) order. Every SQLite error names the file.
// Writing creates the layout of ROS 2 Humble (schema version 3) in one transaction.
#pragma once

#include "core/ros2/storage.h"

struct sqlite3;
struct sqlite3_stmt;

namespace superodom::ros2 {

class Db3Reader : public StorageReader {
 public:
  // Throws BagFormatError.
  explicit Db3Reader(const std::string& path);
  // The parse-a-buffer entry point (fuzzing): the database image in memory.
  static std::unique_ptr<Db3Reader> fromBuffer(const std::vector<uint8_t>& bytes,
                                               const std::string& name = "<buffer>");
  ~Db3Reader() override;

  const std::string& name() const override { return name_; }
  const std::vector<StorageTopic>& topics() const override { return topics_; }
  void select(const std::vector<size_t>& topics, int64_t begin, int64_t end) override;
  bool next(StorageMessage& out) override;
  int schemaVersion() const { return schema_version_; }  // 0: no `schema` table (Foxy)

 private:
  struct FromMemory {};
  Db3Reader(FromMemory, const std::vector<uint8_t>& bytes, const std::string& name);
  void load();
  [[noreturn]] void fail(const std::string& what) const;

  std::string name_;
  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
  std::vector<StorageTopic> topics_;
  std::vector<int64_t> topic_ids_;  // topics_[k] has id topic_ids_[k]
  std::vector<uint8_t> image_;      // fromBuffer: the bytes SQLite reads
  int schema_version_ = 0;
};

class Db3Writer : public StorageWriter {
 public:
  // Creates `path` (it must not exist). Throws BagWriteError.
  explicit Db3Writer(const std::string& path);
  ~Db3Writer() override;

  size_t addTopic(const StorageTopic& topic, const std::string& message_definition) override;
  void write(size_t topic, int64_t log_time, const uint8_t* data, size_t size) override;
  void close() override;
  uint64_t bytesWritten() const override { return bytes_; }

 private:
  [[noreturn]] void fail(const std::string& what) const;
  void exec(const char* sql);

  std::string path_;
  sqlite3* db_ = nullptr;
  sqlite3_stmt* insert_ = nullptr;
  size_t topics_ = 0;
  uint64_t bytes_ = 0;
};

}  // namespace superodom::ros2
