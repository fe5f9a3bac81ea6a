// Livox's own point cloud message (livox_ros_driver2/CustomMsg, same fields in the ROS 1
// livox_ros_driver/CustomMsg, livox_ros1_msg.h), ROS-free so that every reader of it (ROS 2 CDR,
// ROS 1 bags) shares the conversion to a Measurement:
//   point i's time offset from the stamp [ns] = timebase + offset_time_i - stamp (timebase is the
//     time of the first point [ns]; a timebase of 0, or one more than 1 s from the stamp (on the
//     LiDAR's own clock), means offset_time is relative to the stamp),
//   ring = line (the laser number), intensity = reflectivity, x/y/z in the LiDAR frame [m];
//   points with a non-finite coordinate are dropped, as for PointCloud2.
#pragma once

#include <superodom/plugin_abi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/io/measurement.h"

namespace superodom {

struct LivoxCustomPoint {
  uint32_t offset_time = 0;  // [ns] after timebase
  float x = 0, y = 0, z = 0;
  uint8_t reflectivity = 0, tag = 0, line = 0;
};

struct LivoxCustomMsg {
  sod_time_ns stamp = 0;  // header.stamp [ns]
  std::string frame_id;
  uint64_t timebase = 0;  // [ns]
  uint32_t point_num = 0;
  uint8_t lidar_id = 0;
  uint8_t rsvd[3] = {0, 0, 0};
  std::vector<LivoxCustomPoint> points;
};

// Fills kind, t and the cloud of `out`; false with the reason in `why` when point_num disagrees
// with the points carried.
bool fromLivoxCustomMsg(const LivoxCustomMsg& msg, Measurement& out, std::string& why);

}  // namespace superodom
