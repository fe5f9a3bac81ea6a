#include <zstd.h>

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <future>

#include "core/ros2/mcap.h"
#include "core/ros2/mcap_records.h"

namespace superodom::ros2 {
namespace {

using namespace mcap_detail;

// A chunk may not claim more than this uncompressed (the writers use 0.75 to 4 MiB); a corrupt
// size field must not turn into a huge allocation.
constexpr uint64_t kMaxChunkBytes = 1ull << 30;

std::string hex32(uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof(b), "0x%08" PRIx32, v);
  return b;
}
std::string hexOp(uint8_t op) {
  char b[8];
  std::snprintf(b, sizeof(b), "0x%02x", op);
  return b;
}

// Bounds-checked little-endian fields of one record.
class Fields {
 public:
  Fields(const uint8_t* p, size_t n, const std::string& file, std::string where, uint64_t base)
      : p_(p), n_(n), file_(file), where_(std::move(where)), base_(base) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw BagFormatError(file_ + ": corrupt MCAP " + where_ + std::to_string(base_ + pos_) + ": " +
                         what);
  }
  size_t pos() const { return pos_; }
  // Where the record holding these fields starts (its opcode), as fail() words offsets.
  std::string recordStart() const { return where_ + std::to_string(base_ - 9); }
  size_t left() const { return n_ - pos_; }
  const uint8_t* here() const { return p_ + pos_; }
  void need(size_t k, const char* what) const {
    if (k > n_ - pos_) {
      fail(std::string(what) + " needs " + std::to_string(k) + " bytes, the record has " +
           std::to_string(n_ - pos_) + " left");
    }
  }
  template <typename T>
  T get(const char* what) {
    need(sizeof(T), what);
    T v;
    std::memcpy(&v, p_ + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  uint8_t u8(const char* w) { return get<uint8_t>(w); }
  uint16_t u16(const char* w) { return get<uint16_t>(w); }
  uint32_t u32(const char* w) { return get<uint32_t>(w); }
  uint64_t u64(const char* w) { return get<uint64_t>(w); }
  std::string str(const char* what) {
    const uint32_t n = u32(what);
    need(n, what);
    std::string s(reinterpret_cast<const char*>(p_ + pos_), n);
    pos_ += n;
    return s;
  }
  std::map<std::string, std::string> stringMap(const char* what) {
    const uint32_t bytes = u32(what);
    need(bytes, what);
    Fields m(p_ + pos_, bytes, file_, where_, base_ + pos_);
    std::map<std::string, std::string> out;
    while (m.left() > 0) {
      std::string k = m.str(what);
      out[k] = m.str(what);
    }
    pos_ += bytes;
    return out;
  }
  std::map<uint16_t, uint64_t> u16u64Map(const char* what) {
    const uint32_t bytes = u32(what);
    need(bytes, what);
    if (bytes % 10 != 0)
      fail(std::string(what) + ": map of " + std::to_string(bytes) +
           " bytes is not a whole number of (uint16, uint64) entries");
    std::map<uint16_t, uint64_t> out;
    for (uint32_t k = 0; k < bytes / 10; ++k) {
      uint16_t key;
      uint64_t value;
      std::memcpy(&key, p_ + pos_ + 10 * k, 2);
      std::memcpy(&value, p_ + pos_ + 10 * k + 2, 8);
      out[key] = value;
    }
    pos_ += bytes;
    return out;
  }

 private:
  const uint8_t* p_;
  size_t n_;
  const std::string& file_;
  std::string where_;
  uint64_t base_;
  size_t pos_ = 0;
};

struct ChunkIndex {
  uint64_t start = 0, end = 0, offset = 0, length = 0;
  std::map<uint16_t, uint64_t> mi_offsets;
  uint64_t mi_length = 0;
  std::string compression;
  uint64_t compressed_size = 0, uncompressed_size = 0;
};

// A chunk record as read and its uncompressed records.
struct Buffers {
  std::vector<uint8_t> raw, records;
};

struct ChannelStats {
  uint64_t count = 0;
  uint64_t first = UINT64_MAX, last = 0;
  void add(uint64_t t) {
    ++count;
    first = std::min(first, t);
    last = std::max(last, t);
  }
};

}  // namespace

struct McapReader::Impl {
  std::unique_ptr<ByteSource> src;
  std::string name;
  uint64_t size = 0;
  std::string profile, library;
  std::map<uint16_t, McapSchema> schemas;
  std::map<uint16_t, McapChannel> channels;
  std::optional<McapStatistics> stats;
  std::vector<ChunkIndex> chunk_indexes;
  bool indexed = false;
  uint64_t data_start = 0;    // first byte after the Header record
  uint64_t data_end_off = 0;  // offset of the Data End record (0: unknown)
  uint32_t data_crc = 0;      // as stored (0: none)
  uint64_t footer_off = 0;
  size_t chunk_count = 0;

  std::vector<StorageTopic> topics;
  std::vector<int> topic_of_channel = std::vector<int>(65536, -1);
  std::map<uint16_t, ChannelStats> channel_stats;

