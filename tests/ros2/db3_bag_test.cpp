// sqlite3 storage and rosbag2 bag directories: round trips, several splits named by
// metadata.yaml, per-message zstd compression, and the bad inputs (no `messages` table, not a
// database, metadata.yaml naming a missing split or unparsable).
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <filesystem>
#include <fstream>

#include "bag_fixture.h"
#include "core/io/source.h"
#include "core/ros2/compression.h"
#include "core/ros2/rosbag2_reader.h"

namespace fs = std::filesystem;
using namespace superodom;
using namespace superodom::ros2;
using namespace superodom::test;

namespace {

std::string errorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

void writeDb3(const std::string& path, const std::vector<FixtureMessage>& msgs) {
  Db3Writer w(path);
  writeFixture(w, msgs);
}

void writeText(const fs::path& p, const std::string& text) {
  std::ofstream out(p);
  out << text;
}

std::string metadata(const std::string& storage, const std::vector<std::string>& files,
                     const std::string& compression_mode = "",
                     const std::string& imu_type = "sensor_msgs/msg/Imu", int imu_count = 200) {
  std::string s =
      "rosbag2_bagfile_information:\n"
      "  version: 5\n"
      "  storage_identifier: " +
      storage +
      "\n"
      "  relative_file_paths:\n";
  for (const auto& f : files) s += "    - " + f + "\n";
  s += "  compression_format: " + std::string(compression_mode.empty() ? "''" : "zstd") + "\n";
  s += "  compression_mode: " + (compression_mode.empty() ? std::string("''") : compression_mode) +
       "\n";
  s += "  topics_with_message_count:\n"
       "    - topic_metadata:\n"
       "        name: /imu\n"
       "        type: " +
       imu_type +
       "\n"
       "        serialization_format: cdr\n"
       "        offered_qos_profiles: ''\n"
       "      message_count: " +
       std::to_string(imu_count) + "\n";
  return s;
}

}  // namespace

TEST(Db3, RoundTripsInTimeOrder) {
  const fs::path dir = scratchDir("db3_rt");
  const std::string path = (dir / "bag.db3").string();
  const auto msgs = fixtureMessages(200);
  writeDb3(path, msgs);
  Db3Reader r(path);
  EXPECT_EQ(r.schemaVersion(), 3);
  ASSERT_EQ(r.topics().size(), 3u);
  EXPECT_EQ(r.topics()[1].name, "/odom");
  EXPECT_EQ(r.topics()[1].type, "nav_msgs/msg/Odometry");
  EXPECT_EQ(r.topics()[1].messages, 50u);
  EXPECT_EQ(r.topics()[0].first_log_time, kT0);
  expectSameMessages(readAllMessages(r), sortedByTime(msgs));
  r.select({2}, kT0, kT0 + 50 * 10000000LL);
  EXPECT_EQ(readAllMessages(r).size(), 5u);  // k = 0, 10, ..., 40 (k = 50 is 2 us late)
}

TEST(Db3, WithoutAMessagesTableIsNotABag) {
  const fs::path dir = scratchDir("db3_nomsg");
  const std::string path = (dir / "bad.db3").string();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
                         "serialization_format TEXT); CREATE TABLE schema(schema_version INTEGER)",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  EXPECT_EQ(errorOf([&] { Db3Reader r(path); }),
            path +
                ": not a rosbag2 sqlite3 bag: it has no 'messages' table (tables: schema, "
                "topics)");
  SourceConfig cfg;
  cfg.type = "rosbag2";
  cfg.path = path;
  cfg.topics = {{"/imu", "imu"}};
  EXPECT_EQ(errorOf([&] { makeSource(cfg, {}); }),
            path +
                ": not a rosbag2 sqlite3 bag: it has no 'messages' table (tables: schema, "
                "topics)");
  // Not a database at all: refused by its first bytes, named as such.
  const std::string junk = (dir / "junk.db3").string();
  writeText(junk, "this is not sqlite");
  EXPECT_EQ(errorOf([&] { Rosbag2Reader r(junk); }),
            junk + ": neither an MCAP file nor an SQLite database (unknown magic)");
  writeText(junk, std::string("SQLite format 3") + '\0' + std::string(200, 'x'));
  EXPECT_NE(errorOf([&] { Db3Reader r(junk); }).find(junk + ": "), std::string::npos);
}

