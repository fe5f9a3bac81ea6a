// ROS 2 bags written by real tools (../shared/data/ros_bags_evo, see its README): the MCAP with
// zstd chunks (nav2_turtlebot.mcap) and the sqlite3 bag (tf_example/) open with the README's
// message counts and time spans; /odom decodes through the source as wheel measurements; the TF
// topics read, and tf_example's odom -> base_footprint transforms equal those of the ROS 1
// recording of the same data (tf_example.bag) to the last bit.
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <tf2_msgs/TFMessage.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>

#include "../io/test_paths.h"
#include "core/io/rosbag_source.h"
#include "core/io/source.h"
#include "core/ros2/mcap.h"
#include "core/ros2/ros2_messages.h"
#include "core/ros2/rosbag2_reader.h"
#include "core/ros2/rosbag2_topics.h"

using namespace superodom;
using namespace superodom::ros2;

namespace {

const std::string kDir = test::dataDir() + "/ros_bags_evo";
const std::string kNav2 = kDir + "/nav2_turtlebot.mcap";
const std::string kTf2 = kDir + "/tf_example";
const std::string kTf1 = kDir + "/tf_example.bag";

const StorageTopic& topic(const Rosbag2Reader& r, const std::string& name) {
  const int k = r.topicIndex(name);
  EXPECT_GE(k, 0) << name;
  return r.topics().at(static_cast<size_t>(std::max(k, 0)));
}

}  // namespace

TEST(RealRos2Bags, EveryFileHasTheReadmeCountsAndSpans) {
  // The README's table, file by file: messages per topic and the span of receive times, which
  // it gives to 0.01 s (1 ms for nav2's Statistics record).
  struct Expect {
    std::string file;
    std::map<std::string, uint64_t> counts;
    double first_s, last_s, tolerance_s;
  };
  const std::vector<Expect> readme = {
      {"nav2_turtlebot.mcap",
       {{"/odom", 2639}, {"/tf", 5422}, {"/tf_static", 1}, {"/amcl_pose", 135}},
       1778234353.382747,
       1778234450.738043,
       1e-6},
      {"tf_example", {{"/tf", 517}, {"/tf_static", 1}}, 1714741164.11, 1714741215.80, 0.005},
      {"tf_example.bag", {{"/tf", 517}, {"/tf_static", 1}}, 1714741164.11, 1714741215.80, 0.005},
      // The README's end, 1502793310.83, is the last S-PTAM message (checked below); groundtruth
      // goes on to 1502793459.30 (rosbag_storage and this reader agree), so the bag's span ends
      // there.
      {"ROS_example.bag",
       {{"groundtruth", 12765}, {"ORB-SLAM", 8362}, {"S-PTAM", 5439}},
       1502792570.28,
       1502793459.30,
       0.005},
  };
  for (const Expect& e : readme) {
    const std::string path = kDir + "/" + e.file;
    std::map<std::string, uint64_t> counts;
    int64_t first = INT64_MAX, last = INT64_MIN;
    if (e.file.size() > 4 && e.file.substr(e.file.size() - 4) == ".bag") {
      // ROS 1: counted by reading every message through rosbag_storage.
      rosbag::Bag bag(path, rosbag::bagmode::Read);
      int64_t last_sptam = INT64_MIN;
      for (const rosbag::MessageInstance& m : rosbag::View(bag)) {
        ++counts[m.getTopic()];
        const auto t = static_cast<int64_t>(m.getTime().toNSec());
        first = std::min(first, t);
        last = std::max(last, t);
        if (m.getTopic() == "S-PTAM") last_sptam = std::max(last_sptam, t);
      }
      if (e.file == "ROS_example.bag") {
        EXPECT_NEAR(static_cast<double>(last_sptam) * 1e-9, 1502793310.83, 0.005);
      }
    } else {
      // ROS 2: counted by reading every message (decompressing), not from the summary.
      Rosbag2Reader r(path);
      StorageMessage m;
      while (r.next(m)) {
        ++counts[r.topics()[m.topic].name];
        first = std::min(first, m.log_time);
        last = std::max(last, m.log_time);
      }
      uint64_t total = 0;
      for (const auto& [t, n] : e.counts) total += n;
      uint64_t summary_total = 0;
      for (const auto& t : r.topics()) summary_total += t.messages;
      EXPECT_EQ(summary_total, total) << e.file;
    }
    EXPECT_EQ(counts, e.counts) << e.file;
    EXPECT_NEAR(static_cast<double>(first) * 1e-9, e.first_s, e.tolerance_s) << e.file;
    EXPECT_NEAR(static_cast<double>(last) * 1e-9, e.last_s, e.tolerance_s) << e.file;
  }
}

