// The paper's test environments (Zhao et al. 2021, Sec. V: Long-Corridor, Dark-Room, White-Wall,
// Constrained-Environment stair shaft, Dust) plus a benign textured courtyard, each as a World,
// an Environment (light, haze), a sensor rig and a route that the walk or UAV motion follows.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "core/sim/sensors.h"
#include "core/sim/trajectory.h"
#include "core/sim/world.h"

namespace superodom::sim {

struct SensorRig {
  ImuParams imu;
  LidarParams lidar;
  CameraParams camera;
  bool has_wheel = false;  // ground motion ("walk") only
  WheelParams wheel;
  bool has_gnss = false;  // outdoors only
  GnssParams gnss;
};

// One leg of a route: appends moves/turns to the builder at the motion's speed [m/s].
using RouteLeg = std::function<void(RouteBuilder&, double speed)>;

struct Scenario {
  std::string name;
  std::string description;
  std::string default_motion = "walk";  // "walk" | "uav"
  double default_duration_s = 60.0;
  double walk_speed = 1.2, uav_speed = 1.8;  // [m/s]
  World world;                               // built (ready to cast)
  Environment env;
  SensorRig rig;
  Eigen::Vector3d start_p_W = Eigen::Vector3d::Zero();
  double start_yaw = 0.0;
  std::vector<RouteLeg> lap;  // repeated (leg by leg) until the duration is covered
};

std::vector<std::string> scenarioNames();
// Throws std::invalid_argument naming the valid scenarios for an unknown name.
Scenario makeScenario(const std::string& name);
// The ground truth for `motion` ("walk" | "uav") covering at least duration_s: 2 s at rest, the
// lap's legs until duration_s - 2 s is covered, then at rest.
Trajectory makeScenarioTrajectory(const Scenario& s, const std::string& motion, double duration_s);

constexpr double kStaticStartS = 2.0;

}  // namespace superodom::sim