TEST(Db3, TypeNamesAreCheckedWithTheirTopicsRow) {
  const fs::path dir = scratchDir("db3_type");
  auto topics = fixtureTopics();
  topics[1].type = "nav_msgs/Odometry";  // a ROS 1 name, in the 'topics' row with id 2
  {
    Db3Writer w((dir / "t_0.db3").string());
    writeFixture(w, fixtureMessages(20), topics);
  }
  SourceConfig cfg;
  cfg.type = "rosbag2";
  cfg.path = (dir / "t_0.db3").string();
  cfg.topics = {{"/imu", "imu"}, {"/odom", "wheel"}};
  const std::string why =
      ": topic /odom: type 'nav_msgs/Odometry' is a ROS 1 type name; a ROS 2 bag names it "
      "'nav_msgs/msg/Odometry'; read from the 'topics' row with id 2";
  EXPECT_EQ(errorOf([&] { makeSource(cfg, {}); }), cfg.path + why);
  // In a bag directory the split is named as well.
  writeText(dir / "metadata.yaml", metadata("sqlite3", {"t_0.db3"}, "", "sensor_msgs/msg/Imu", 20));
  cfg.path = dir.string();
  EXPECT_EQ(errorOf([&] { makeSource(cfg, {}); }), cfg.path + why + " of t_0.db3");
}

TEST(Rosbag2Bag, DirectoryWithSeveralSplits) {
  const fs::path dir = scratchDir("bag2_splits");
  const auto all = fixtureMessages(200);
  std::vector<FixtureMessage> a(all.begin(), all.begin() + 150), b(all.begin() + 150, all.end());
  writeDb3((dir / "bag2_splits_0.db3").string(), a);
  writeDb3((dir / "bag2_splits_1.db3").string(), b);
  writeText(dir / "metadata.yaml", metadata("sqlite3", {"bag2_splits_0.db3", "bag2_splits_1.db3"}));
  EXPECT_TRUE(isRos2Bag(dir.string()));
  Rosbag2Reader r(dir.string());
  EXPECT_TRUE(r.hasMetadata());
  ASSERT_EQ(r.files().size(), 2u);
  ASSERT_EQ(r.topics().size(), 3u);
  EXPECT_EQ(r.topics()[0].messages, 200u);
  EXPECT_EQ(r.topics()[0].first_log_time, kT0);
  EXPECT_EQ(r.topics()[0].last_log_time, kT0 + 199 * 10000000LL);
  EXPECT_TRUE(r.notes().empty());
  std::vector<FixtureMessage> got;
  StorageMessage m;
  while (r.next(m)) got.push_back({m.topic, m.log_time, {m.data, m.data + m.size}});
  auto want = sortedByTime(a);
  const auto wb = sortedByTime(b);
  want.insert(want.end(), wb.begin(), wb.end());
  expectSameMessages(got, want);
  EXPECT_NE(r.lastPosition().find("bag2_splits_1.db3, row "), std::string::npos);

  // A count that disagrees with the splits is noted, not fatal.
  writeText(dir / "metadata.yaml", metadata("sqlite3", {"bag2_splits_0.db3", "bag2_splits_1.db3"},
                                            "", "sensor_msgs/msg/Imu", 199));
  Rosbag2Reader r2(dir.string());
  ASSERT_EQ(r2.notes().size(), 1u);
  EXPECT_NE(r2.notes()[0].find("topic /imu counts 199 messages, its splits hold 200"),
            std::string::npos);
}