TEST(RealRos2Bags, Nav2TurtlebotMcapCountsAndSpan) {
  const auto mcap = McapReader::open(kNav2);
  EXPECT_TRUE(mcap->indexed());
  EXPECT_EQ(mcap->profile(), "ros2");
  EXPECT_EQ(mcap->chunkCount(), 1u);
  ASSERT_TRUE(mcap->statistics().has_value());
  EXPECT_EQ(mcap->statistics()->message_count, 8197u);
  EXPECT_EQ(mcap->statistics()->message_start_time, 1778234353382747000ull);
  EXPECT_EQ(mcap->statistics()->message_end_time, 1778234450738043000ull);
  for (const auto& [id, s] : mcap->schemas()) EXPECT_EQ(s.encoding, "ros2msg") << s.name;

  Rosbag2Reader r(kNav2);
  ASSERT_EQ(r.topics().size(), 4u);
  EXPECT_EQ(topic(r, "/odom").type, "nav_msgs/msg/Odometry");
  EXPECT_EQ(topic(r, "/odom").messages, 2639u);
  EXPECT_EQ(topic(r, "/tf").type, "tf2_msgs/msg/TFMessage");
  EXPECT_EQ(topic(r, "/tf").messages, 5422u);
  EXPECT_EQ(topic(r, "/tf_static").messages, 1u);
  EXPECT_EQ(topic(r, "/amcl_pose").type, "geometry_msgs/msg/PoseWithCovarianceStamped");
  EXPECT_EQ(topic(r, "/amcl_pose").messages, 135u);
  int64_t first = INT64_MAX, last = INT64_MIN;
  for (const auto& t : r.topics()) {
    first = std::min(first, t.first_log_time);
    last = std::max(last, t.last_log_time);
  }
  EXPECT_EQ(first, 1778234353382747000LL);
  EXPECT_EQ(last, 1778234450738043000LL);
  // Reading every message (decompressing the zstd chunk) gives the same counts, in time order.
  std::map<size_t, uint64_t> counts;
  StorageMessage m;
  int64_t prev = INT64_MIN;
  while (r.next(m)) {
    ++counts[m.topic];
    EXPECT_GE(m.log_time, prev);
    prev = m.log_time;
  }
  for (size_t k = 0; k < r.topics().size(); ++k) EXPECT_EQ(counts[k], r.topics()[k].messages);
}

TEST(RealRos2Bags, TfExampleSqliteCountsAndSpan) {
  Rosbag2Reader r(kTf2);
  EXPECT_TRUE(r.hasMetadata());
  ASSERT_EQ(r.files().size(), 1u);
  EXPECT_TRUE(r.notes().empty());
  ASSERT_EQ(r.topics().size(), 2u);
  EXPECT_EQ(topic(r, "/tf").messages, 517u);
  EXPECT_EQ(topic(r, "/tf_static").messages, 1u);
  EXPECT_EQ(topic(r, "/tf").type, "tf2_msgs/msg/TFMessage");
  int64_t first = INT64_MAX, last = INT64_MIN;
  for (const auto& t : r.topics()) {
    first = std::min(first, t.first_log_time);
    last = std::max(last, t.last_log_time);
  }
  // metadata.yaml: starting_time 1714741164111822142, duration 51684723334 ns.
  EXPECT_EQ(first, 1714741164111822142LL);
  EXPECT_EQ(last - first, 51684723334LL);
  // The single .db3 file alone reads the same.
  Rosbag2Reader single(kTf2 + "/tf_example.db3");
  EXPECT_EQ(topic(single, "/tf").messages, 517u);
  const auto summary = listRos2Topics(kTf2);
  ASSERT_EQ(summary.size(), 2u);
}

