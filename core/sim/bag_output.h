// Bag output of the simulator: a ROS 1 bag (rosbag_storage, uncompressed), or a ROS 2 bag
// (core/ros2: MCAP or sqlite3, one file or a rosbag2 directory) holding the same messages.
// Written to a temporary name and moved onto the final path by close(), so an interrupted run
// leaves no truncated bag. Message record (log) time = arrival time (a sweep's end),
// header.stamp = the sensor's stamp.
#pragma once

#include <memory>
#include <string>

#include "core/sim/simulator.h"

namespace superodom::sim {

// Where and how a simulation is written.
struct BagFormat {
  std::string kind = "bag";          // "bag" (ROS 1) | "mcap" | "db3"
  bool directory = false;            // ROS 2: the rosbag2 directory layout (metadata.yaml)
  std::string compression = "zstd";  // MCAP chunks: zstd | lz4 | none
  double split_duration_s = 0.0;     // ROS 2 directory: a new split after this much time
};
// The format of `out` for `superodom simulate --format F`: F empty = from the name (.mcap,
// .db3, else a ROS 1 bag); ROS 2 to a path without the .mcap / .db3 extension is a bag
// directory. Throws std::invalid_argument for a contradiction (--format bag to x.mcap).
BagFormat resolveBagFormat(const std::string& out, const std::string& format,
                           const std::string& compression, double split_duration_s);

class BagSink : public SimSink {
 public:
  // Throws std::runtime_error naming the path.
  explicit BagSink(const std::string& path, const BagFormat& format = {});
  ~BagSink() override;  // without close(): removes the temporary file
  BagSink(const BagSink&) = delete;
  BagSink& operator=(const BagSink&) = delete;
  void onMeasurement(const Measurement& m, sod_time_ns arrival) override;
  void onGroundTruth(const GroundTruthSample& g) override;
  void onStart(const SimulationInfo& info) override;  // the LiDAR's frame and cloud layout
  void close();  // finishes the bag and renames it onto the path

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace superodom::sim
