#include <cerrno>
#include <cstdio>
#include <cstring>
#include <map>

#include "core/io/rosbag_writer.h"
#include "core/ros2/mcap.h"
#include "core/ros2/mcap_records.h"

namespace superodom::ros2 {
namespace {

using namespace mcap_detail;

// Little-endian record content.
struct Bytes {
  std::vector<uint8_t> b;
  void u8(uint8_t v) { b.push_back(v); }
  template <typename T>
  void put(T v) {
    const size_t at = b.size();
    b.resize(at + sizeof(T));
    std::memcpy(b.data() + at, &v, sizeof(T));
  }
  void u16(uint16_t v) { put(v); }
  void u32(uint32_t v) { put(v); }
  void u64(uint64_t v) { put(v); }
  void str(const std::string& s) {
    u32(static_cast<uint32_t>(s.size()));
    b.insert(b.end(), s.begin(), s.end());
  }
  void raw(const uint8_t* p, size_t n) { b.insert(b.end(), p, p + n); }
  void stringMap(const std::map<std::string, std::string>& m) {
    Bytes inner;
    for (const auto& [k, v] : m) {
      inner.str(k);
      inner.str(v);
    }
    u32(static_cast<uint32_t>(inner.b.size()));
    raw(inner.b.data(), inner.b.size());
  }
  void u16u64Map(const std::map<uint16_t, uint64_t>& m) {
    u32(static_cast<uint32_t>(10 * m.size()));
    for (const auto& [k, v] : m) {
      u16(k);
      u64(v);
    }
  }
};

// Opcode + length + content, appended to `out`.
void record(std::vector<uint8_t>& out, uint8_t op, const std::vector<uint8_t>& content) {
  out.push_back(op);
  const uint64_t len = content.size();
  const size_t at = out.size();
  out.resize(at + 8);
  std::memcpy(out.data() + at, &len, 8);
  out.insert(out.end(), content.begin(), content.end());
}

struct Schema {
  uint16_t id;
  std::string name, data;
};
struct Channel {
  uint16_t id, schema_id;
  std::string topic;
  std::map<std::string, std::string> metadata;
  uint32_t sequence = 0;
  uint64_t count = 0;
};
struct ChunkIndexEntry {
  uint64_t start, end, offset, length;
  std::map<uint16_t, uint64_t> mi_offsets;
  uint64_t mi_length;
  uint64_t compressed_size, uncompressed_size;
};

}  // namespace

struct McapWriter::Impl {
  std::string path;
  McapWriterOptions opt;
  std::FILE* f = nullptr;
  uint64_t offset = 0;
  uint32_t data_crc = 0;  // of every byte written before the Data End record
  bool closed = false;

  std::vector<Schema> schemas;
  std::map<std::string, uint16_t> schema_by_type;
  std::vector<Channel> channels;
  std::vector<bool> channel_written_in_chunk;

  // The open chunk.
  std::vector<uint8_t> chunk;
  uint64_t chunk_start = 0, chunk_end = 0;
  std::map<uint16_t, std::vector<std::pair<uint64_t, uint64_t>>> chunk_index;  // log_time, offset
  std::vector<bool> schema_in_chunk, channel_in_chunk;
  std::vector<ChunkIndexEntry> chunk_indexes;
  uint64_t message_count = 0, first_time = UINT64_MAX, last_time = 0;

  void finish() {
    if (std::fflush(f) != 0) ioFail("write failed");
    const int rc = std::fclose(f);
    f = nullptr;
    if (rc != 0) ioFail("close failed");
    closed = true;
  }

  [[noreturn]] void ioFail(const std::string& what) const {
    throw BagWriteError(path + ": " + what + ": " + std::strerror(errno));
  }

  void emit(const uint8_t* p, size_t n, bool data_section) {
    if (n == 0) return;
    if (std::fwrite(p, 1, n, f) != n) ioFail("write failed");
    if (data_section) data_crc = crc32Update(data_crc, p, n);
    offset += n;
  }
  void emit(const std::vector<uint8_t>& v, bool data_section = true) {
    emit(v.data(), v.size(), data_section);
  }

