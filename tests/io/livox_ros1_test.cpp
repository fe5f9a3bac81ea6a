// Livox CustomMsg in ROS 1 bags: the message's ROS 1 wire layout and MD5 sum (livox_ros1_msg.h
// against the public definition), and bags of livox_ros_driver (Avia, Horizon, MID-70) and
// livox_ros_driver2 (MID-360, HAP) read through the source: offset_time as the point time, line
// as the ring, reflectivity as the intensity.
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Imu.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>

#include "core/io/livox_ros1_msg.h"
#include "core/io/source.h"
#include "test_paths.h"

using namespace superodom;

namespace {

constexpr int64_t kT0 = 1700000000000000000LL;

livox_ros_driver::CustomMsg sweep(int k, uint32_t seq) {
  livox_ros_driver::CustomMsg m;
  m.header.seq = seq;
  m.header.stamp.fromNSec(static_cast<uint64_t>(kT0 + 100000000LL * k));
  m.header.frame_id = "livox_frame";
  // timebase 700 ns after the stamp, as a driver that rounds the stamp through a double.
  m.timebase = static_cast<uint64_t>(kT0 + 100000000LL * k + 700);
  m.lidar_id = 1;
  for (uint32_t i = 0; i < 40; ++i) {
    livox_ros_driver::CustomPoint p;
    p.offset_time = 2500 * i;
    p.x = 1.0f + 0.1f * static_cast<float>(i);
    p.y = -2.0f;
    p.z = 0.25f * static_cast<float>(k);
    p.reflectivity = static_cast<uint8_t>(3 * i);
    p.tag = 0x10;
    p.line = static_cast<uint8_t>(i % 4);
    m.points.push_back(p);
  }
  m.points[7].x = std::numeric_limits<float>::quiet_NaN();  // dropped
  m.point_num = static_cast<uint32_t>(m.points.size());
  return m;
}

template <typename T>
void put(std::vector<uint8_t>& b, T v) {
  const auto* p = reinterpret_cast<const uint8_t*>(&v);
  b.insert(b.end(), p, p + sizeof(T));
}

}  // namespace

TEST(LivoxRos1, WireLayoutAndMd5AreThoseOfThePublicDefinition) {
  EXPECT_STREQ(ros::message_traits::MD5Sum<livox_ros_driver::CustomMsg>::value(),
               "e4d6829bdfe657cb6c21a746c86b21a6");
  EXPECT_STREQ(ros::message_traits::DataType<livox_ros_driver::CustomMsg>::value(),
               "livox_ros_driver/CustomMsg");
  const std::string def = ros::message_traits::Definition<livox_ros_driver::CustomMsg>::value();
  EXPECT_EQ(def.rfind("Header header\nuint64 timebase\n", 0), 0u);
  EXPECT_NE(def.find("\nMSG: std_msgs/Header\n"), std::string::npos);
  EXPECT_NE(def.find("\nMSG: livox_ros_driver/CustomPoint\nuint32 offset_time\n"),
            std::string::npos);
  EXPECT_STREQ(ros::message_traits::MD5Sum<livox_ros_driver2::CustomMsg>::value(),
               "e4d6829bdfe657cb6c21a746c86b21a6");
  const std::string def2 = ros::message_traits::Definition<livox_ros_driver2::CustomMsg>::value();
  EXPECT_NE(def2.find("\nMSG: livox_ros_driver2/CustomPoint\nuint32 offset_time\n"),
            std::string::npos);

  livox_ros_driver::CustomMsg m = sweep(2, 9);
  m.points.resize(2);
  m.point_num = 2;
  m.rsvd = {{4, 5, 6}};
  // By hand, field by field: little-endian, packed, a point 19 bytes, rsvd without a length.
  std::vector<uint8_t> want;
  put<uint32_t>(want, 9);
  put<uint32_t>(want, m.header.stamp.sec);
  put<uint32_t>(want, m.header.stamp.nsec);
  put<uint32_t>(want, 11);
  want.insert(want.end(), m.header.frame_id.begin(), m.header.frame_id.end());
  put<uint64_t>(want, m.timebase);
  put<uint32_t>(want, 2);
  put<uint8_t>(want, 1);
  for (uint8_t r : {4, 5, 6}) put<uint8_t>(want, r);
  put<uint32_t>(want, 2);
  for (const auto& p : m.points) {
    put(want, p.offset_time);
    put(want, p.x);
    put(want, p.y);
    put(want, p.z);
    put(want, p.reflectivity);
    put(want, p.tag);
    put(want, p.line);
  }
  EXPECT_EQ(want.size(), 4u + 8 + 4 + 11 + 8 + 4 + 1 + 3 + 4 + 2 * 19);
  const uint32_t n = ros::serialization::serializationLength(m);
  ASSERT_EQ(n, want.size());
  std::vector<uint8_t> got(n);
  ros::serialization::OStream os(got.data(), n);
  ros::serialization::serialize(os, m);
  EXPECT_EQ(got, want);
  livox_ros_driver::CustomMsg back;
  ros::serialization::IStream is(want.data(), n);
  ros::serialization::deserialize(is, back);
  EXPECT_EQ(back.timebase, m.timebase);
  EXPECT_EQ(back.rsvd[2], 6);
  ASSERT_EQ(back.points.size(), 2u);
  EXPECT_EQ(back.points[1].offset_time, 2500u);
  EXPECT_EQ(back.points[1].line, 1);
}

