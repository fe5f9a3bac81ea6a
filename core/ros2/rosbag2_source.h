// source.type "rosbag2": a ROS 2 bag (rosbag2_reader.h: a directory with metadata.yaml and its
// splits, or one .mcap / .db3 file). Each mapped topic's type must be a ROS 2 message type name
// (package/msg/Name: a ROS 1 name or another letter case of a known type is an error naming the
// topic and the name meant) serialized as CDR. Messages are decoded from CDR into the ROS 1
// message structs (ros2_messages.h) and converted by the same functions as the ROS 1 bag source
// (core/io/ros_message_convert.h), so a recording gives the same Measurements in either form:
//   sensor_msgs/msg/Imu, PointCloud2, Image, CompressedImage, NavSatFix, nav_msgs/msg/Odometry,
//   geometry_msgs/msg/TwistStamped as for ROS 1; livox_ros_driver2/msg/CustomMsg -> point cloud
//   (core/io/livox_convert.h); any other type -> generic payload (its CDR bytes, type name, log
//   time).
// Time is header.stamp, the bag's log (receive) time for generic payloads and for the input's
// span, as for ROS 1. A message whose CDR does not decode is skipped, counted as malformed and
// logged with its split and byte offset (or sqlite3 row). Corrupt storage met while reading (a
// chunk that does not decompress, a CRC mismatch) ends the input: next() first delivers every
// measurement read before it, then throws SourceError naming the file, the byte offset and the
// problem.
#pragma once

#include <map>
#include <memory>
#include <string>

#include "core/io/source.h"

namespace superodom {

std::unique_ptr<Source> makeRosbag2Source(const SourceConfig& cfg,
                                          const std::map<std::string, double>& offsets_s);

}  // namespace superodom