  // What iteration walks: chunks, or Message records outside chunks, in order.
  struct Item {
    bool chunk = true;
    uint64_t offset = 0, length = 0;  // the whole record, opcode and length included
    uint64_t start = 0, end = UINT64_MAX;
    const ChunkIndex* index = nullptr;
  };
  std::vector<Item> items;

  // Iteration.
  std::vector<char> want_channel = std::vector<char>(65536, 1);
  bool all_channels = true;
  uint64_t begin = 0, end = UINT64_MAX;
  size_t next_item = 0;
  struct Pending {
    uint64_t log_time;
    const uint8_t* data;
    size_t size;
    uint16_t channel;
    uint64_t position;
  };
  std::vector<Pending> pending;
  size_t next_pending = 0;
  std::vector<uint8_t> raw;  // a Message record outside chunks
  Buffers buffers;           // the chunk being iterated
  Decompressor dec;
  uint16_t last_channel = 0;
  // Data section CRC over an indexed iteration that reads every chunk in file order.
  bool crc_track = false;
  uint64_t crc_pos = 0;
  uint32_t crc_run = 0;

  [[noreturn]] void fail(uint64_t at, const std::string& what) const {
    throw BagFormatError(name + ": corrupt MCAP at byte " + std::to_string(at) + ": " + what);
  }

  const uint8_t* bytesAt(uint64_t off, uint64_t n, std::vector<uint8_t>& buf) const {
    if (off > size || n > size - off) {
      fail(off,
           std::to_string(n) + " bytes announced, the file ends at byte " + std::to_string(size));
    }
    if (const uint8_t* m = src->memory()) return m + off;
    buf.resize(static_cast<size_t>(n));
    src->read(off, static_cast<size_t>(n), buf.data());
    return buf.data();
  }

  // Opcode and content length of the record at `off`, which must end by `limit`.
  void recordHeader(uint64_t off, uint64_t limit, uint8_t& op, uint64_t& len) {
    std::vector<uint8_t> b;
    if (off > limit || limit - off < 9) {
      fail(off,
           "record header runs past the end of its section (byte " + std::to_string(limit) + ")");
    }
    const uint8_t* p = bytesAt(off, 9, b);
    op = p[0];
    std::memcpy(&len, p + 1, 8);
    if (len > limit - off - 9) {
      fail(off, "record " + hexOp(op) + " announces " + std::to_string(len) +
                    " bytes, its section ends after " + std::to_string(limit - off - 9));
    }
  }

  // ---------------------------------------------------------------- record contents
  void addSchema(Fields& f) {
    McapSchema s;
    s.id = f.u16("schema id");
    s.name = f.str("schema name");
    s.encoding = f.str("schema encoding");
    s.data = f.str("schema data");
    s.origin = "the Schema record " + f.recordStart();
    if (s.id == 0) return;  // invalid by the spec: ignored
    auto [it, fresh] = schemas.emplace(s.id, s);
    if (!fresh && (it->second.name != s.name || it->second.encoding != s.encoding ||
                   it->second.data != s.data)) {
      f.fail("schema " + std::to_string(s.id) + " is defined twice, differently ('" +
             it->second.name + "' and '" + s.name + "')");
    }
  }

  void addChannel(Fields& f) {
    McapChannel c;
    c.id = f.u16("channel id");
    c.schema_id = f.u16("channel schema id");
    c.topic = f.str("channel topic");
    c.message_encoding = f.str("channel message encoding");
    c.metadata = f.stringMap("channel metadata");
    auto [it, fresh] = channels.emplace(c.id, c);
    if (!fresh && (it->second.topic != c.topic || it->second.schema_id != c.schema_id ||
                   it->second.message_encoding != c.message_encoding)) {
      f.fail("channel " + std::to_string(c.id) + " is defined twice, differently ('" +
             it->second.topic + "' and '" + c.topic + "')");
    }
    if (fresh) registerTopic(it->second, f);
  }

  void registerTopic(const McapChannel& c, Fields& f) {
    std::string type, origin;
    if (c.schema_id != 0) {
      const auto s = schemas.find(c.schema_id);
      if (s == schemas.end()) {
        // The summary groups records by opcode in any order: resolved in finishTopics().
        if (!indexed_pass_) {
          f.fail("channel " + std::to_string(c.id) + " (" + c.topic + ") refers to schema " +
                 std::to_string(c.schema_id) + ", which is not defined before it");
        }
      } else {
        type = s->second.name;
        origin = s->second.origin;
      }
    }
    int idx = -1;
    for (size_t k = 0; k < topics.size(); ++k) {
      if (topics[k].name == c.topic) idx = static_cast<int>(k);
    }
    if (idx < 0) {
      StorageTopic t;
      t.name = c.topic;
      t.type = type;
      t.type_origin = origin;
      t.serialization_format = c.message_encoding;
      const auto q = c.metadata.find("offered_qos_profiles");
      if (q != c.metadata.end()) t.offered_qos_profiles = q->second;
      topics.push_back(t);
      idx = static_cast<int>(topics.size() - 1);
    } else if (!indexed_pass_ && (topics[idx].type != type ||
                                  topics[idx].serialization_format != c.message_encoding)) {
      f.fail("topic " + c.topic + " has channels of different types ('" + topics[idx].type +
             "' and '" + type + "')");
    }
    topic_of_channel[c.id] = idx;
  }
  bool indexed_pass_ = false;