TEST(LivoxRos1, BagsOfBothDriversDecodeThroughTheSource) {
  const auto dir = test::scratchDir("livox_ros1");
  const std::string path = (dir / "livox.bag").string();
  {
    rosbag::Bag bag(path, rosbag::bagmode::Write);
    for (int k = 0; k < 10; ++k) {
      sensor_msgs::Imu imu;
      imu.header.stamp.fromNSec(static_cast<uint64_t>(kT0 + 100000000LL * k));
      imu.linear_acceleration.z = 9.81;
      bag.write("/livox/imu", imu.header.stamp, imu);
      livox_ros_driver::CustomMsg a = sweep(k, static_cast<uint32_t>(k));
      livox_ros_driver2::CustomMsg b(sweep(k, static_cast<uint32_t>(k)));
      if (k == 5) b.point_num = 3;  // disagrees with the points carried: skipped, counted
      const ros::Time rec = a.header.stamp + ros::Duration(0.1);
      bag.write("/livox/lidar", rec, a);
      bag.write("/livox2/lidar", rec, b);
    }
    bag.close();
  }
  SourceConfig cfg;
  cfg.type = "rosbag";
  cfg.path = path;
  cfg.topics = {{"/livox/imu", "imu"}, {"/livox/lidar", "avia"}, {"/livox2/lidar", "mid360"}};
  auto src = makeSource(cfg, {});
  std::map<std::string, std::vector<Measurement>> by;
  Measurement m;
  while (src->next(m)) by[m.sensor].push_back(m);
  EXPECT_EQ(by["imu"].size(), 10u);
  ASSERT_EQ(by["avia"].size(), 10u);
  ASSERT_EQ(by["mid360"].size(), 9u);
  EXPECT_EQ(src->stats().streams.at("mid360").dropped.at("malformed"), 1u);
  EXPECT_EQ(src->stats().malformed, 1u);
  for (const auto& sensor : {"avia", "mid360"}) {
    for (const Measurement& c : by[sensor]) {
      const int k = static_cast<int>((c.t - kT0) / 100000000LL);
      ASSERT_EQ(c.kind, SOD_MEAS_POINT_CLOUD);
      EXPECT_EQ(c.t, kT0 + 100000000LL * k);
      const livox_ros_driver::CustomMsg want = sweep(k, 0);
      ASSERT_EQ(c.cloud.size(), 39u);  // the NaN point dropped
      for (size_t j = 0; j < c.cloud.size(); ++j) {
        const auto& p = want.points[j < 7 ? j : j + 1];
        EXPECT_EQ(c.cloud.time_offset[j], 700 + static_cast<int64_t>(p.offset_time));
        EXPECT_EQ(c.cloud.ring[j], p.line);
        EXPECT_EQ(c.cloud.intensity[j], static_cast<float>(p.reflectivity));
        EXPECT_EQ(c.cloud.xyz[3 * j], p.x);
        EXPECT_EQ(c.cloud.xyz[3 * j + 2], p.z);
      }
    }
  }
}

TEST(LivoxRos1, TimebaseOnTheLidarsOwnClockIsIgnored) {
  // Without time sync the driver's timebase counts from the LiDAR's power-on while the header
  // is stamped on the host clock: offset_time then counts from the stamp.
  LivoxCustomMsg msg = fromRos1(sweep(0, 0));
  msg.timebase = 595870000000ULL;  // 595.87 s since power-on
  Measurement out;
  std::string why;
  ASSERT_TRUE(fromLivoxCustomMsg(msg, out, why)) << why;
  EXPECT_EQ(out.cloud.time_offset[1], 2500);
  // On the same clock, 1 s away at most, the difference applies (here -0.5 s).
  msg.timebase = static_cast<uint64_t>(kT0 - 500000000LL);
  ASSERT_TRUE(fromLivoxCustomMsg(msg, out, why)) << why;
  EXPECT_EQ(out.cloud.time_offset[1], -500000000LL + 2500);
  msg.timebase = 0;
  ASSERT_TRUE(fromLivoxCustomMsg(msg, out, why)) << why;
  EXPECT_EQ(out.cloud.time_offset[1], 2500);
}
