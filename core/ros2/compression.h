// Chunk and message compression of ROS 2 bags (zstd, the LZ4 frame format) and the CRC-32
// (ISO-HDLC, as zlib computes it) that MCAP stores for chunks, the data section and the summary.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom::ros2 {

enum class Compression { kNone, kZstd, kLz4 };

// "" | "none" -> kNone, "zstd", "lz4"; false for anything else.
bool parseCompression(const std::string& name, Compression& out);
const char* compressionName(Compression c);  // "" for kNone (as MCAP writes it), "zstd", "lz4"

class CompressionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Reusable decompression state (one per reader: zstd and LZ4 contexts are kept between calls).
class Decompressor {
 public:
  Decompressor();
  ~Decompressor();
  Decompressor(const Decompressor&) = delete;
  Decompressor& operator=(const Decompressor&) = delete;
  // Decompresses exactly `out_size` bytes into `out`; throws CompressionError when the input is
  // corrupt, or decompresses to more or fewer bytes.
  void decompress(Compression c, const uint8_t* in, size_t in_size, uint8_t* out, size_t out_size);
  // A whole zstd stream of unknown decompressed size (rosbag2's per-message and per-file
  // compression); at most `max_size` bytes.
  std::vector<uint8_t> decompressZstd(const uint8_t* in, size_t in_size, size_t max_size);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// level: zstd 1..19 (ignored for LZ4 and none).
std::vector<uint8_t> compress(Compression c, const uint8_t* in, size_t in_size, int level = 1);

uint32_t crc32Update(uint32_t crc, const uint8_t* data, size_t n);
// The CRC of A followed by B from crc(A), crc(B) and B's length.
uint32_t crc32Combine(uint32_t crc_a, uint32_t crc_b, uint64_t length_b);
inline uint32_t crc32(const uint8_t* data, size_t n) { return crc32Update(0, data, n); }

}  // namespace superodom::ros2
