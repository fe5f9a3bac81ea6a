// MCAP: what the writer writes reads back through the index and through a linear scan, with
// every compression; damaged files (truncated, a flipped byte in a compressed chunk, wrong CRCs,
// an unknown compression, a bad schema name) give one error naming the file, the byte offset and
// the problem, after the messages of the chunks before the damage.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "bag_fixture.h"
#include "core/io/source.h"
#include "core/ros2/rosbag2_reader.h"

namespace fs = std::filesystem;
using namespace superodom;
using namespace superodom::ros2;
using namespace superodom::test;

namespace {

struct Rec {
  uint8_t op;
  uint64_t offset, length;  // length: content only
};

// Top-level records of an MCAP file from the Header to the Footer.
std::vector<Rec> records(const std::vector<uint8_t>& b) {
  std::vector<Rec> out;
  uint64_t pos = 8;
  while (pos + 9 <= b.size() - 8) {
    Rec r{b[pos], pos, 0};
    std::memcpy(&r.length, b.data() + pos + 1, 8);
    out.push_back(r);
    if (r.op == 0x02) break;
    pos += 9 + r.length;
  }
  return out;
}

std::vector<Rec> chunksOf(const std::vector<uint8_t>& b) {
  std::vector<Rec> c;
  for (const auto& r : records(b)) {
    if (r.op == 0x06) c.push_back(r);
  }
  return c;
}

// Offset of the compressed records of a chunk, and their length.
std::pair<uint64_t, uint64_t> chunkData(const std::vector<uint8_t>& b, const Rec& chunk) {
  uint64_t p = chunk.offset + 9 + 8 + 8 + 8 + 4;
  uint32_t clen;
  std::memcpy(&clen, b.data() + p, 4);
  p += 4 + clen;
  uint64_t n;
  std::memcpy(&n, b.data() + p, 8);
  return {p + 8, n};
}

std::string errorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

struct Written {
  std::string path;
  std::vector<FixtureMessage> messages;  // as written
};

Written writeMcap(const std::string& name, McapWriterOptions opt = {}, int n = 200) {
  const fs::path dir = scratchDir("mcap_" + name);
  Written w{(dir / (name + ".mcap")).string(), fixtureMessages(n)};
  McapWriter writer(w.path, opt);
  writeFixture(writer, w.messages);
  return w;
}

// How many of the fixture's messages are in the chunks before chunk `k` (by log time: the
// writer fills chunks in order).
size_t messagesBeforeChunk(const std::string& path, size_t k) {
  const auto b = readFile(path);
  const auto chunks = chunksOf(b);
  // Each chunk's messages: from its Message Index records (count = bytes / 16).
  size_t n = 0;
  const auto recs = records(b);
  size_t chunk = 0;
  for (const auto& r : recs) {
    if (r.op == 0x06) ++chunk;
    if (r.op == 0x07 && chunk <= k) {
      uint32_t bytes;
      std::memcpy(&bytes, b.data() + r.offset + 9 + 2, 4);
      n += bytes / 16;
    }
  }
  return n;
}

}  // namespace

TEST(Mcap, RoundTripsWithEveryCompression) {
  for (const Compression c : {Compression::kNone, Compression::kZstd, Compression::kLz4}) {
    McapWriterOptions opt;
    opt.compression = c;
    opt.chunk_size = 3000;
    const Written w = writeMcap(
        std::string("rt_") + (c == Compression::kNone ? "none" : compressionName(c)), opt);
    const auto r = McapReader::open(w.path);
    EXPECT_TRUE(r->indexed());
    EXPECT_GT(r->chunkCount(), 3u);
    EXPECT_EQ(r->profile(), "ros2");
    ASSERT_EQ(r->topics().size(), 3u);
    EXPECT_EQ(r->topics()[0].name, "/imu");
    EXPECT_EQ(r->topics()[0].type, "sensor_msgs/msg/Imu");
    EXPECT_EQ(r->topics()[0].messages, 200u);
    EXPECT_EQ(r->topics()[1].messages, 50u);
    EXPECT_EQ(r->topics()[2].messages, 20u);
    EXPECT_EQ(r->topics()[0].first_log_time, kT0);
    EXPECT_EQ(r->topics()[0].last_log_time, kT0 + 199 * 10000000LL);
    EXPECT_EQ(r->topics()[2].last_log_time, kT0 + 190 * 10000000LL + 2000);
    ASSERT_TRUE(r->statistics().has_value());
    EXPECT_EQ(r->statistics()->message_count, 270u);
    EXPECT_EQ(r->schemas().at(1).encoding, "ros2msg");
    EXPECT_EQ(r->channels().at(1).message_encoding, "cdr");
    expectSameMessages(readAllMessages(*r), sortedByTime(w.messages));

    // One topic, a time window.
    r->select({1}, kT0 + 100 * 10000000LL, kT0 + 120 * 10000000LL);
    const auto odom = readAllMessages(*r);
    ASSERT_EQ(odom.size(), 5u);  // k = 100, 104, ..., 116 (+1 us)
    for (const auto& m : odom) EXPECT_EQ(m.topic, 1u);
  }
}

