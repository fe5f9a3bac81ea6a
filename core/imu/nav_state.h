// Navigation state of the body (= IMU) frame B in the world frame W, and a raw IMU sample.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

namespace superodom {

struct NavState {
  int64_t t = 0;                                             // host clock [ns]
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();             // position of B in W [m]
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();  // orientation of B in W
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();             // velocity of B in W [m/s]
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero();             // accelerometer bias [m/s^2]
  Eigen::Vector3d b_g = Eigen::Vector3d::Zero();             // gyroscope bias [rad/s]
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
};

// One IMU sample in B: specific force (includes gravity: reads ~ +9.81 along up at rest) and
// angular rate.
struct ImuSample {
  int64_t t = 0;                                   // [ns]
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();   // a_B [m/s^2]
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();  // omega_B [rad/s]
};

using Matrix15d = Eigen::Matrix<double, 15, 15>;
using Matrix9d = Eigen::Matrix<double, 9, 9>;

}  // namespace superodom