TEST(RealRos2Bags, Nav2OdomDecodesThroughTheSourceAsWheelMeasurements) {
  SourceConfig cfg;
  cfg.type = "rosbag2";
  cfg.path = kNav2;
  cfg.topics = {{"/odom", "wheel"}};
  auto src = makeSource(cfg, {});
  ASSERT_EQ(src->sensors(), std::vector<std::string>{"wheel"});
  EXPECT_EQ(src->startTime(), topic(Rosbag2Reader(kNav2), "/odom").first_log_time);
  // The reference: /odom decoded directly.
  std::vector<nav_msgs::Odometry> odom;
  {
    Rosbag2Reader r(kNav2);
    r.select({static_cast<size_t>(r.topicIndex("/odom"))}, INT64_MIN, INT64_MAX);
    StorageMessage m;
    while (r.next(m)) {
      nav_msgs::Odometry o;
      decode(m.data, m.size, o);
      odom.push_back(o);
    }
  }
  ASSERT_EQ(odom.size(), 2639u);
  std::sort(odom.begin(), odom.end(),
            [](const auto& a, const auto& b) { return a.header.stamp < b.header.stamp; });
  std::vector<Measurement> got;
  Measurement meas;
  while (src->next(meas)) got.push_back(meas);
  ASSERT_EQ(got.size(), 2639u);
  EXPECT_EQ(src->stats().streams.at("wheel").delivered, 2639u);
  double max_speed = 0;
  for (size_t k = 0; k < got.size(); ++k) {
    const Measurement& w = got[k];
    EXPECT_EQ(w.kind, SOD_MEAS_WHEEL);
    EXPECT_EQ(w.sensor, "wheel");
    EXPECT_EQ(w.wheel.kind, SOD_WHEEL_BODY_TWIST);
    EXPECT_EQ(w.t, static_cast<sod_time_ns>(odom[k].header.stamp.toNSec()));
    EXPECT_EQ(w.wheel.linear[0], odom[k].twist.twist.linear.x);
    EXPECT_EQ(w.wheel.angular[2], odom[k].twist.twist.angular.z);
    EXPECT_EQ(w.wheel.covariance[0], odom[k].twist.covariance[0]);
    max_speed = std::max(max_speed, std::abs(w.wheel.linear[0]));
  }
  // A TurtleBot drive: it moves, below its 0.26 m/s limit (plus simulation noise).
  EXPECT_GT(max_speed, 0.05);
  EXPECT_LT(max_speed, 0.5);
}

TEST(RealRos2Bags, TfTopicsReadAndEqualTheRos1Recording) {
  // ROS 2 (sqlite3): every transform of /tf, odom -> base_footprint.
  const auto tf2 = readRos2Transforms(kTf2);
  std::vector<BagTransform> chain2;
  for (const auto& t : tf2) {
    if (t.topic == "/tf" && t.parent == "odom" && t.child == "base_footprint") chain2.push_back(t);
  }
  ASSERT_EQ(chain2.size(), 517u);
  // ROS 1: the same recording through rosbag_storage.
  std::vector<geometry_msgs::TransformStamped> chain1;
  rosbag::Bag bag(kTf1, rosbag::bagmode::Read);
  for (const rosbag::MessageInstance& m : rosbag::View(bag, rosbag::TopicQuery("/tf"))) {
    const auto msg = m.instantiate<tf2_msgs::TFMessage>();
    ASSERT_TRUE(msg);
    for (const auto& t : msg->transforms) {
      if (t.header.frame_id == "odom" && t.child_frame_id == "base_footprint") chain1.push_back(t);
    }
  }
  ASSERT_EQ(chain1.size(), chain2.size());
  for (size_t k = 0; k < chain1.size(); ++k) {
    const auto& a = chain1[k];
    const auto& b = chain2[k];
    EXPECT_EQ(static_cast<sod_time_ns>(a.header.stamp.toNSec()), b.stamp) << k;
    EXPECT_EQ(a.transform.translation.x, b.translation.x()) << k;
    EXPECT_EQ(a.transform.translation.y, b.translation.y()) << k;
    EXPECT_EQ(a.transform.translation.z, b.translation.z()) << k;
    EXPECT_EQ(a.transform.rotation.x, b.rotation.x()) << k;
    EXPECT_EQ(a.transform.rotation.y, b.rotation.y()) << k;
    EXPECT_EQ(a.transform.rotation.z, b.rotation.z()) << k;
    EXPECT_EQ(a.transform.rotation.w, b.rotation.w()) << k;
  }
  // The static transform.
  bool found_static = false;
  for (const auto& t : tf2) found_static |= t.topic == "/tf_static" && t.parent == "base_footprint";
  EXPECT_TRUE(found_static);

  // nav2: /tf carries odom -> base_link (evo's smoke test reads /tf:odom.base_link).
  size_t odom_base = 0;
  for (const auto& t : readRos2Transforms(kNav2)) {
    odom_base += t.parent == "odom" && t.child == "base_link";
  }
  EXPECT_GT(odom_base, 100u);
  // And the pose topics read as trajectories.
  EXPECT_EQ(readRos2Poses(kNav2, "/odom").size(), 2639u);
  const auto amcl = readRos2Poses(kNav2, "/amcl_pose");
  ASSERT_EQ(amcl.size(), 135u);
  EXPECT_EQ(amcl[0].frame, "map");
  EXPECT_NEAR(amcl[0].q.norm(), 1.0, 1e-6);
  try {
    readRos2Poses(kNav2, "/tf");
    ADD_FAILURE() << "a TF topic is no pose topic";
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find("has type tf2_msgs/msg/TFMessage, not"),
              std::string::npos);
  }
}

