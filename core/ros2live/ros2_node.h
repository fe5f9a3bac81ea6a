// `superodom ros2 DEPLOYMENT`: the deployment live on a ROS 2 robot, speaking ROS 2 on the wire
// through Cyclone DDS without rclcpp (core/dds). A thin adapter: the live core shared with the
// ROS 1 node (core/live/live_core.h) does the input bookkeeping and builds the output messages;
// this node subscribes to the topics of the deployment's source block (type "ros2") as DDS
// readers of the ROS 2 types ("rt/<topic>", "<pkg>::msg::dds_::<Type>_"), and publishes
// nav_msgs/Odometry at IMU rate, tf2_msgs/TFMessage on rt/tf and rt/tf_static, the keyframe
// nav_msgs/Path, plugin products as sensor_msgs/PointCloud2 and diagnostic_msgs/DiagnosticArray.
// Type names, QoS and the targeted distributions: docs/ros2.md ("Live node").
#pragma once

#include <iosfwd>
#include <string>

namespace superodom::ros2live {

struct Ros2NodeOptions {
  std::string config;             // deployment JSON with source.type "ros2"
  std::string out_dir;            // overrides output.directory when not empty
  bool no_output = false;         // write no output files at shutdown
  std::string mode = "realtime";  // the pipeline's mode ("replay": every push to completion)
  // Each IMU sample waits until the plugins have processed what was released to them (the
  // pipeline's Options::rate 0), as `superodom ros --wait-for-plugins`.
  bool wait_for_plugins = false;
  int domain_id = -1;  // >= 0 overrides source.domain_id and ROS_DOMAIN_ID
  bool verbose = false;
};

// Runs until SIGINT/SIGTERM; then finishes the pipeline and writes the outputs. Returns 0 after
// a clean stop; throws std::exception with one line on a configuration or start-up error.
int runRos2Node(const Ros2NodeOptions& options, std::ostream& out, std::ostream& err);

}  // namespace superodom::ros2live