  std::vector<uint8_t> schemaRecord(const Schema& s) const {
    Bytes c;
    c.u16(s.id);
    c.str(s.name);
    c.str("ros2msg");
    c.str(s.data);
    std::vector<uint8_t> r;
    record(r, kSchema, c.b);
    return r;
  }
  std::vector<uint8_t> channelRecord(const Channel& ch) const {
    Bytes c;
    c.u16(ch.id);
    c.u16(ch.schema_id);
    c.str(ch.topic);
    c.str("cdr");
    c.stringMap(ch.metadata);
    std::vector<uint8_t> r;
    record(r, kChannel, c.b);
    return r;
  }

  void writeUnchunked(Channel& ch, uint64_t t, const uint8_t* data, size_t size) {
    const size_t si = ch.schema_id - 1;
    if (!schema_in_chunk[si]) {
      emit(schemaRecord(schemas[si]));
      schema_in_chunk[si] = true;  // "in the data section" when unchunked
    }
    const size_t ci = ch.id - 1;
    if (!channel_in_chunk[ci]) {
      emit(channelRecord(ch));
      channel_in_chunk[ci] = true;
    }
    std::vector<uint8_t> head(9 + 22);
    const uint64_t len = 22 + size;
    head[0] = kMessage;
    std::memcpy(head.data() + 1, &len, 8);
    std::memcpy(head.data() + 9, &ch.id, 2);
    std::memcpy(head.data() + 11, &ch.sequence, 4);
    std::memcpy(head.data() + 15, &t, 8);
    std::memcpy(head.data() + 23, &t, 8);
    emit(head);
    emit(data, size, true);
    ++ch.sequence;
    ++ch.count;
    ++message_count;
    first_time = std::min(first_time, t);
    last_time = std::max(last_time, t);
  }