TEST(Mcap, ReadsFilesWithoutSummaryMessageIndexOrChunks) {
  const auto expected = sortedByTime(fixtureMessages(200));
  for (int variant = 0; variant < 4; ++variant) {
    McapWriterOptions opt;
    opt.chunk_size = 3000;
    if (variant == 0) opt.summary = false;
    if (variant == 1) opt.message_index = false;
    if (variant == 2) opt.chunked = false;
    if (variant == 3) opt.chunked = false, opt.summary = false;
    const Written w = writeMcap("variant" + std::to_string(variant), opt);
    const auto r = McapReader::open(w.path);
    EXPECT_EQ(r->indexed(), variant == 1) << variant;
    ASSERT_EQ(r->topics().size(), 3u);
    EXPECT_EQ(r->topics()[1].messages, 50u);
    EXPECT_EQ(r->topics()[1].first_log_time, kT0 + 1000);
    expectSameMessages(readAllMessages(*r), expected);
  }
}

TEST(Mcap, TruncatedFileIsRefusedWithTheOffsetOfTheCutRecord) {
  McapWriterOptions opt;
  opt.chunk_size = 3000;
  opt.compression = Compression::kZstd;
  const Written w = writeMcap("trunc", opt);
  const auto b = readFile(w.path);
  const auto chunks = chunksOf(b);
  ASSERT_GT(chunks.size(), 3u);
  const Rec c = chunks[2];
  const std::string cut = w.path + ".cut.mcap";
  writeFile(cut, std::vector<uint8_t>(b.begin(), b.begin() + c.offset + 100));
  const std::string e = errorOf([&] { McapReader::open(cut); });
  EXPECT_EQ(e, cut + ": corrupt MCAP at byte " + std::to_string(c.offset) +
                   ": truncated MCAP: record 0x06 announces " + std::to_string(c.length) +
                   " bytes, the file ends after 91");
  // Cut between two records: no footer.
  writeFile(cut, std::vector<uint8_t>(b.begin(), b.begin() + c.offset));
  EXPECT_NE(errorOf([&] { McapReader::open(cut); })
                .find("at byte " + std::to_string(c.offset) +
                      ": truncated MCAP: the file ends after a complete record without the Footer"),
            std::string::npos);
  // Through the bag reader and the source: the same message.
  SourceConfig cfg;
  cfg.type = "rosbag2";
  cfg.path = cut;
  cfg.topics = {{"/imu", "imu"}};
  const std::string se = errorOf([&] { makeSource(cfg, {}); });
  EXPECT_NE(se.find(cut + ": corrupt MCAP at byte"), std::string::npos) << se;
  EXPECT_NE(se.find("truncated"), std::string::npos) << se;
}

TEST(Mcap, FlippedByteInACompressedChunkEndsTheReadAfterTheChunksBeforeIt) {
  for (const Compression c : {Compression::kZstd, Compression::kLz4, Compression::kNone}) {
    McapWriterOptions opt;
    opt.chunk_size = 3000;
    opt.compression = c;
    const Written w = writeMcap(
        std::string("flip_") + (c == Compression::kNone ? "none" : compressionName(c)), opt);
    auto b = readFile(w.path);
    const auto chunks = chunksOf(b);
    ASSERT_GT(chunks.size(), 4u);
    const auto [data_off, data_len] = chunkData(b, chunks[3]);
    b[data_off + data_len / 2] ^= 0x5A;
    const std::string bad = w.path + ".flip.mcap";
    writeFile(bad, b);
    const auto r = McapReader::open(bad);  // the summary and indexes are intact
    size_t n = 0;
    StorageMessage m;
    const std::string e = errorOf([&] {
      while (r->next(m)) ++n;
    });
    EXPECT_EQ(n, messagesBeforeChunk(w.path, 3));
    EXPECT_GT(n, 0u);
    EXPECT_EQ(e.rfind(bad + ": corrupt MCAP at byte " + std::to_string(chunks[3].offset) + ": ", 0),
              0u)
        << e;
    EXPECT_TRUE(e.find("cannot decompress") != std::string::npos ||
                e.find("chunk CRC mismatch") != std::string::npos)
        << e;

    // The source delivers the measurements before the damaged chunk, then reports it.
    SourceConfig cfg;
    cfg.type = "rosbag2";
    cfg.path = bad;
    cfg.topics = {{"/imu", "imu"}, {"/odom", "wheel"}};
    auto src = makeSource(cfg, {});
    size_t delivered = 0;
    Measurement meas;
    const std::string se = errorOf([&] {
      while (src->next(meas)) ++delivered;
    });
    EXPECT_EQ(se, e);
    // Every IMU and odometry message of chunks 0..2 (the unknown topic is not mapped).
    size_t mapped = 0;
    const auto before = readAllMessages(*McapReader::open(w.path));
    for (size_t k = 0; k < n; ++k) mapped += before[k].topic != 2;
    EXPECT_EQ(delivered, mapped);
  }
}

