// core/dds: superodom's ROS 2 message types on the wire.
// - Every /tf and /tf_static message of a ROS 2 bag written by real ROS 2 tooling
//   (ros_bags_evo/tf_example, sqlite3 storage, CDR) decodes through the idlc types, converts to
//   the ROS 1 struct and back through the output view, and serialises to the same bytes.
// - Two participants of one process (local delivery), then two processes (discovery and
//   traffic on the loopback interface), in a domain of the test's own, exchange Imu and
//   PointCloud2 samples with ROS 2's QoS profiles.
#include <dds/ddsi/ddsi_serdata.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <thread>
#include <vector>

#include "core/dds/dds_transport.h"
#include "core/dds/ros2_convert.h"

namespace superodom::dds {
namespace {

std::string dataDir() { return std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data/"; }

// A domain id of this test process's own (1..200), so parallel runs do not hear each other.
uint32_t testDomain(uint32_t salt) {
  return 1 + (static_cast<uint32_t>(getpid()) * 7 + salt) % 200;
}

struct BagMessage {
  std::string topic;
  std::vector<unsigned char> cdr;
};

std::vector<BagMessage> readDb3(const std::string& path) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK) << path;
  std::vector<BagMessage> out;
  sqlite3_stmt* st = nullptr;
  const char* sql =
      "SELECT topics.name, messages.data FROM messages JOIN topics ON messages.topic_id = "
      "topics.id ORDER BY messages.timestamp";
  EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &st, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  while (st && sqlite3_step(st) == SQLITE_ROW) {
    BagMessage m;
    m.topic = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    const auto* blob = static_cast<const unsigned char*>(sqlite3_column_blob(st, 1));
    m.cdr.assign(blob, blob + sqlite3_column_bytes(st, 1));
    out.push_back(std::move(m));
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return out;
}

// The serialised form (encapsulation header + CDR) of what `writer` sent, taken from `reader`.
std::vector<unsigned char> takeSerialised(dds_entity_t reader) {
  struct ddsi_serdata* sd = nullptr;
  dds_sample_info_t info;
  for (int i = 0; i < 200 && dds_takecdr(reader, &sd, 1, &info, 0) != 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (!sd) return {};
  std::vector<unsigned char> bytes(ddsi_serdata_size(sd));
  ddsi_serdata_to_ser(sd, 0, bytes.size(), bytes.data());
  ddsi_serdata_unref(sd);
  return bytes;
}

TEST(DdsWire, RealRos2TfBagRoundTripsByteForByte) {
  const auto msgs = readDb3(dataDir() + "ros_bags_evo/tf_example/tf_example.db3");
  ASSERT_EQ(msgs.size(), 518u);  // the README: /tf 517, /tf_static 1

  Participant p(testDomain(1));
  // A writer/reader pair inside one participant: local delivery, nothing leaves the process.
  Writer w(p, &tf2_msgs_msg_dds__TFMessage__desc, "/superodom_test_tf", QosProfile::tfStatic());
  const dds_entity_t topic = dds_find_topic(DDS_FIND_SCOPE_PARTICIPANT, p.handle(),
                                            "rt/superodom_test_tf", nullptr, DDS_SECS(1));
  ASSERT_GT(topic, 0);
  dds_qos_t* q = dds_create_qos();
  dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(q, DDS_HISTORY_KEEP_ALL, 0);
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(q, 1, &xcdr1);
  const dds_entity_t reader = dds_create_reader(p.handle(), topic, q, nullptr);
  dds_delete_qos(q);
  ASSERT_GT(reader, 0);

  // The sertype of the IDL type: from a first sample's serdata.
  tf2_msgs::TFMessage empty;
  ASSERT_TRUE(w.write(TfView(empty).sample()));
  struct ddsi_serdata* first = nullptr;
  dds_sample_info_t info;
  for (int i = 0; i < 200 && dds_takecdr(reader, &first, 1, &info, 0) != 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_NE(first, nullptr);
  const struct ddsi_sertype* type = first->type;

  size_t checked = 0, odom_to_footprint = 0;
  for (const auto& m : msgs) {
    ddsrt_iovec_t iov;
    iov.iov_base = const_cast<unsigned char*>(m.cdr.data());
    iov.iov_len = static_cast<ddsrt_iov_len_t>(m.cdr.size());
    struct ddsi_serdata* sd = ddsi_serdata_from_ser_iov(type, SDK_DATA, 1, &iov, m.cdr.size());
    ASSERT_NE(sd, nullptr) << "message " << checked << " does not decode as TFMessage_";
    tf2_msgs_msg_dds__TFMessage_ sample{};
    ASSERT_TRUE(ddsi_serdata_to_sample(sd, &sample, nullptr, nullptr));
    ddsi_serdata_unref(sd);
    tf2_msgs::TFMessage ros1;
    toRos1(sample, ros1);
    dds_sample_free(&sample, &tf2_msgs_msg_dds__TFMessage__desc, DDS_FREE_CONTENTS);
    ASSERT_FALSE(ros1.transforms.empty());
    for (const auto& t : ros1.transforms) {
      EXPECT_GT(t.header.stamp.sec, 1714740000u);  // 2024-05-03, the recording
      if (t.header.frame_id == "odom" && t.child_frame_id == "base_footprint") ++odom_to_footprint;
    }
    ASSERT_TRUE(w.write(TfView(ros1).sample()));
    const auto bytes = takeSerialised(reader);
    ASSERT_EQ(bytes, m.cdr) << "message " << checked << " on " << m.topic
                            << " serialises differently (" << bytes.size() << " vs " << m.cdr.size()
                            << " bytes)";
    ++checked;
  }
  ddsi_serdata_unref(first);
  EXPECT_EQ(checked, 518u);
  EXPECT_EQ(odom_to_footprint, 517u);  // the README's dynamic transform, once per /tf message
  dds_delete(reader);
}

TEST(DdsWire, TopicNamesFollowRos2) {
  EXPECT_EQ(ros2TopicName("/imu"), "rt/imu");
  EXPECT_EQ(ros2TopicName("velodyne_points"), "rt/velodyne_points");
  EXPECT_EQ(ros2TopicName("/a/b_c"), "rt/a/b_c");
  EXPECT_THROW(ros2TopicName(""), Error);
  EXPECT_THROW(ros2TopicName("/imu/"), Error);
  EXPECT_THROW(ros2TopicName("/a//b"), Error);
  EXPECT_THROW(ros2TopicName("/imu data"), Error);
  EXPECT_THROW(ros2TopicName("/9imu"), Error);
}

// Run by CrossProcessOnTheLoopback in a child process (this binary again, with the domain in
// the environment): publishes 20 Imu samples once a reader has matched, then waits for the
// parent to finish reading. Skipped when run directly.
TEST(DdsWire, PublisherChild) {
  const char* domain = std::getenv("SUPERODOM_DDS_CHILD_DOMAIN");
  if (!domain) GTEST_SKIP() << "only run as CrossProcessOnTheLoopback's child";
  Participant p(static_cast<uint32_t>(std::atoi(domain)));
  // KEEP_LAST history deep enough for all 20: a reliable writer may overwrite samples that are
  // not acknowledged yet once its history is full (ROS 2 semantics), which is not the point here.
  const QosProfile deep{QosProfile::Reliability::kReliable, QosProfile::Durability::kVolatile, 100};
  Writer w(p, &sensor_msgs_msg_dds__Imu__desc, "/child_imu", deep);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (w.matchedReaders() == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(w.matchedReaders(), 1u);
  for (int i = 0; i < 20; ++i) {
    sensor_msgs_msg_dds__Imu_ s{};
    s.header.stamp.sec = 1000 + i;
    s.header.frame_id = const_cast<char*>("child");
    s.linear_acceleration.z = 9.81;
    ASSERT_TRUE(w.write(&s));
  }
  // Stay until the reader is gone (reliable delivery completes before the writer leaves).
  while (w.matchedReaders() > 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

TEST(DdsWire, CrossProcessOnTheLoopback) {
  const uint32_t domain = testDomain(4);
  std::mutex mu;
  std::vector<uint32_t> secs;
  {
    Participant sub(domain);
    const QosProfile deep{QosProfile::Reliability::kReliable, QosProfile::Durability::kVolatile,
                          100};
    Reader r(sub, &sensor_msgs_msg_dds__Imu__desc, "/child_imu", deep,
             [&](const void* s, const dds_sample_info_t&) {
               std::lock_guard<std::mutex> l(mu);
               secs.push_back(static_cast<uint32_t>(
                   static_cast<const sensor_msgs_msg_dds__Imu_*>(s)->header.stamp.sec));
             });
    const std::string cmd = "SUPERODOM_DDS_CHILD_DOMAIN=" + std::to_string(domain) + " " +
                            std::string(SUPERODOM_BINARY_DIR) +
                            "/tests/test_dds_wire --gtest_filter=DdsWire.PublisherChild "
                            "> /dev/null 2>&1 &";
    ASSERT_EQ(std::system(cmd.c_str()), 0);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      {
        std::lock_guard<std::mutex> l(mu);
        if (secs.size() == 20) break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }  // the reader leaves: the child exits
  ASSERT_EQ(secs.size(), 20u) << "samples from the other process on the loopback interface";
  for (uint32_t i = 0; i < 20; ++i) EXPECT_EQ(secs[i], 1000 + i);
}

TEST(DdsWire, LoopbackPublishSubscribeBetweenTwoParticipants) {
  const uint32_t domain = testDomain(2);
  Participant pub(domain), sub(domain);
  // Histories deep enough for the 50 samples written back to back.
  const QosProfile deep{QosProfile::Reliability::kReliable, QosProfile::Durability::kVolatile, 100};
  std::mutex mu;
  std::vector<sensor_msgs::Imu> imu;
  std::vector<sensor_msgs::PointCloud2> clouds;
  Reader imu_reader(sub, &sensor_msgs_msg_dds__Imu__desc, "/imu", deep,
                    [&](const void* s, const dds_sample_info_t&) {
                      sensor_msgs::Imu m;
                      toRos1(*static_cast<const sensor_msgs_msg_dds__Imu_*>(s), m);
                      std::lock_guard<std::mutex> l(mu);
                      imu.push_back(m);
                    });
  Reader cloud_reader(sub, &sensor_msgs_msg_dds__PointCloud2__desc, "/points", deep,
                      [&](const void* s, const dds_sample_info_t&) {
                        sensor_msgs::PointCloud2 m;
                        toRos1(*static_cast<const sensor_msgs_msg_dds__PointCloud2_*>(s), m);
                        std::lock_guard<std::mutex> l(mu);
                        clouds.push_back(m);
                      });
  Writer imu_writer(pub, &sensor_msgs_msg_dds__Imu__desc, "/imu", deep);
  Writer cloud_writer(pub, &sensor_msgs_msg_dds__PointCloud2__desc, "/points", deep);
  // Discovery on the loopback interface, bounded.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while ((imu_writer.matchedReaders() == 0 || cloud_writer.matchedReaders() == 0) &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(imu_writer.matchedReaders(), 1u) << "no discovery on the loopback interface";
  ASSERT_EQ(imu_reader.matchedWriters(), 1u);

  for (int i = 0; i < 50; ++i) {
    sensor_msgs_msg_dds__Imu_ s{};
    s.header.stamp.sec = 100 + i;
    s.header.stamp.nanosec = 5000u * static_cast<uint32_t>(i);
    s.header.frame_id = const_cast<char*>("imu_link");
    s.angular_velocity.z = 0.01 * i;
    s.linear_acceleration.z = 9.81;
    s.orientation.w = 1;
    s.orientation_covariance[0] = -1;  // "no orientation", as an IMU driver reports it
    ASSERT_TRUE(imu_writer.write(&s));
  }
  sensor_msgs::PointCloud2 c;
  c.header.frame_id = "lidar";
  c.height = 1;
  c.width = 3;
  c.fields.resize(3);
  const char* names[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    c.fields[k].name = names[k];
    c.fields[k].offset = 4 * k;
    c.fields[k].datatype = 7;  // FLOAT32
    c.fields[k].count = 1;
  }
  c.point_step = 12;
  c.row_step = 36;
  c.data.resize(36);
  for (size_t k = 0; k < c.data.size(); ++k) c.data[k] = static_cast<uint8_t>(k * 7);
  ASSERT_TRUE(cloud_writer.write(PointCloud2View(c).sample()));

  while (std::chrono::steady_clock::now() < deadline) {
    {
      std::lock_guard<std::mutex> l(mu);
      if (imu.size() == 50 && clouds.size() == 1) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::lock_guard<std::mutex> l(mu);
  ASSERT_EQ(imu.size(), 50u);
  for (int i = 0; i < 50; ++i) {
    EXPECT_EQ(imu[i].header.stamp.sec, 100u + i);
    EXPECT_EQ(imu[i].header.stamp.nsec, 5000u * i);
    EXPECT_EQ(imu[i].header.frame_id, "imu_link");
    EXPECT_DOUBLE_EQ(imu[i].angular_velocity.z, 0.01 * i);
    EXPECT_DOUBLE_EQ(imu[i].orientation_covariance[0], -1);
  }
  ASSERT_EQ(clouds.size(), 1u);
  EXPECT_EQ(clouds[0].fields.size(), 3u);
  EXPECT_EQ(clouds[0].fields[2].name, "z");
  EXPECT_EQ(clouds[0].fields[2].offset, 8u);
  EXPECT_EQ(clouds[0].data, c.data);
  EXPECT_EQ(imu_reader.samplesLost(), 0u);
}

TEST(DdsWire, BadParticipantSettingsAreOneClearError) {
  try {
    Participant p(300);
    FAIL() << "domain 300 accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("300"), std::string::npos) << e.what();
  }
  EXPECT_THROW(Participant(testDomain(3), "lo\"/><x"), Error);
}

}  // namespace
}  // namespace superodom::dds
