// `superodom ros DEPLOYMENT`: the deployment live on a ROS 1 robot. A thin adapter over the
// embedding API (superodom/runtime.hpp): it subscribes to the topics of the deployment's
// source block (type "ros"), converts each message into the measurement the bag source would
// produce (core/io/ros_message_convert.h), pushes it into a superodom::runtime::Pipeline in
// real-time mode, and publishes what the pipeline emits: nav_msgs/Odometry at IMU rate, TF,
// the keyframe nav_msgs/Path, plugin products as sensor_msgs/PointCloud2 and
// diagnostic_msgs/DiagnosticArray. Threads and timing: docs/architecture.md ("Live node").
#pragma once

#include <iosfwd>
#include <string>

namespace superodom::ros1 {

struct RosNodeOptions {
  std::string config;             // deployment JSON with source.type "ros"
  std::string out_dir;            // overrides output.directory when not empty
  bool no_output = false;         // write no output files at shutdown
  std::string mode = "realtime";  // the pipeline's mode ("replay": every push to completion)
  // Real-time mode: each IMU sample waits until the plugins have processed what was released
  // to them, and the core solves after every sample (Options::rate 0), instead of solving
  // every 20 ms of wall time while the plugins run free. Deterministic given the arrival
  // order; the odometry's latency then includes the plugins' processing time.
  bool wait_for_plugins = false;
  double master_timeout_s = -1;  // < 0: source.master_timeout_s
  std::string node_name = "superodom";
  bool verbose = false;  // plugin info/debug logs too
};

// Runs until SIGINT/SIGTERM or until the master shuts the node down; then finishes the
// pipeline and writes the outputs. Returns the exit status: 0 after a clean stop, 1 on a
// configuration or start-up error (thrown as std::exception with one line), 3 when no ROS
// master answered within the timeout.
int runRosNode(const RosNodeOptions& options, std::ostream& out, std::ostream& err);

}  // namespace superodom::ros1