TEST(Mcap, WrongCrcsAreReportedWithTheirOffsets) {
  McapWriterOptions opt;
  opt.chunk_size = 3000;
  opt.compression = Compression::kZstd;
  const Written w = writeMcap("crc", opt);
  const auto good = readFile(w.path);
  const auto chunks = chunksOf(good);
  const std::string bad = w.path + ".crc.mcap";

  // Chunk CRC (uncompressed_crc at chunk + 9 + 24).
  auto b = good;
  b[chunks[1].offset + 9 + 24] ^= 0x01;
  writeFile(bad, b);
  {
    const auto r = McapReader::open(bad);
    StorageMessage m;
    size_t n = 0;
    const std::string e = errorOf([&] {
      while (r->next(m)) ++n;
    });
    EXPECT_EQ(n, messagesBeforeChunk(w.path, 1));
    EXPECT_NE(e.find(bad + ": corrupt MCAP at byte " + std::to_string(chunks[1].offset) +
                     ": chunk CRC mismatch: stored 0x"),
              std::string::npos)
        << e;
  }
  // Summary CRC (the Footer's last 4 bytes before the magic): refused at open.
  b = good;
  b[b.size() - 8 - 1] ^= 0x80;
  writeFile(bad, b);
  EXPECT_NE(errorOf([&] { McapReader::open(bad); }).find(": summary CRC mismatch: stored 0x"),
            std::string::npos);
  // Data section CRC (in Data End): after every message, at the end of the iteration.
  b = good;
  const auto recs = records(good);
  uint64_t data_end = 0;
  for (const auto& r : recs) {
    if (r.op == 0x0F) data_end = r.offset;
  }
  ASSERT_GT(data_end, 0u);
  b[data_end + 9] ^= 0x01;
  writeFile(bad, b);
  {
    const auto r = McapReader::open(bad);
    StorageMessage m;
    size_t n = 0;
    const std::string e = errorOf([&] {
      while (r->next(m)) ++n;
    });
    EXPECT_EQ(n, w.messages.size());
    EXPECT_NE(e.find("at byte " + std::to_string(data_end) + ": data section CRC mismatch"),
              std::string::npos)
        << e;
  }
  // Without a summary the data CRC is checked by the linear scan at open.
  McapWriterOptions lin = opt;
  lin.summary = false;
  const Written wl = writeMcap("crc_linear", lin);
  b = readFile(wl.path);
  for (const auto& r : records(b)) {
    if (r.op == 0x0F) b[r.offset + 9] ^= 0x01;
  }
  writeFile(bad, b);
  EXPECT_NE(errorOf([&] { McapReader::open(bad); }).find("data section CRC mismatch"),
            std::string::npos);
}

TEST(Mcap, UnknownCompressionIsNamed) {
  McapWriterOptions opt;
  opt.chunk_size = 3000;
  opt.compression = Compression::kZstd;
  const Written w = writeMcap("comp", opt);
  auto b = readFile(w.path);
  const auto chunks = chunksOf(b);
  const uint64_t name_at = chunks[2].offset + 9 + 28 + 4;
  ASSERT_EQ(std::string(b.begin() + name_at, b.begin() + name_at + 4), "zstd");
  b[name_at + 3] = 'x';
  const std::string bad = w.path + ".comp.mcap";
  writeFile(bad, b);
  const auto r = McapReader::open(bad);
  StorageMessage m;
  size_t n = 0;
  const std::string e = errorOf([&] {
    while (r->next(m)) ++n;
  });
  EXPECT_EQ(n, messagesBeforeChunk(w.path, 2));
  EXPECT_EQ(e, bad + ": corrupt MCAP at byte " + std::to_string(chunks[2].offset) +
                   ": chunk compression 'zstx' is not supported (zstd, lz4 or none)");
}