  // After the summary: schema names for channels whose schema came later in it.
  void finishTopics() {
    for (const auto& [id, c] : channels) {
      const int idx = topic_of_channel[id];
      if (idx < 0 || c.schema_id == 0) continue;
      const auto s = schemas.find(c.schema_id);
      if (s == schemas.end()) {
        fail(summary_start_, "channel " + std::to_string(id) + " (" + c.topic +
                                 ") refers to schema " + std::to_string(c.schema_id) +
                                 ", which the summary does not define");
      }
      if (topics[idx].type.empty()) {
        topics[idx].type = s->second.name;
        topics[idx].type_origin = s->second.origin;
      } else if (topics[idx].type != s->second.name) {
        fail(summary_start_, "topic " + c.topic + " has channels of different types ('" +
                                 topics[idx].type + "' and '" + s->second.name + "')");
      }
    }
  }
  uint64_t summary_start_ = 0;

  void statsToTopics() {
    for (auto& t : topics) {
      t.messages = 0;
      t.first_log_time = t.last_log_time = kNoTime;
    }
    for (const auto& [id, st] : channel_stats) {
      const int idx = topic_of_channel[id];
      if (idx < 0 || st.count == 0) continue;
      StorageTopic& t = topics[idx];
      if (st.last > static_cast<uint64_t>(INT64_MAX)) {
        fail(0, "log time " + std::to_string(st.last) + " on " + t.name +
                    " does not fit in signed 64-bit nanoseconds");
      }
      const int64_t a = static_cast<int64_t>(st.first), b = static_cast<int64_t>(st.last);
      t.first_log_time = t.messages == 0 ? a : std::min(t.first_log_time, a);
      t.last_log_time = t.messages == 0 ? b : std::max(t.last_log_time, b);
      t.messages += st.count;
    }
  }

  // ---------------------------------------------------------------- chunks
  struct ChunkHeader {
    uint64_t start = 0, end = 0, usize = 0;
    uint32_t crc = 0;
    Compression compression = Compression::kNone;
    std::string compression_name;
  };

  // A chunk read from the file: its header, its uncompressed records (in `records` or straight
  // in the file's bytes) and the CRC of the whole record as stored (for the data section CRC).
  struct LoadedChunk {
    ChunkHeader h;
    const uint8_t* records = nullptr;
    uint32_t raw_crc = 0;
  };

  // Reads and checks the chunk record at `off` (sizes, compression, CRC). Touches only what
  // open() left unchanged and its arguments, so a worker thread may run it (prefetch).
  LoadedChunk readChunk(uint64_t off, uint64_t len, const ChunkIndex* ci, Buffers& buf,
                        Decompressor& d, bool raw_crc) const {
    LoadedChunk out;
    const uint8_t* p = bytesAt(off, len, buf.raw);
    if (raw_crc) out.raw_crc = crc32(p, static_cast<size_t>(len));
    if (p[0] != kChunk) fail(off, "expected a Chunk record, found opcode " + hexOp(p[0]));
    Fields f(p + 9, static_cast<size_t>(len - 9), name, "at byte ", off + 9);
    ChunkHeader& h = out.h;
    h.start = f.u64("chunk message_start_time");
    h.end = f.u64("chunk message_end_time");
    h.usize = f.u64("chunk uncompressed_size");
    h.crc = f.u32("chunk uncompressed_crc");
    h.compression_name = f.str("chunk compression");
    const uint64_t clen = f.u64("chunk records length");
    f.need(clen, "chunk records");
    const uint8_t* cdata = f.here();
    if (!parseCompression(h.compression_name, h.compression)) {
      fail(off,
           "chunk compression '" + h.compression_name + "' is not supported (zstd, lz4 or none)");
    }
    if (ci && (ci->uncompressed_size != h.usize || ci->compressed_size != clen ||
               ci->compression != h.compression_name)) {
      fail(off, "the chunk (" + std::to_string(clen) + " bytes " + h.compression_name + " -> " +
                    std::to_string(h.usize) + ") disagrees with its Chunk Index (" +
                    std::to_string(ci->compressed_size) + " bytes " + ci->compression + " -> " +
                    std::to_string(ci->uncompressed_size) + ")");
    }
    if (h.usize > kMaxChunkBytes) {
      fail(off, "chunk claims " + std::to_string(h.usize) + " uncompressed bytes (more than " +
                    std::to_string(kMaxChunkBytes) + ")");
    }
    if (h.compression == Compression::kNone) {
      if (clen != h.usize) {
        fail(off, "uncompressed chunk holds " + std::to_string(clen) + " bytes, announces " +
                      std::to_string(h.usize));
      }
      out.records = cdata;
    } else {
      if (h.compression == Compression::kZstd) {
        const unsigned long long fs = ZSTD_getFrameContentSize(cdata, static_cast<size_t>(clen));
        if (fs != ZSTD_CONTENTSIZE_UNKNOWN && fs != ZSTD_CONTENTSIZE_ERROR && fs != h.usize) {
          fail(off, "zstd frame holds " + std::to_string(fs) + " bytes, the chunk announces " +
                        std::to_string(h.usize));
        }
      }
      buf.records.resize(static_cast<size_t>(h.usize));
      try {
        d.decompress(h.compression, cdata, static_cast<size_t>(clen), buf.records.data(),
                     buf.records.size());
      } catch (const CompressionError& e) {
        fail(off, std::string("cannot decompress the ") + h.compression_name + " chunk (" +
                      std::to_string(clen) + " bytes): " + e.what());
      }
      out.records = buf.records.data();
    }
    if (h.crc != 0) {
      const uint32_t c = crc32(out.records, static_cast<size_t>(h.usize));
      if (c != h.crc) {
        fail(off, "chunk CRC mismatch: stored " + hex32(h.crc) + ", computed " + hex32(c) +
                      " over its " + std::to_string(h.usize) + " uncompressed bytes");
      }
    }
    return out;
  }

