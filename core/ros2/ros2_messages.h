// The ROS 2 messages superodom reads and writes, as CDR (cdr.h), decoded into the ROS 1 message
// structs that the ROS 1 bag reader produces, so that both bag kinds go through the same
// conversions to Measurements (core/io/ros_message_convert.h). The wire layouts follow the
// public ROS 2 message definitions (common_interfaces, geometry2, livox_ros_driver2); the
// ROS 2 std_msgs/Header has no `seq` (decoded as 0, not written).
//   sensor_msgs/msg/Imu, PointCloud2, Image, CompressedImage, NavSatFix
//   nav_msgs/msg/Odometry
//   geometry_msgs/msg/TwistStamped, PoseStamped, PoseWithCovarianceStamped
//   tf2_msgs/msg/TFMessage
//   livox_ros_driver2/msg/CustomMsg (no ROS 1 struct: LivoxCustomMsg, core/io/livox_convert.h)
// Stamps: builtin_interfaces/Time (int32 sec, uint32 nanosec); a negative second or a
// nanosecond count >= 1e9 cannot be a ros::Time and is refused as malformed.
// This header includes the ROS 1 message headers: only code that links them includes it.
#pragma once

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TwistStamped.h>
#include <nav_msgs/Odometry.h>
#include <sensor_msgs/CompressedImage.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_msgs/TFMessage.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/io/livox_convert.h"
#include "core/io/point_cloud_decode.h"
#include "core/io/ros_message_convert.h"
#include "core/ros2/cdr.h"

namespace superodom::ros2 {

enum class MsgKind {
  kImu,
  kPointCloud2,
  kImage,
  kCompressedImage,
  kNavSatFix,
  kOdometry,
  kTwistStamped,
  kPoseStamped,
  kPoseWithCovarianceStamped,
  kTFMessage,
  kLivoxCustomMsg,
  kUnknown,
};

// "sensor_msgs/msg/Imu" -> kImu; anything else kUnknown.
MsgKind kindOfType(const std::string& ros2_type);
const char* ros2TypeName(MsgKind kind);  // "sensor_msgs/msg/Imu"
const char* ros1TypeName(MsgKind kind);  // "sensor_msgs/Imu" ("" for kUnknown)
// "" when `type` is a well-formed ROS 2 message type name ("package/msg/Name"), else why not,
// naming the ROS 2 name that was probably meant (a ROS 1 name, another case of a known type).
std::string checkTypeName(const std::string& type);
// The ros2msg text of a supported type and its dependencies, in the layout MCAP's ros2msg
// schema encoding asks for (the type first, then "====...\nMSG: pkg/msg/Dep" sections).
std::string messageDefinition(MsgKind kind);

// Decoders: fill `out` from one CDR-serialized message (encapsulation header included).
// Throw CdrError naming the byte offset.
void decode(const uint8_t* data, size_t size, sensor_msgs::Imu& out);
void decode(const uint8_t* data, size_t size, sensor_msgs::PointCloud2& out);
void decode(const uint8_t* data, size_t size, sensor_msgs::Image& out);
void decode(const uint8_t* data, size_t size, sensor_msgs::CompressedImage& out);
void decode(const uint8_t* data, size_t size, sensor_msgs::NavSatFix& out);
void decode(const uint8_t* data, size_t size, nav_msgs::Odometry& out);
void decode(const uint8_t* data, size_t size, geometry_msgs::TwistStamped& out);
void decode(const uint8_t* data, size_t size, geometry_msgs::PoseStamped& out);
void decode(const uint8_t* data, size_t size, geometry_msgs::PoseWithCovarianceStamped& out);
void decode(const uint8_t* data, size_t size, tf2_msgs::TFMessage& out);
void decode(const uint8_t* data, size_t size, LivoxCustomMsg& out);

// The same layouts without copying the payload (the point data, the pixels): `out` points into
// `data`, which must outlive it. What the source decodes into (ros_message_convert.h).
void decodeView(const uint8_t* data, size_t size, PointCloud2View& out);
void decodeView(const uint8_t* data, size_t size, rosmsg::ImageView& out);

// Encoders: little-endian CDR with its encapsulation header. Throw CdrError for a stamp that
// ROS 2 cannot carry (seconds beyond int32).
std::vector<uint8_t> encode(const sensor_msgs::Imu& msg);
std::vector<uint8_t> encode(const sensor_msgs::PointCloud2& msg);
std::vector<uint8_t> encode(const sensor_msgs::Image& msg);
std::vector<uint8_t> encode(const sensor_msgs::CompressedImage& msg);
std::vector<uint8_t> encode(const sensor_msgs::NavSatFix& msg);
std::vector<uint8_t> encode(const nav_msgs::Odometry& msg);
std::vector<uint8_t> encode(const geometry_msgs::TwistStamped& msg);
std::vector<uint8_t> encode(const geometry_msgs::PoseStamped& msg);
std::vector<uint8_t> encode(const geometry_msgs::PoseWithCovarianceStamped& msg);
std::vector<uint8_t> encode(const tf2_msgs::TFMessage& msg);
std::vector<uint8_t> encode(const LivoxCustomMsg& msg);

// The kind of each message struct, for typed writers.
inline MsgKind kindOf(const sensor_msgs::Imu&) { return MsgKind::kImu; }
inline MsgKind kindOf(const sensor_msgs::PointCloud2&) { return MsgKind::kPointCloud2; }
inline MsgKind kindOf(const sensor_msgs::Image&) { return MsgKind::kImage; }
inline MsgKind kindOf(const sensor_msgs::CompressedImage&) { return MsgKind::kCompressedImage; }
inline MsgKind kindOf(const sensor_msgs::NavSatFix&) { return MsgKind::kNavSatFix; }
inline MsgKind kindOf(const nav_msgs::Odometry&) { return MsgKind::kOdometry; }
inline MsgKind kindOf(const geometry_msgs::TwistStamped&) { return MsgKind::kTwistStamped; }
inline MsgKind kindOf(const geometry_msgs::PoseStamped&) { return MsgKind::kPoseStamped; }
inline MsgKind kindOf(const geometry_msgs::PoseWithCovarianceStamped&) {
  return MsgKind::kPoseWithCovarianceStamped;
}
inline MsgKind kindOf(const tf2_msgs::TFMessage&) { return MsgKind::kTFMessage; }
inline MsgKind kindOf(const LivoxCustomMsg&) { return MsgKind::kLivoxCustomMsg; }

}  // namespace superodom::ros2
