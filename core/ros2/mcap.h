// MCAP (format version 0, as rosbag2's mcap storage writes it) read and written from the public
// specification (foxglove/mcap, website/docs/spec).
//
// Reading. The file must start and end with the magic and end in a Footer; a file without them
// is refused as truncated, with the byte offset of the first record that runs past the end (a
// recording that was not closed). With a summary section whose Chunk Index records cover the
// file ("indexed"), the topics, message counts and time spans come from the summary and the
// Message Index records after each chunk, and chunks are read when iterated: a corrupt chunk is
// reported when it is reached, after every message of the chunks before it. Without a summary
// (or with Message records outside chunks) the file is scanned once linearly at open. Chunks may
// be uncompressed, zstd or LZ4 (frame format). Every CRC the file carries (non-zero) is checked:
// a chunk's uncompressed records when the chunk is read, the summary at open, the data section
// at open for a linear scan and, for an indexed file, at the end of an iteration that read every
// chunk. Messages come chunk by chunk, each chunk's in log-time order (equal times: file order).
// Every length is checked before it is used, so any byte string ends in a BagFormatError.
//
// Writing. Chunked (Schema and Channel records in the chunk that first needs them), a Message
// Index per channel after each chunk, then Data End (data CRC), a summary (schemas, channels,
// statistics, chunk indexes, grouped by opcode), Summary Offsets and the Footer (summary CRC).
// Profile "ros2", schema encoding "ros2msg", message encoding "cdr".
#pragma once

#include <map>
#include <optional>
#include <set>

#include "core/ros2/compression.h"
#include "core/ros2/storage.h"

namespace superodom::ros2 {

struct McapSchema {
  uint16_t id = 0;
  std::string name, encoding, data;
  std::string origin;  // "the Schema record at byte N" (inside a chunk: its offset in the chunk)
};

struct McapChannel {
  uint16_t id = 0, schema_id = 0;
  std::string topic, message_encoding;
  std::map<std::string, std::string> metadata;
};

struct McapStatistics {
  uint64_t message_count = 0;
  uint16_t schema_count = 0;
  uint32_t channel_count = 0, attachment_count = 0, metadata_count = 0, chunk_count = 0;
  uint64_t message_start_time = 0, message_end_time = 0;
  std::map<uint16_t, uint64_t> channel_message_counts;
};

class McapReader : public StorageReader {
 public:
  // Opens and checks the structure (see above). Throws BagFormatError.
  explicit McapReader(std::unique_ptr<ByteSource> source);
  static std::unique_ptr<McapReader> open(const std::string& path);
  // The parse-a-buffer entry point (fuzzing): the same checks on bytes in memory.
  static std::unique_ptr<McapReader> fromBuffer(std::vector<uint8_t> bytes,
                                                const std::string& name = "<buffer>");
  ~McapReader() override;

  const std::string& name() const override;
  const std::vector<StorageTopic>& topics() const override;
  void select(const std::vector<size_t>& topics, int64_t begin, int64_t end) override;
  bool next(StorageMessage& out) override;

  const std::string& profile() const;
  const std::string& library() const;
  bool indexed() const;       // read through the summary's chunk indexes
  size_t chunkCount() const;  // chunks in the file
  const std::map<uint16_t, McapSchema>& schemas() const;
  const std::map<uint16_t, McapChannel>& channels() const;
  const std::optional<McapStatistics>& statistics() const;
  // Channel of the message last returned by next().
  uint16_t lastChannel() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct McapWriterOptions {
  // Chunks uncompressed by default, as rosbag2's MCAP storage writes them.
  Compression compression = Compression::kNone;
  int zstd_level = 1;
  size_t chunk_size = 4u << 20;  // uncompressed bytes per chunk before it is closed
  std::string library = "superodom";
  // The optional parts (for tests of readers; a bag writer keeps all three): chunks (else
  // Schema, Channel and Message records go straight into the data section), the Message Index
  // records after each chunk, the summary and summary offset sections.
  bool chunked = true, message_index = true, summary = true;
};

class McapWriter : public StorageWriter {
 public:
  // Creates `path` (truncating it). Throws BagWriteError.
  McapWriter(const std::string& path, const McapWriterOptions& options = {});
  ~McapWriter() override;  // without close(): the file is left incomplete (callers remove it)

  size_t addTopic(const StorageTopic& topic, const std::string& message_definition) override;
  void write(size_t topic, int64_t log_time, const uint8_t* data, size_t size) override;
  void close() override;
  uint64_t bytesWritten() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace superodom::ros2