  // The same on the reader's own buffers; `track_crc` adds the record to the data CRC.
  ChunkHeader loadChunk(uint64_t off, uint64_t len, const ChunkIndex* ci,
                        const uint8_t*& records_out, bool track_crc) {
    const LoadedChunk c = readChunk(off, len, ci, buffers, dec, track_crc);
    if (track_crc) {
      crc_run = crc32Combine(crc_run, c.raw_crc, len);
    }
    records_out = c.records;
    return c.h;
  }

  // Walks the records inside a chunk: schemas and channels are registered, messages passed to
  // `on_message(channel, sequence, log_time, data, size)`.
  template <typename Fn>
  void chunkRecords(uint64_t chunk_off, const uint8_t* r, uint64_t n, Fn on_message) {
    const std::string where =
        "in the chunk at byte " + std::to_string(chunk_off) + ", at uncompressed offset ";
    uint64_t pos = 0;
    while (pos < n) {
      if (n - pos < 9) {
        throw BagFormatError(name + ": corrupt MCAP " + where + std::to_string(pos) +
                             ": record header cut off by the end of the chunk");
      }
      const uint8_t op = r[pos];
      uint64_t len;
      std::memcpy(&len, r + pos + 1, 8);
      if (len > n - pos - 9) {
        throw BagFormatError(name + ": corrupt MCAP " + where + std::to_string(pos) + ": record " +
                             hexOp(op) + " announces " + std::to_string(len) +
                             " bytes, the chunk ends after " + std::to_string(n - pos - 9));
      }
      Fields f(r + pos + 9, static_cast<size_t>(len), name, where, pos + 9);
      switch (op) {
        case kSchema:
          addSchema(f);
          break;
        case kChannel:
          addChannel(f);
          break;
        case kMessage: {
          const uint16_t ch = f.u16("message channel id");
          const uint32_t seq = f.u32("message sequence");
          const uint64_t lt = f.u64("message log_time");
          f.u64("message publish_time");
          if (!channels.count(ch)) {
            f.fail("message on channel " + std::to_string(ch) + ", which is not defined before it");
          }
          on_message(ch, seq, lt, f.here(), f.left());
          break;
        }
        case kHeader:
        case kFooter:
        case kChunk:
        case kDataEnd:
          f.fail("record " + hexOp(op) + " cannot be inside a chunk");
        default:
          break;  // other and private records: skipped
      }
      pos += 9 + len;
    }
  }

  // ---------------------------------------------------------------- open
  void open() {
    size = src->size();
    std::vector<uint8_t> b;
    if (size < 8) fail(0, "the file has " + std::to_string(size) + " bytes, not even the magic");
    const uint8_t* m = bytesAt(0, 8, b);
    if (std::memcmp(m, kMagic, 8) != 0) {
      if (std::memcmp(m, kMagic, 5) == 0) {
        fail(5, "unsupported MCAP major version '" + std::string(1, static_cast<char>(m[5])) +
                    "' (this reader knows version 0)");
      }
      fail(0, "not an MCAP file (bad magic)");
    }
    uint8_t op;
    uint64_t len;
    recordHeader(8, size, op, len);
    if (op != kHeader) fail(8, "the first record is " + hexOp(op) + ", not the Header");
    {
      const uint8_t* p = bytesAt(17, len, b);
      Fields f(p, static_cast<size_t>(len), name, "at byte ", 17);
      profile = f.str("header profile");
      library = f.str("header library");
    }
    data_start = 17 + len;
    // Footer: 9 + 20 bytes, then the magic.
    const uint64_t tail = 9 + 20 + 8;
    bool closed = size >= data_start + tail;
    if (closed) {
      const uint8_t* t = bytesAt(size - tail, tail, b);
      uint64_t flen;
      std::memcpy(&flen, t + 1, 8);
      closed = std::memcmp(t + 29, kMagic, 8) == 0 && t[0] == kFooter && flen == 20;
    }
    if (!closed) diagnoseTruncation();
    footer_off = size - tail;
    uint64_t summary_offset_start;
    uint32_t summary_crc;
    {
      const uint8_t* t = bytesAt(footer_off + 9, 20, b);
      std::memcpy(&summary_start_, t, 8);
      std::memcpy(&summary_offset_start, t + 8, 8);
      std::memcpy(&summary_crc, t + 16, 4);
    }
    if (summary_start_ != 0) readSummary(summary_offset_start, summary_crc);
    indexed = summary_start_ != 0 && !chunk_indexes.empty() &&
              (!stats || stats->chunk_count == chunk_indexes.size());
    if (indexed) {
      indexFromSummary();
    } else {
      scanLinear();
    }
    statsToTopics();
  }

