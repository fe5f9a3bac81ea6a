// Static-start initialisation: when the platform is at rest, the mean specific force is the
// gravity reaction (+g along W's up, seen in B) and the mean angular rate is the gyro bias.
// That fixes roll and pitch (yaw is unobservable and set to 0) and b_g; b_a is inseparable from
// tilt at rest and is returned as zero.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "core/imu/nav_state.h"

namespace superodom {

struct StaticInitOptions {
  double min_duration_s = 1.0;     // length of the static interval used [s]
  double max_gyro_std = 0.05;      // [rad/s] per-axis std-dev threshold
  double max_acc_std = 0.2;        // [m/s^2] per-axis std-dev threshold
  double gravity = 9.81;           // [m/s^2]
  double max_gravity_error = 0.5;  // |mean |a| - gravity| allowed [m/s^2]
};

struct StaticInitResult {
  int64_t t = 0;                                             // time of the newest sample used [ns]
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();  // roll/pitch, yaw = 0
  Eigen::Vector3d b_g = Eigen::Vector3d::Zero();             // [rad/s]
  Eigen::Vector3d mean_acc = Eigen::Vector3d::Zero();        // [m/s^2] in B
  Eigen::Vector3d gyro_std = Eigen::Vector3d::Zero(), acc_std = Eigen::Vector3d::Zero();
  // Standard error of mean_acc per axis [m/s^2]: from the spread of 10 consecutive batch means
  // (robust to sway and vibration, whose errors are correlated in time), never below the
  // white-noise value acc_std / sqrt(n).
  Eigen::Vector3d mean_acc_sigma = Eigen::Vector3d::Zero();
  double duration_s = 0.0;
};

class StaticInitializer {
 public:
  explicit StaticInitializer(const StaticInitOptions& options = {});

  // Uses the newest min_duration_s of the (time-sorted) samples. Returns std::nullopt and sets
  // *reason (when given) if there is not enough data or the platform moved.
  std::optional<StaticInitResult> tryInitialize(const std::vector<ImuSample>& samples,
                                                std::string* reason = nullptr) const;

  // Roll/pitch rotation q_WB (yaw 0) that maps the measured up direction acc_B onto +z_W.
  static Eigen::Quaterniond gravityAlignedRotation(const Eigen::Vector3d& acc_B);

 private:
  StaticInitOptions options_;
};

}  // namespace superodom