TEST(Mcap, SchemaNamesMustBeTheRos2TypeNames) {
  const fs::path dir = scratchDir("mcap_schema");
  const std::string path = (dir / "ros1name.mcap").string();
  auto topics = fixtureTopics();
  topics[0].type = "sensor_msgs/Imu";  // a ROS 1 name in a ROS 2 bag
  {
    McapWriter writer(path);
    writeFixture(writer, fixtureMessages(20), topics);
  }
  // The chunks hold the Schema records, and so does the summary, where the indexed reader
  // takes them from: the one top-level Schema record named sensor_msgs/Imu.
  uint64_t summary_schema = 0;
  size_t schema_records = 0;
  const auto bytes = readFile(path);
  for (const auto& r : records(bytes)) {
    const uint64_t name_at = r.offset + 9 + 2 + 4;
    if (r.op == 0x03 &&
        std::string(bytes.begin() + name_at, bytes.begin() + name_at + 15) == "sensor_msgs/Imu") {
      ++schema_records, summary_schema = r.offset;
    }
  }
  ASSERT_EQ(schema_records, 1u);
  SourceConfig cfg;
  cfg.type = "rosbag2";
  cfg.path = path;
  cfg.topics = {{"/imu", "imu"}};
  EXPECT_EQ(errorOf([&] { makeSource(cfg, {}); }),
            path +
                ": topic /imu: type 'sensor_msgs/Imu' is a ROS 1 type name; a ROS 2 bag names "
                "it 'sensor_msgs/msg/Imu'; read from the Schema record at byte " +
                std::to_string(summary_schema));
  topics[0].type = "sensor_msgs/msg/IMU";
  const std::string path2 = (dir / "case.mcap").string();
  {
    McapWriter writer(path2);
    writeFixture(writer, fixtureMessages(20), topics);
  }
  cfg.path = path2;
  EXPECT_NE(
      errorOf([&] { makeSource(cfg, {}); })
          .rfind(path2 + ": topic /imu: type 'sensor_msgs/msg/IMU' is not "
                         "'sensor_msgs/msg/Imu' (letter case); read from the Schema record at "
                         "byte ",
                 0),
      std::string::npos);
  // Without a summary the Schema record is found inside the first chunk.
  topics[0].type = "sensor_msgs::msg::Imu";
  const std::string path3 = (dir / "linear.mcap").string();
  {
    McapWriterOptions opt;
    opt.summary = false;
    McapWriter writer(path3, opt);
    writeFixture(writer, fixtureMessages(20), topics);
  }
  const auto chunks = chunksOf(readFile(path3));
  ASSERT_FALSE(chunks.empty());
  cfg.path = path3;
  EXPECT_EQ(errorOf([&] { makeSource(cfg, {}); }),
            path3 +
                ": topic /imu: type 'sensor_msgs::msg::Imu' is not a ROS 2 message type name "
                "(package/msg/Name); read from the Schema record in the chunk at byte " +
                std::to_string(chunks[0].offset) + ", at uncompressed offset 0");
}

TEST(Mcap, NoByteFlipOrCutCrashesTheReader) {
  // Every single-byte change and every truncation of a small file either reads or ends in one
  // BagFormatError: lengths are checked before use, nothing loops without progress.
  McapWriterOptions opt;
  opt.chunk_size = 400;
  opt.compression = Compression::kZstd;
  const Written w = writeMcap("fuzz", opt, 12);
  const auto good = readFile(w.path);
  size_t ok = 0, refused = 0;
  auto attempt = [&](std::vector<uint8_t> bytes) {
    try {
      const auto r = McapReader::fromBuffer(std::move(bytes), "fuzz.mcap");
      StorageMessage m;
      while (r->next(m)) {
      }
      ++ok;
    } catch (const BagFormatError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("fuzz.mcap: ", 0), 0u) << e.what();
      ++refused;
    }
  };
  for (size_t k = 0; k < good.size(); ++k) {
    auto b = good;
    b[k] ^= 0xFF;
    attempt(b);
  }
  for (size_t n = 0; n < good.size(); ++n) {
    attempt(std::vector<uint8_t>(good.begin(), good.begin() + n));
  }
  EXPECT_EQ(ok + refused, 2 * good.size());
  EXPECT_GT(refused, good.size());  // every cut at least
}