  // The file does not end in Footer + magic: find the first record that runs past the end.
  [[noreturn]] void diagnoseTruncation() {
    uint64_t pos = data_start;
    std::vector<uint8_t> b;
    while (true) {
      if (pos == size) {
        fail(pos,
             "truncated MCAP: the file ends after a complete record without the Footer and "
             "the closing magic (the recording was not closed)");
      }
      if (size - pos < 9) {
        fail(pos, "truncated MCAP: the file ends " + std::to_string(size - pos) +
                      " bytes into a record header");
      }
      const uint8_t* p = bytesAt(pos, 9, b);
      uint64_t len;
      std::memcpy(&len, p + 1, 8);
      if (len > size - pos - 9) {
        fail(pos, "truncated MCAP: record " + hexOp(p[0]) + " announces " + std::to_string(len) +
                      " bytes, the file ends after " + std::to_string(size - pos - 9));
      }
      if (p[0] == kFooter) {
        fail(pos + 9 + len, "truncated MCAP: the closing magic after the Footer is missing");
      }
      pos += 9 + len;
    }
  }

  void readSummary(uint64_t summary_offset_start, uint32_t summary_crc) {
    if (summary_start_ < data_start || summary_start_ > footer_off) {
      fail(footer_off, "the Footer's summary_start " + std::to_string(summary_start_) +
                           " lies outside the file's records");
    }
    const uint64_t end = summary_offset_start != 0 ? summary_offset_start : footer_off;
    if (end < summary_start_ || end > footer_off) {
      fail(footer_off, "the Footer's summary_offset_start " + std::to_string(summary_offset_start) +
                           " lies outside the summary");
    }
    std::vector<uint8_t> b;
    // The CRC covers the summary and summary offset sections and the Footer up to its CRC.
    const uint64_t crc_len = footer_off + 9 + 16 - summary_start_;
    const uint8_t* s = bytesAt(summary_start_, crc_len, b);
    if (summary_crc != 0) {
      const uint32_t c = crc32(s, static_cast<size_t>(crc_len));
      if (c != summary_crc) {
        fail(summary_start_,
             "summary CRC mismatch: stored " + hex32(summary_crc) + ", computed " + hex32(c));
      }
    }
    indexed_pass_ = true;
    uint64_t pos = summary_start_;
    while (pos < end) {
      uint8_t op;
      uint64_t len;
      recordHeader(pos, end, op, len);
      Fields f(s + (pos - summary_start_) + 9, static_cast<size_t>(len), name, "at byte ", pos + 9);
      switch (op) {
        case kSchema:
          addSchema(f);
          break;
        case kChannel:
          addChannel(f);
          break;
        case kChunkIndex: {
          ChunkIndex ci;
          ci.start = f.u64("chunk index message_start_time");
          ci.end = f.u64("chunk index message_end_time");
          ci.offset = f.u64("chunk index chunk_start_offset");
          ci.length = f.u64("chunk index chunk_length");
          ci.mi_offsets = f.u16u64Map("chunk index message_index_offsets");
          ci.mi_length = f.u64("chunk index message_index_length");
          ci.compression = f.str("chunk index compression");
          ci.compressed_size = f.u64("chunk index compressed_size");
          ci.uncompressed_size = f.u64("chunk index uncompressed_size");
          if (ci.offset < data_start || ci.length < 9 || ci.offset > summary_start_ ||
              ci.length > summary_start_ - ci.offset) {
            f.fail("chunk index points at bytes " + std::to_string(ci.offset) + " + " +
                   std::to_string(ci.length) + ", outside the data section");
          }
          chunk_indexes.push_back(std::move(ci));
          break;
        }
        case kStatistics: {
          McapStatistics st;
          st.message_count = f.u64("statistics message_count");
          st.schema_count = f.u16("statistics schema_count");
          st.channel_count = f.u32("statistics channel_count");
          st.attachment_count = f.u32("statistics attachment_count");
          st.metadata_count = f.u32("statistics metadata_count");
          st.chunk_count = f.u32("statistics chunk_count");
          st.message_start_time = f.u64("statistics message_start_time");
          st.message_end_time = f.u64("statistics message_end_time");
          st.channel_message_counts = f.u16u64Map("statistics channel_message_counts");
          stats = st;
          break;
        }
        case kHeader:
        case kFooter:
        case kMessage:
        case kChunk:
        case kDataEnd:
          f.fail("record " + hexOp(op) + " cannot be in the summary section");
        default:
          break;  // attachment/metadata indexes, summary offsets, private records
      }
      pos += 9 + len;
    }
    indexed_pass_ = false;
    finishTopics();
    // The Data End record closes the data section just before the summary.
    if (summary_start_ >= data_start + 13) {
      const uint8_t* d = bytesAt(summary_start_ - 13, 13, b);
      uint64_t dlen;
      std::memcpy(&dlen, d + 1, 8);
      if (d[0] == kDataEnd && dlen == 4) {
        data_end_off = summary_start_ - 13;
        std::memcpy(&data_crc, d + 9, 4);
      }
    }
  }