TEST(RealRos2Bags, FlippedByteInTheNav2ZstdChunkIsNamed) {
  // nav2_turtlebot.mcap stores no CRCs (all zero): the damage must be found by zstd itself.
  std::ifstream in(kNav2, std::ios::binary);
  std::vector<char> b((std::istreambuf_iterator<char>(in)), {});
  const auto dir = test::scratchDir("nav2_flip");
  const std::string bad = (dir / "nav2_flipped.mcap").string();
  // The one chunk starts at byte 58 (after the magic and the Header); flip a byte in its middle.
  b[58 + 200000] ^= 0x10;
  std::ofstream(bad, std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size()));
  SourceConfig cfg;
  cfg.type = "rosbag2";
  cfg.path = bad;
  cfg.topics = {{"/odom", "wheel"}};
  auto src = makeSource(cfg, {});  // the summary is intact
  Measurement m;
  try {
    while (src->next(m)) {
    }
    ADD_FAILURE() << "the damaged chunk was read";
  } catch (const SourceError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(
                  bad + ": corrupt MCAP at byte 58: cannot decompress the zstd chunk", 0),
              0u)
        << e.what();
  }
}

TEST(RealRos2Bags, EvalReadersGiveTheRos1ResultsOnTheRos2Recording) {
  // readTransforms: the same conversion on both bag kinds, identical to the last bit.
  const auto t1 = superodom::readTransforms(kTf1, "/tf");
  const auto t2 = ros2::readTransforms(kTf2, "/tf");
  ASSERT_EQ(t1.size(), 517u);
  ASSERT_EQ(t1.size(), t2.size());
  for (size_t k = 0; k < t1.size(); ++k) {
    EXPECT_EQ(t1[k].t, t2[k].t) << k;
    EXPECT_EQ(t1[k].parent, t2[k].parent) << k;
    EXPECT_EQ(t1[k].child, t2[k].child) << k;
    EXPECT_EQ(t1[k].p, t2[k].p) << k;
    EXPECT_EQ(t1[k].q.coeffs(), t2[k].q.coeffs()) << k;
  }
  EXPECT_EQ(ros2::readTransforms(kTf2, "/tf_static").size(), 1u);
  // Pose trajectories of nav2: Odometry and PoseWithCovarianceStamped.
  const auto odom = ros2::readPoseTrajectory(kNav2, "/odom");
  ASSERT_EQ(odom.size(), 2639u);
  EXPECT_NEAR(odom[100].q.norm(), 1.0, 1e-12);
  EXPECT_EQ(ros2::readPoseTrajectory(kNav2, "/amcl_pose").size(), 135u);
  try {
    ros2::readPoseTrajectory(kNav2, "/tf");
    ADD_FAILURE();
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find("a trajectory needs"), std::string::npos);
  }
  try {
    ros2::readTransforms(kNav2, "/nope");
    ADD_FAILURE();
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find("topic /nope is not in the bag; it has: "),
              std::string::npos);
  }
}
