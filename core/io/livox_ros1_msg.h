// The ROS 1 form of Livox's point cloud message, livox_ros_driver/CustomMsg (the MID-360's
// livox_ros_driver2 publishes the same fields as livox_ros_driver2/CustomMsg, with the same MD5
// sum), written here from its public message definition so that ROS 1 bags carrying it can be
// read and written with rosbag_storage without the driver's package:
//   CustomMsg:   std_msgs/Header header, uint64 timebase [ns, time of the first point],
//                uint32 point_num, uint8 lidar_id, uint8[3] rsvd, CustomPoint[] points
//   CustomPoint: uint32 offset_time [ns after timebase], float32 x, y, z [m], uint8 reflectivity,
//                uint8 tag, uint8 line (the laser)
// ROS 1 serialisation is little-endian and packed: a point is 19 bytes, rsvd is 3 bytes without
// a length. The MD5 sums are those genmsg computes from the definitions (gendeps --md5):
// CustomPoint 109a3cc548bb1f96626be89a5008bd6d, CustomMsg e4d6829bdfe657cb6c21a746c86b21a6.
// This header includes ROS message headers: only code that links roscpp_serialization includes
// it (the ROS-free form is LivoxCustomMsg, core/io/livox_convert.h).
#pragma once

#include <ros/message_traits.h>
#include <ros/serialization.h>
#include <std_msgs/Header.h>

#include <boost/array.hpp>
#include <boost/shared_ptr.hpp>
#include <cstdint>
#include <string>
#include <vector>

#include "core/io/livox_convert.h"

namespace livox_ros_driver {

struct CustomPoint {
  uint32_t offset_time = 0;
  float x = 0, y = 0, z = 0;
  uint8_t reflectivity = 0, tag = 0, line = 0;
};

struct CustomMsg {
  std_msgs::Header header;
  uint64_t timebase = 0;
  uint32_t point_num = 0;
  uint8_t lidar_id = 0;
  boost::array<uint8_t, 3> rsvd = {{0, 0, 0}};
  std::vector<CustomPoint> points;
  typedef boost::shared_ptr<CustomMsg> Ptr;
  typedef boost::shared_ptr<CustomMsg const> ConstPtr;
};

// The type names a ROS 1 bag may give this message (same layout and MD5 sum).
inline bool isCustomMsgType(const std::string& type) {
  return type == "livox_ros_driver/CustomMsg" || type == "livox_ros_driver2/CustomMsg";
}

}  // namespace livox_ros_driver

// The same message under livox_ros_driver2's name, as a ROS 1 build of the MID-360's driver
// records it.
namespace livox_ros_driver2 {
struct CustomMsg : livox_ros_driver::CustomMsg {
  CustomMsg() = default;
  explicit CustomMsg(const livox_ros_driver::CustomMsg& m) : livox_ros_driver::CustomMsg(m) {}
};
}  // namespace livox_ros_driver2

