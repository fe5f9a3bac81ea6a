// ROS1 bag output of the simulator (rosbag_storage, uncompressed). Written to a temporary file
// and renamed onto the final path by close(), so an interrupted run leaves no truncated bag.
// Message record time = arrival time (a sweep's end), header.stamp = the sensor's stamp.
#pragma once

#include <memory>
#include <string>

#include "core/sim/simulator.h"

namespace superodom::sim {

class BagSink : public SimSink {
 public:
  explicit BagSink(const std::string& path);  // throws std::runtime_error naming the path
  ~BagSink() override;                        // without close(): removes the temporary file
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