  void indexFromSummary() {
    std::sort(chunk_indexes.begin(), chunk_indexes.end(),
              [](const ChunkIndex& a, const ChunkIndex& b) {
                return a.start != b.start ? a.start < b.start : a.offset < b.offset;
              });
    chunk_count = chunk_indexes.size();
    std::vector<uint8_t> b;
    bool need_scan = false;
    for (const ChunkIndex& ci : chunk_indexes) {
      items.push_back({true, ci.offset, ci.length, ci.start, ci.end, &ci});
      if (ci.mi_offsets.empty()) {
        need_scan = true;
        continue;
      }
      // The Message Index records follow the chunk, one per channel.
      uint64_t lo = UINT64_MAX;
      for (const auto& [ch, o] : ci.mi_offsets) lo = std::min(lo, o);
      const uint64_t limit = summary_start_;
      if (lo < ci.offset + ci.length || lo > limit || ci.mi_length > limit - lo) {
        fail(ci.offset, "the chunk's message index (" + std::to_string(ci.mi_length) +
                            " bytes at byte " + std::to_string(lo) +
                            ") lies outside the data section");
      }
      const uint8_t* block = bytesAt(lo, ci.mi_length, b);
      for (const auto& [ch, o] : ci.mi_offsets) {
        if (o < lo || o - lo > ci.mi_length || ci.mi_length - (o - lo) < 9) {
          fail(o, "message index of channel " + std::to_string(ch) + " lies outside the block");
        }
        const uint8_t* r = block + (o - lo);
        uint64_t len;
        std::memcpy(&len, r + 1, 8);
        if (r[0] != kMessageIndex || len > ci.mi_length - (o - lo) - 9) {
          fail(o, "expected the Message Index of channel " + std::to_string(ch) + ", found " +
                      hexOp(r[0]) + " of " + std::to_string(len) + " bytes");
        }
        Fields f(r + 9, static_cast<size_t>(len), name, "at byte ", o + 9);
        const uint16_t cid = f.u16("message index channel id");
        if (cid != ch) {
          f.fail("message index of channel " + std::to_string(cid) + " where the chunk index " +
                 "names channel " + std::to_string(ch));
        }
        if (!channels.count(cid)) {
          f.fail("message index of channel " + std::to_string(cid) +
                 ", which the summary does not define");
        }
        const uint32_t bytes = f.u32("message index records");
        f.need(bytes, "message index records");
        if (bytes % 16 != 0) f.fail("message index records are not (timestamp, offset) pairs");
        ChannelStats& st = channel_stats[cid];
        for (uint32_t k = 0; k < bytes / 16; ++k) {
          uint64_t t, uoff;
          std::memcpy(&t, f.here() + 16 * k, 8);
          std::memcpy(&uoff, f.here() + 16 * k + 8, 8);
          if (uoff >= ci.uncompressed_size) {
            f.fail("message index entry " + std::to_string(k) + " points at uncompressed offset " +
                   std::to_string(uoff) + ", past the chunk's " +
                   std::to_string(ci.uncompressed_size) + " bytes");
          }
          st.add(t);
        }
      }
    }
    if (need_scan) {
      // Chunks without message indexes: counted by reading them.
      channel_stats.clear();
      for (const ChunkIndex& ci : chunk_indexes) {
        const uint8_t* recs = nullptr;
        const ChunkHeader h = loadChunk(ci.offset, ci.length, &ci, recs, false);
        chunkRecords(ci.offset, recs, h.usize,
                     [&](uint16_t ch, uint32_t, uint64_t t, const uint8_t*, size_t) {
                       channel_stats[ch].add(t);
                     });
      }
    }
  }

