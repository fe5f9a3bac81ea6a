// The deterministic multi-sensor simulator: scenario + motion + seed -> time-ordered
// measurements (IMU, VLP-16 sweeps, camera frames, wheel twist, GNSS fixes) and exact ground
// truth, streamed to a sink (a ROS 1 or ROS 2 bag, or memory for tests). The same options give
// byte-identical output; see core/sim/README.md for scenarios, parameters and topics.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "core/io/measurement.h"
#include "core/sim/scenario.h"

namespace superodom::sim {

struct SimulateOptions {
  std::string scenario;
  uint64_t seed = 1;
  double duration_s = 0;  // 0 = scenario default
  std::string out_bag, gt_tum;
  // Bag kind of out_bag (bag_output.h): "" = from its name (.mcap, .db3, else ROS 1) | "bag" |
  // "mcap" | "db3"; MCAP chunk compression ("" = none); ROS 2 bag directory splits [s].
  std::string format, compression;
  double split_duration_s = 0.0;
  std::string motion;  // "" = scenario default, "walk" | "uav"
  // Extensions (defaults: every sensor of the scenario, 640x512 pinhole).
  bool enable_lidar = true, enable_camera = true, enable_wheel = true, enable_gnss = true;
  std::string camera_model;                 // "" = "pinhole" | "fisheye"
  int camera_width = 0, camera_height = 0;  // 0 = 640 x 512 (intrinsics scale with the size)
  int render_threads = 2;
  // Wheel slip stretches that replace the ones drawn from the seed (slip tests); unset = drawn,
  // empty = none. Every other output stays the same for the seed. See parseWheelSlip.
  std::optional<std::vector<SlipInterval>> wheel_slips;
  std::string lidar_model;  // "" = the scenario's (VLP-16) | a name of lidarModelNames()
};

// One `--wheel-slip` value, START:END[:FACTOR[:YAW_RATE]]: over [START, END) s of trajectory time
// the wheels report FACTOR times the true forward speed (default 2.5: spinning wheels) and the
// yaw rate plus YAW_RATE [rad/s] (default 0). Throws std::invalid_argument naming the value.
SlipInterval parseWheelSlip(const std::string& spec);
// Several values; "none" alone means no slip at all.
std::vector<SlipInterval> parseWheelSlips(const std::vector<std::string>& specs);

// Ground truth of B at one IMU sample, with the IMU's true biases.
struct GroundTruthSample {
  sod_time_ns t = 0;
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_W_B = Eigen::Quaterniond::Identity();
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d omega_B = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero(), b_g = Eigen::Vector3d::Zero();
};

// Everything about a run except the measurements themselves.
struct SimulationInfo {
  std::string scenario, motion;
  uint64_t seed = 1;
  double duration_s = 0.0;
  sod_time_ns t0_ns = kRunStartNs;  // stamp of trajectory time 0
  SensorRig rig;                    // extrinsics, time offsets, noise actually used
  Environment env;
  std::shared_ptr<const Trajectory> trajectory;  // evaluate((t_ns - t0_ns) * 1e-9)
  bool has_lidar = false, has_camera = false, has_wheel = false, has_gnss = false;
  std::vector<SlipInterval> wheel_slips, gnss_outages;
  double path_length_m = 0.0;          // over [0, duration_s]
  size_t counts[5] = {0, 0, 0, 0, 0};  // imu, lidar, camera, wheel, gnss messages
};

class SimSink {
 public:
  virtual ~SimSink() = default;
  // `arrival`: when the data is complete (a sweep's end), the order the sink receives them in.
  virtual void onMeasurement(const Measurement& m, sod_time_ns arrival) = 0;
  virtual void onGroundTruth(const GroundTruthSample& g) = 0;
  // Called once before the first measurement, with the resolved rig (e.g. the LiDAR's layout).
  virtual void onStart(const SimulationInfo& /*info*/) {}
};

// Resolves defaults and validates (throws std::invalid_argument with the reason).
SimulationInfo prepareSimulation(const SimulateOptions& options);
// Runs the simulation into `sink` in arrival order; returns the filled-in info.
SimulationInfo simulate(const SimulateOptions& options, SimSink& sink);

struct SimulatedRun {
  SimulationInfo info;
  std::vector<Measurement> measurements;        // in arrival order
  std::vector<sod_time_ns> arrival;             // same length
  std::vector<GroundTruthSample> ground_truth;  // at every IMU sample time
};
SimulatedRun simulateInMemory(const SimulateOptions& options);

// Bag topics (see README): /imu/data, /velodyne_points, /camera/image_raw, /wheel/odom, /fix,
// /ground_truth.
const char* topicFor(const std::string& sensor);

// The CLI's `superodom simulate`: writes out_bag (and gt_tum), logs a summary to `log`,
// returns 0, or 2 with one error line on `err`.
int runSimulate(const SimulateOptions& options, std::ostream& log, std::ostream& err);
std::vector<std::string> scenarioNames();
std::string describeScenario(const std::string& name);

}  // namespace superodom::sim