TEST(Rosbag2Bag, MetadataNamingAMissingSplitIsAnError) {
  const fs::path dir = scratchDir("bag2_missing");
  writeDb3((dir / "b_0.db3").string(), fixtureMessages(10));
  writeText(dir / "metadata.yaml", metadata("sqlite3", {"b_0.db3", "b_1.db3"}));
  const std::string meta = (dir / "metadata.yaml").string();
  EXPECT_EQ(errorOf([&] { Rosbag2Reader r(dir.string()); }),
            meta + ": split 'b_1.db3' (relative_file_paths[1]) does not exist in " + dir.string());
  SourceConfig cfg;
  cfg.type = "rosbag2";
  cfg.path = dir.string();
  cfg.topics = {{"/imu", "imu"}};
  EXPECT_EQ(errorOf([&] { makeSource(cfg, {}); }),
            meta + ": split 'b_1.db3' (relative_file_paths[1]) does not exist in " + dir.string());
  // Other metadata problems name the file too.
  writeText(dir / "metadata.yaml", "rosbag2_bagfile_information: [unclosed\n");
  EXPECT_EQ(errorOf([&] { Rosbag2Reader r(dir.string()); }).rfind(meta + ": cannot parse: ", 0),
            0u);
  writeText(dir / "metadata.yaml", metadata("mcap", {"b_0.db3"}));
  EXPECT_EQ(errorOf([&] { Rosbag2Reader r(dir.string()); }),
            meta + ": storage_identifier is 'mcap' but split " + (dir / "b_0.db3").string() +
                " is sqlite3");
  writeText(dir / "metadata.yaml",
            metadata("sqlite3", {"b_0.db3"}, "", "sensor_msgs/msg/MagneticField"));
  EXPECT_NE(errorOf([&] { Rosbag2Reader r(dir.string()); })
                .find("topic /imu has type 'sensor_msgs/msg/MagneticField' here and "
                      "'sensor_msgs/msg/Imu' in its split"),
            std::string::npos);
  fs::remove(dir / "metadata.yaml");
  EXPECT_NE(errorOf([&] { Rosbag2Reader r(dir.string()); }).find("without metadata.yaml"),
            std::string::npos);
}

TEST(Rosbag2Bag, PerMessageAndPerFileZstdCompression) {
  const auto msgs = fixtureMessages(60);
  // MESSAGE: each message's data is a zstd frame.
  {
    const fs::path dir = scratchDir("bag2_msgzstd");
    std::vector<FixtureMessage> z = msgs;
    for (auto& m : z) m.data = compress(Compression::kZstd, m.data.data(), m.data.size(), 3);
    writeDb3((dir / "c_0.db3").string(), z);
    writeText(dir / "metadata.yaml",
              metadata("sqlite3", {"c_0.db3"}, "MESSAGE", "sensor_msgs/msg/Imu", 60));
    Rosbag2Reader r(dir.string());
    std::vector<FixtureMessage> got;
    StorageMessage m;
    while (r.next(m)) got.push_back({m.topic, m.log_time, {m.data, m.data + m.size}});
    expectSameMessages(got, sortedByTime(msgs));
  }
  // FILE: the split is one zstd file.
  {
    const fs::path dir = scratchDir("bag2_filezstd");
    McapWriter w((dir / "plain.mcap").string());
    writeFixture(w, msgs);
    const auto bytes = readFile((dir / "plain.mcap").string());
    writeFile((dir / "d_0.mcap.zstd").string(),
              compress(Compression::kZstd, bytes.data(), bytes.size(), 3));
    fs::remove(dir / "plain.mcap");
    writeText(dir / "metadata.yaml",
              metadata("mcap", {"d_0.mcap.zstd"}, "FILE", "sensor_msgs/msg/Imu", 60));
    Rosbag2Reader r(dir.string());
    std::vector<FixtureMessage> got;
    StorageMessage m;
    while (r.next(m)) got.push_back({m.topic, m.log_time, {m.data, m.data + m.size}});
    expectSameMessages(got, sortedByTime(msgs));
  }
}
