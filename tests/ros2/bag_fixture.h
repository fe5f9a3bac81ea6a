// Small ROS 2 bags for the reader tests, written by the storage writers: three topics (IMU,
// wheel odometry, an unknown type) at known times with known values.
#pragma once

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "../io/test_paths.h"
#include "core/ros2/db3.h"
#include "core/ros2/mcap.h"
#include "core/ros2/ros2_messages.h"

namespace superodom::test {

struct FixtureMessage {
  size_t topic;
  int64_t log_time;
  std::vector<uint8_t> data;
};

constexpr int64_t kT0 = 1700000000000000000LL;

// `n` IMU messages at 100 Hz, an Odometry every 4th, an unknown-type message every 10th.
inline std::vector<FixtureMessage> fixtureMessages(int n) {
  std::vector<FixtureMessage> out;
  for (int k = 0; k < n; ++k) {
    const int64_t t = kT0 + 10000000LL * k;
    ros::Time st;
    st.fromNSec(static_cast<uint64_t>(t));
    sensor_msgs::Imu imu;
    imu.header.stamp = st;
    imu.header.frame_id = "imu";
    imu.angular_velocity.z = 0.001 * k;
    imu.linear_acceleration.z = 9.81;
    out.push_back({0, t, ros2::encode(imu)});
    if (k % 4 == 0) {
      nav_msgs::Odometry od;
      od.header.stamp = st;
      od.child_frame_id = "base";
      od.twist.twist.linear.x = 0.5 + 0.01 * k;
      od.twist.covariance[0] = 0.01;
      out.push_back({1, t + 1000, ros2::encode(od)});
    }
    if (k % 10 == 0)
      out.push_back({2, t + 2000, std::vector<uint8_t>(16, static_cast<uint8_t>(k))});
  }
  return out;
}

inline std::vector<ros2::StorageTopic> fixtureTopics() {
  std::vector<ros2::StorageTopic> t(3);
  t[0].name = "/imu";
  t[0].type = "sensor_msgs/msg/Imu";
  t[1].name = "/odom";
  t[1].type = "nav_msgs/msg/Odometry";
  t[2].name = "/status";
  t[2].type = "my_msgs/msg/Status";
  for (auto& x : t) x.serialization_format = "cdr";
  return t;
}

inline void writeFixture(ros2::StorageWriter& w, const std::vector<FixtureMessage>& msgs,
                         std::vector<ros2::StorageTopic> topics = fixtureTopics()) {
  for (const auto& t : topics) w.addTopic(t, "");
  for (const auto& m : msgs) w.write(m.topic, m.log_time, m.data.data(), m.data.size());
  w.close();
}

inline std::vector<uint8_t> readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

inline void writeFile(const std::string& path, const std::vector<uint8_t>& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

// Every message of a reader, in order.
inline std::vector<FixtureMessage> readAllMessages(ros2::StorageReader& r) {
  std::vector<FixtureMessage> out;
  ros2::StorageMessage m;
  while (r.next(m))
    out.push_back({m.topic, m.log_time, std::vector<uint8_t>(m.data, m.data + m.size)});
  return out;
}

// Messages in log-time order (equal times: written order), as readers return them.
inline std::vector<FixtureMessage> sortedByTime(std::vector<FixtureMessage> v) {
  std::stable_sort(v.begin(), v.end(), [](const FixtureMessage& a, const FixtureMessage& b) {
    return a.log_time < b.log_time;
  });
  return v;
}

inline void expectSameMessages(const std::vector<FixtureMessage>& a,
                               const std::vector<FixtureMessage>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].topic, b[k].topic) << k;
    EXPECT_EQ(a[k].log_time, b[k].log_time) << k;
    EXPECT_EQ(a[k].data, b[k].data) << k;
  }
}

}  // namespace superodom::test