  void scanLinear() {
    std::vector<uint8_t> b;
    uint64_t pos = data_start;
    const uint64_t limit = summary_start_ != 0 ? summary_start_ : footer_off;
    crc_run = crc32Update(0, bytesAt(0, data_start, b), static_cast<size_t>(data_start));
    bool ended = false;
    while (pos < limit) {
      uint8_t op;
      uint64_t len;
      recordHeader(pos, limit, op, len);
      if (op == kChunk) {
        const uint8_t* recs = nullptr;
        const ChunkHeader h = loadChunk(pos, 9 + len, nullptr, recs, true);
        chunkRecords(pos, recs, h.usize,
                     [&](uint16_t ch, uint32_t, uint64_t t, const uint8_t*, size_t) {
                       channel_stats[ch].add(t);
                     });
        items.push_back({true, pos, 9 + len, h.start, h.end, nullptr});
        ++chunk_count;
        pos += 9 + len;
        continue;
      }
      const uint8_t* p = bytesAt(pos, 9 + len, b);
      Fields f(p + 9, static_cast<size_t>(len), name, "at byte ", pos + 9);
      if (op == kDataEnd) {
        data_end_off = pos;
        data_crc = f.u32("data end crc");
        ended = true;
        break;
      }
      crc_run = crc32Update(crc_run, p, static_cast<size_t>(9 + len));
      switch (op) {
        case kSchema:
          addSchema(f);
          break;
        case kChannel:
          addChannel(f);
          break;
        case kMessage: {
          const uint16_t ch = f.u16("message channel id");
          f.u32("message sequence");
          const uint64_t lt = f.u64("message log_time");
          if (!channels.count(ch)) {
            f.fail("message on channel " + std::to_string(ch) + ", which is not defined before it");
          }
          channel_stats[ch].add(lt);
          items.push_back({false, pos, 9 + len, lt, lt, nullptr});
          break;
        }
        case kHeader:
          f.fail("a second Header record");
        case kFooter:
          f.fail("a Footer record before the end of the file");
        default:
          break;
      }
      pos += 9 + len;
    }
    if (ended && data_crc != 0 && crc_run != data_crc) {
      fail(data_end_off,
           "data section CRC mismatch: stored " + hex32(data_crc) + ", computed " + hex32(crc_run));
    }
  }

  // ---------------------------------------------------------------- iteration
  void crcUpTo(uint64_t to) {
    std::vector<uint8_t> b;
    while (crc_pos < to) {
      const uint64_t n = std::min<uint64_t>(to - crc_pos, 4u << 20);
      const uint8_t* p = bytesAt(crc_pos, n, b);
      crc_run = crc32Update(crc_run, p, static_cast<size_t>(n));
      crc_pos += n;
    }
  }

  bool eligible(const Item& it) const {
    if (it.end < begin || it.start > end) return false;
    if (it.index && !all_channels) {
      bool any = it.index->mi_offsets.empty();
      for (const auto& [ch, o] : it.index->mi_offsets) any |= want_channel[ch] != 0;
      return any;
    }
    return true;
  }

  // While the caller converts one chunk, a worker thread reads and decompresses the next one
  // (file sources only; its errors are reported when the iteration reaches that chunk).
  struct Prefetched {
    size_t item = 0;
    Buffers buf;
    LoadedChunk chunk;
    std::string error;
  };
  void startPrefetch(size_t from, bool raw_crc) {
    if (src->memory() != nullptr) return;
    size_t k = from;
    while (k < items.size() && !eligible(items[k])) ++k;
    if (k >= items.size() || !items[k].chunk) return;
    auto spare = std::make_unique<Prefetched>();
    if (recycled) spare = std::move(recycled);
    spare->item = k;
    spare->error.clear();
    const Item it = items[k];
    ahead = std::async(std::launch::async, [this, it, raw_crc, p = std::move(spare)]() mutable {
      try {
        p->chunk = readChunk(it.offset, it.length, it.index, p->buf, dec_ahead, raw_crc);
      } catch (const std::exception& e) {
        p->error = e.what();
      }
      return std::move(p);
    });
  }
  void cancelPrefetch() {
    if (ahead.valid()) recycled = ahead.get();
  }