namespace ros {
namespace message_traits {

template <>
struct IsMessage<livox_ros_driver::CustomPoint> : TrueType {};
template <>
struct IsFixedSize<livox_ros_driver::CustomPoint> : TrueType {};
template <>
struct MD5Sum<livox_ros_driver::CustomPoint> {
  static const char* value() { return "109a3cc548bb1f96626be89a5008bd6d"; }
  static const char* value(const livox_ros_driver::CustomPoint&) { return value(); }
};
template <>
struct DataType<livox_ros_driver::CustomPoint> {
  static const char* value() { return "livox_ros_driver/CustomPoint"; }
  static const char* value(const livox_ros_driver::CustomPoint&) { return value(); }
};
template <>
struct Definition<livox_ros_driver::CustomPoint> {
  static const char* value() {
    return "uint32 offset_time\n"
           "float32 x\n"
           "float32 y\n"
           "float32 z\n"
           "uint8 reflectivity\n"
           "uint8 tag\n"
           "uint8 line\n";
  }
  static const char* value(const livox_ros_driver::CustomPoint&) { return value(); }
};

template <>
struct IsMessage<livox_ros_driver::CustomMsg> : TrueType {};
template <>
struct HasHeader<livox_ros_driver::CustomMsg> : TrueType {};
template <>
struct MD5Sum<livox_ros_driver::CustomMsg> {
  static const char* value() { return "e4d6829bdfe657cb6c21a746c86b21a6"; }
  static const char* value(const livox_ros_driver::CustomMsg&) { return value(); }
};
template <>
struct DataType<livox_ros_driver::CustomMsg> {
  static const char* value() { return "livox_ros_driver/CustomMsg"; }
  static const char* value(const livox_ros_driver::CustomMsg&) { return value(); }
};
template <>
struct Definition<livox_ros_driver::CustomMsg> {
  // The full text a bag's connection header carries: the message, then each message type it
  // uses after a separator line, as genmsg concatenates them (rosbag play and rostopic echo
  // build the type from it).
  static const char* value() {
    static const std::string text =
        std::string(
            "Header header\n"
            "uint64 timebase\n"
            "uint32 point_num\n"
            "uint8 lidar_id\n"
            "uint8[3] rsvd\n"
            "CustomPoint[] points\n"
            "\n"
            "================================================================================"
            "\n"
            "MSG: std_msgs/Header\n") +
        Definition<std_msgs::Header>::value() +
        "\n"
        "================================================================================\n"
        "MSG: livox_ros_driver/CustomPoint\n" +
        Definition<livox_ros_driver::CustomPoint>::value();
    return text.c_str();
  }
  static const char* value(const livox_ros_driver::CustomMsg&) { return value(); }
};

template <>
struct IsMessage<livox_ros_driver2::CustomMsg> : TrueType {};
template <>
struct HasHeader<livox_ros_driver2::CustomMsg> : TrueType {};
template <>
struct MD5Sum<livox_ros_driver2::CustomMsg> : MD5Sum<livox_ros_driver::CustomMsg> {};
template <>
struct DataType<livox_ros_driver2::CustomMsg> {
  static const char* value() { return "livox_ros_driver2/CustomMsg"; }
  static const char* value(const livox_ros_driver2::CustomMsg&) { return value(); }
};
template <>
struct Definition<livox_ros_driver2::CustomMsg> {
  static const char* value() {
    static const std::string text = [] {
      std::string t = Definition<livox_ros_driver::CustomMsg>::value();
      const std::string from = "MSG: livox_ros_driver/", to = "MSG: livox_ros_driver2/";
      t.replace(t.find(from), from.size(), to);
      return t;
    }();
    return text.c_str();
  }
  static const char* value(const livox_ros_driver2::CustomMsg&) { return value(); }
};

}  // namespace message_traits

namespace serialization {

template <>
struct Serializer<livox_ros_driver::CustomPoint> {
  template <typename Stream, typename T>
  inline static void allInOne(Stream& stream, T m) {
    stream.next(m.offset_time);
    stream.next(m.x);
    stream.next(m.y);
    stream.next(m.z);
    stream.next(m.reflectivity);
    stream.next(m.tag);
    stream.next(m.line);
  }
  ROS_DECLARE_ALLINONE_SERIALIZER
};

template <>
struct Serializer<livox_ros_driver::CustomMsg> {
  template <typename Stream, typename T>
  inline static void allInOne(Stream& stream, T m) {
    stream.next(m.header);
    stream.next(m.timebase);
    stream.next(m.point_num);
    stream.next(m.lidar_id);
    stream.next(m.rsvd);
    stream.next(m.points);
  }
  ROS_DECLARE_ALLINONE_SERIALIZER
};

template <>
struct Serializer<livox_ros_driver2::CustomMsg> : Serializer<livox_ros_driver::CustomMsg> {};

}  // namespace serialization
}  // namespace ros

namespace superodom {

// Between the ROS 1 message and the ROS-free one (stamps in ns; the header's seq is dropped).
inline LivoxCustomMsg fromRos1(const livox_ros_driver::CustomMsg& m) {
  LivoxCustomMsg out;
  out.stamp = static_cast<sod_time_ns>(m.header.stamp.toNSec());
  out.frame_id = m.header.frame_id;
  out.timebase = m.timebase;
  out.point_num = m.point_num;
  out.lidar_id = m.lidar_id;
  for (int i = 0; i < 3; ++i) out.rsvd[i] = m.rsvd[i];
  out.points.resize(m.points.size());
  for (size_t k = 0; k < m.points.size(); ++k) {
    const livox_ros_driver::CustomPoint& p = m.points[k];
    out.points[k] = {p.offset_time, p.x, p.y, p.z, p.reflectivity, p.tag, p.line};
  }
  return out;
}

inline livox_ros_driver::CustomMsg toRos1(const LivoxCustomMsg& m, uint32_t seq = 0) {
  livox_ros_driver::CustomMsg out;
  out.header.seq = seq;
  out.header.stamp.fromNSec(static_cast<uint64_t>(m.stamp));
  out.header.frame_id = m.frame_id;
  out.timebase = m.timebase;
  out.point_num = m.point_num;
  out.lidar_id = m.lidar_id;
  for (int i = 0; i < 3; ++i) out.rsvd[i] = m.rsvd[i];
  out.points.resize(m.points.size());
  for (size_t k = 0; k < m.points.size(); ++k) {
    const LivoxCustomPoint& p = m.points[k];
    out.points[k] = {p.offset_time, p.x, p.y, p.z, p.reflectivity, p.tag, p.line};
  }
  return out;
}

}  // namespace superodom