  void flushChunk() {
    if (chunk.empty()) return;
    const std::vector<uint8_t> data =
        compress(opt.compression, chunk.data(), chunk.size(), opt.zstd_level);
    Bytes c;
    c.u64(chunk_start);
    c.u64(chunk_end);
    c.u64(chunk.size());
    c.u32(crc32(chunk.data(), chunk.size()));
    c.str(compressionName(opt.compression));
    c.u64(data.size());
    c.raw(data.data(), data.size());
    std::vector<uint8_t> rec;
    record(rec, kChunk, c.b);
    ChunkIndexEntry ci;
    ci.start = chunk_start;
    ci.end = chunk_end;
    ci.offset = offset;
    ci.length = rec.size();
    ci.compressed_size = data.size();
    ci.uncompressed_size = chunk.size();
    emit(rec);
    const uint64_t mi_start = offset;
    if (!opt.message_index) chunk_index.clear();
    for (const auto& [ch, entries] : chunk_index) {
      Bytes m;
      m.u16(ch);
      m.u32(static_cast<uint32_t>(16 * entries.size()));
      for (const auto& [t, o] : entries) {
        m.u64(t);
        m.u64(o);
      }
      std::vector<uint8_t> r;
      record(r, kMessageIndex, m.b);
      ci.mi_offsets[ch] = offset;
      emit(r);
    }
    ci.mi_length = offset - mi_start;
    chunk_indexes.push_back(ci);
    chunk.clear();
    chunk_index.clear();
    std::fill(schema_in_chunk.begin(), schema_in_chunk.end(), false);
    std::fill(channel_in_chunk.begin(), channel_in_chunk.end(), false);
  }
};

McapWriter::McapWriter(const std::string& path, const McapWriterOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.path = path;
  m.opt = options;
  if (m.opt.chunk_size == 0) m.opt.chunk_size = 1;
  m.f = std::fopen(path.c_str(), "wb");
  if (!m.f) m.ioFail("cannot create MCAP file");
  std::setvbuf(m.f, nullptr, _IOFBF, 1 << 20);
  m.emit(kMagic, 8, true);
  Bytes h;
  h.str("ros2");
  h.str(m.opt.library);
  std::vector<uint8_t> rec;
  record(rec, kHeader, h.b);
  m.emit(rec);
}

McapWriter::~McapWriter() {
  if (impl_->f) std::fclose(impl_->f);
}

uint64_t McapWriter::bytesWritten() const { return impl_->offset; }

size_t McapWriter::addTopic(const StorageTopic& topic, const std::string& message_definition) {
  Impl& m = *impl_;
  if (m.channels.size() >= 65535) {
    throw BagWriteError(m.path + ": more than 65535 topics in one MCAP file");
  }
  uint16_t sid;
  const auto it = m.schema_by_type.find(topic.type);
  if (it == m.schema_by_type.end()) {
    sid = static_cast<uint16_t>(m.schemas.size() + 1);
    m.schemas.push_back({sid, topic.type, message_definition});
    m.schema_by_type[topic.type] = sid;
    m.schema_in_chunk.push_back(false);
  } else {
    sid = it->second;
  }
  Channel ch;
  ch.id = static_cast<uint16_t>(m.channels.size() + 1);
  ch.schema_id = sid;
  ch.topic = topic.name;
  ch.metadata["offered_qos_profiles"] = topic.offered_qos_profiles;
  m.channels.push_back(ch);
  m.channel_in_chunk.push_back(false);
  return m.channels.size() - 1;
}

void McapWriter::write(size_t topic, int64_t log_time, const uint8_t* data, size_t size) {
  Impl& m = *impl_;
  if (m.closed) throw BagWriteError(m.path + ": write after close");
  if (topic >= m.channels.size()) throw BagWriteError(m.path + ": write to an unknown topic");
  if (log_time < 0) throw BagWriteError(m.path + ": negative log time");
  Channel& ch = m.channels[topic];
  if (!m.opt.chunked) {
    m.writeUnchunked(ch, static_cast<uint64_t>(log_time), data, size);
    return;
  }
  // A chunk carries the schema and channel records its messages need.
  const size_t si = ch.schema_id - 1;
  if (!m.schema_in_chunk[si]) {
    const auto r = m.schemaRecord(m.schemas[si]);
    m.chunk.insert(m.chunk.end(), r.begin(), r.end());
    m.schema_in_chunk[si] = true;
  }
  if (!m.channel_in_chunk[topic]) {
    const auto r = m.channelRecord(ch);
    m.chunk.insert(m.chunk.end(), r.begin(), r.end());
    m.channel_in_chunk[topic] = true;
  }
  const uint64_t t = static_cast<uint64_t>(log_time);
  if (m.chunk_index.empty()) {
    m.chunk_start = m.chunk_end = t;
  } else {
    m.chunk_start = std::min(m.chunk_start, t);
    m.chunk_end = std::max(m.chunk_end, t);
  }
  m.chunk_index[ch.id].push_back({t, m.chunk.size()});
  // Message: channel_id, sequence, log_time, publish_time, data.
  const uint64_t len = 2 + 4 + 8 + 8 + size;
  const size_t at = m.chunk.size();
  m.chunk.resize(at + 9 + 22);
  uint8_t* p = m.chunk.data() + at;
  p[0] = kMessage;
  std::memcpy(p + 1, &len, 8);
  std::memcpy(p + 9, &ch.id, 2);
  std::memcpy(p + 11, &ch.sequence, 4);
  std::memcpy(p + 15, &t, 8);
  std::memcpy(p + 23, &t, 8);
  m.chunk.insert(m.chunk.end(), data, data + size);
  ++ch.sequence;
  ++ch.count;
  ++m.message_count;
  m.first_time = std::min(m.first_time, t);
  m.last_time = std::max(m.last_time, t);
  if (m.chunk.size() >= m.opt.chunk_size) m.flushChunk();
}

void McapWriter::close() {
  Impl& m = *impl_;
  if (m.closed) return;
  m.flushChunk();
  // Data End, with the CRC of everything before it.
  {
    Bytes d;
    d.u32(m.data_crc);
    std::vector<uint8_t> rec;
    record(rec, kDataEnd, d.b);
    m.emit(rec, false);
  }
  // Summary, grouped by opcode; each group's place goes into a Summary Offset record.
  if (!m.opt.summary) {
    Bytes ft;
    ft.u64(0);
    ft.u64(0);
    ft.u32(0);
    std::vector<uint8_t> footer;
    record(footer, kFooter, ft.b);
    m.emit(footer, false);
    m.emit(kMagic, 8, false);
    m.finish();
    return;
  }
  const uint64_t summary_start = m.offset;
  std::vector<uint8_t> summary;
  std::vector<std::pair<uint8_t, std::pair<uint64_t, uint64_t>>> groups;
  auto group = [&](uint8_t op, const std::vector<std::vector<uint8_t>>& recs) {
    if (recs.empty()) return;
    const uint64_t start = summary_start + summary.size();
    for (const auto& r : recs) summary.insert(summary.end(), r.begin(), r.end());
    groups.push_back({op, {start, summary_start + summary.size() - start}});
  };
  {
    std::vector<std::vector<uint8_t>> recs;
    for (const auto& s : m.schemas) recs.push_back(m.schemaRecord(s));
    group(kSchema, recs);
  }
  {
    std::vector<std::vector<uint8_t>> recs;
    for (const auto& c : m.channels) recs.push_back(m.channelRecord(c));
    group(kChannel, recs);
  }
  {
    Bytes st;
    st.u64(m.message_count);
    st.u16(static_cast<uint16_t>(m.schemas.size()));
    st.u32(static_cast<uint32_t>(m.channels.size()));
    st.u32(0);  // attachments
    st.u32(0);  // metadata
    st.u32(static_cast<uint32_t>(m.chunk_indexes.size()));
    st.u64(m.message_count ? m.first_time : 0);
    st.u64(m.message_count ? m.last_time : 0);
    std::map<uint16_t, uint64_t> counts;
    for (const auto& c : m.channels) counts[c.id] = c.count;
    st.u16u64Map(counts);
    std::vector<uint8_t> r;
    record(r, kStatistics, st.b);
    group(kStatistics, {r});
  }
  {
    std::vector<std::vector<uint8_t>> recs;
    for (const auto& ci : m.chunk_indexes) {
      Bytes c;
      c.u64(ci.start);
      c.u64(ci.end);
      c.u64(ci.offset);
      c.u64(ci.length);
      c.u16u64Map(ci.mi_offsets);
      c.u64(ci.mi_length);
      c.str(compressionName(m.opt.compression));
      c.u64(ci.compressed_size);
      c.u64(ci.uncompressed_size);
      std::vector<uint8_t> r;
      record(r, kChunkIndex, c.b);
      recs.push_back(std::move(r));
    }
    group(kChunkIndex, recs);
  }
  const uint64_t summary_offset_start = summary_start + summary.size();
  for (const auto& [op, g] : groups) {
    Bytes so;
    so.u8(op);
    so.u64(g.first);
    so.u64(g.second);
    record(summary, kSummaryOffset, so.b);
  }
  // Footer: summary_start, summary_offset_start, then the CRC of the summary sections and of
  // the footer up to that field.
  Bytes ft;
  ft.u64(summary_start);
  ft.u64(summary_offset_start);
  std::vector<uint8_t> footer;
  footer.push_back(kFooter);
  const uint64_t flen = 20;
  footer.resize(9);
  std::memcpy(footer.data() + 1, &flen, 8);
  footer.insert(footer.end(), ft.b.begin(), ft.b.end());
  uint32_t crc = crc32(summary.data(), summary.size());
  crc = crc32Update(crc, footer.data(), footer.size());
  const size_t at = footer.size();
  footer.resize(at + 4);
  std::memcpy(footer.data() + at, &crc, 4);
  m.emit(summary, false);
  m.emit(footer, false);
  m.emit(kMagic, 8, false);
  m.finish();
}

}  // namespace superodom::ros2