  bool loadNextItem() {
    while (next_item < items.size()) {
      const size_t idx = next_item++;
      const Item& it = items[idx];
      if (!eligible(it)) {
        crc_track = false;
        continue;
      }
      pending.clear();
      next_pending = 0;
      const bool track = crc_track && it.offset >= crc_pos;
      if (crc_track && !track) crc_track = false;
      if (track) crcUpTo(it.offset);
      if (!it.chunk) {
        const uint8_t* p = bytesAt(it.offset, it.length, raw);
        if (track) {
          crc_run = crc32Update(crc_run, p, static_cast<size_t>(it.length));
          crc_pos = it.offset + it.length;
        }
        Fields f(p + 9, static_cast<size_t>(it.length - 9), name, "at byte ", it.offset + 9);
        const uint16_t ch = f.u16("message channel id");
        f.u32("message sequence");
        const uint64_t lt = f.u64("message log_time");
        f.u64("message publish_time");
        if (want_channel[ch] && lt >= begin && lt <= end) {
          pending.push_back({lt, f.here(), f.left(), ch, it.offset});
        }
      } else {
        std::unique_ptr<Prefetched> got;
        if (ahead.valid()) {
          got = ahead.get();
          if (got->item != idx) {
            recycled = std::move(got);
            got.reset();
          }
        }
        const uint8_t* recs = nullptr;
        ChunkHeader h;
        if (got) {
          if (!got->error.empty()) throw BagFormatError(got->error);
          // The worker's buffers become the current ones (moving keeps the pointers valid).
          std::swap(buffers, got->buf);
          h = got->chunk.h;
          recs = got->chunk.records;
          if (track) crc_run = crc32Combine(crc_run, got->chunk.raw_crc, it.length);
          recycled = std::move(got);
        } else {
          h = loadChunk(it.offset, it.length, it.index, recs, track);
        }
        if (track) crc_pos = it.offset + it.length;
        startPrefetch(next_item, crc_track);
        bool sorted = true;
        chunkRecords(it.offset, recs, h.usize,
                     [&](uint16_t ch, uint32_t, uint64_t t, const uint8_t* d, size_t n) {
                       if (!want_channel[ch] || t < begin || t > end) return;
                       if (!pending.empty() && t < pending.back().log_time) sorted = false;
                       pending.push_back({t, d, n, ch, it.offset});
                     });
        if (!sorted) {
          std::stable_sort(pending.begin(), pending.end(), [](const Pending& a, const Pending& b) {
            return a.log_time < b.log_time;
          });
        }
      }
      if (!pending.empty()) return true;
    }
    // Every chunk was read in file order: the data section CRC can be checked.
    if (crc_track && data_end_off != 0 && data_crc != 0) {
      crcUpTo(data_end_off);
      crc_track = false;
      if (crc_run != data_crc) {
        fail(data_end_off, "data section CRC mismatch: stored " + hex32(data_crc) + ", computed " +
                               hex32(crc_run));
      }
    }
    return false;
  }

  // Prefetch state, last: destroyed (the worker joined) before everything it reads.
  Decompressor dec_ahead;
  std::unique_ptr<Prefetched> recycled;  // buffers kept for the next prefetch
  std::future<std::unique_ptr<Prefetched>> ahead;
};

McapReader::McapReader(std::unique_ptr<ByteSource> source) : impl_(std::make_unique<Impl>()) {
  impl_->name = source->name();
  impl_->src = std::move(source);
  impl_->open();
  select({}, INT64_MIN, INT64_MAX);
}

McapReader::~McapReader() = default;

std::unique_ptr<McapReader> McapReader::open(const std::string& path) {
  return std::make_unique<McapReader>(openFileSource(path));
}

std::unique_ptr<McapReader> McapReader::fromBuffer(std::vector<uint8_t> bytes,
                                                   const std::string& name) {
  return std::make_unique<McapReader>(memorySource(std::move(bytes), name));
}

const std::string& McapReader::name() const { return impl_->name; }
const std::vector<StorageTopic>& McapReader::topics() const { return impl_->topics; }
const std::string& McapReader::profile() const { return impl_->profile; }
const std::string& McapReader::library() const { return impl_->library; }
bool McapReader::indexed() const { return impl_->indexed; }
size_t McapReader::chunkCount() const { return impl_->chunk_count; }
const std::map<uint16_t, McapSchema>& McapReader::schemas() const { return impl_->schemas; }
const std::map<uint16_t, McapChannel>& McapReader::channels() const { return impl_->channels; }
const std::optional<McapStatistics>& McapReader::statistics() const { return impl_->stats; }
uint16_t McapReader::lastChannel() const { return impl_->last_channel; }

void McapReader::select(const std::vector<size_t>& topics, int64_t begin, int64_t end) {
  Impl& m = *impl_;
  m.all_channels = topics.empty();
  std::fill(m.want_channel.begin(), m.want_channel.end(), m.all_channels ? 1 : 0);
  for (size_t t : topics) {
    for (const auto& [id, c] : m.channels) {
      if (m.topic_of_channel[id] == static_cast<int>(t)) m.want_channel[id] = 1;
    }
  }
  m.begin = begin <= 0 ? 0 : static_cast<uint64_t>(begin);
  m.end = end < 0 ? 0 : static_cast<uint64_t>(end);
  m.cancelPrefetch();
  m.next_item = 0;
  m.pending.clear();
  m.next_pending = 0;
  // The data CRC is followed when every item is read in file order.
  bool in_order = true;
  for (size_t k = 1; k < m.items.size(); ++k) in_order &= m.items[k - 1].offset < m.items[k].offset;
  m.crc_track = m.indexed && in_order && m.data_crc != 0;
  m.crc_pos = 0;
  m.crc_run = 0;
}

bool McapReader::next(StorageMessage& out) {
  Impl& m = *impl_;
  while (m.next_pending >= m.pending.size()) {
    if (!m.loadNextItem()) return false;
  }
  const Impl::Pending& p = m.pending[m.next_pending++];
  out.topic = static_cast<size_t>(m.topic_of_channel[p.channel]);
  if (p.log_time > static_cast<uint64_t>(INT64_MAX)) {
    m.fail(p.position, "log time " + std::to_string(p.log_time) + " beyond signed 64-bit ns");
  }
  out.log_time = static_cast<int64_t>(p.log_time);
  out.data = p.data;
  out.size = p.size;
  out.position = p.position;
  m.last_channel = p.channel;
  return true;
}

}  // namespace superodom::ros2
