// IMU-rate strapdown propagation of the navigation state with a first-order error-state
// covariance (the "IMU odometry" of paper Sec. IV-A that gives every engine its motion prior).
//
// Error state (the order of the SDK's sod_imu_state): [dp_W, dtheta_B, dv_W, db_a, db_g], with
// p = p_hat + dp, R = R_hat Exp(dtheta), v = v_hat + dv, b = b_hat + db.
// Continuous error dynamics (Sola 2017, "Quaternion kinematics for the error-state KF", Sec. 5.3,
// in the right/local rotation error):
//   dp' = dv,  dtheta' = -[w]x dtheta - db_g - n_g,  dv' = -R [a]x dtheta - R db_a - R n_a,
//   db_a' = n_ba, db_g' = n_bg.
// Discretised to first order per sample: F = I + A dt (with the exact Exp(-w dt) for the rotation
// block) and Q = diag(0, sg^2, sa^2, sba^2, sbg^2) * dt. F is block-sparse, so P' = F P F^T + Q is
// applied block-wise (no dense 15x15 products): this runs at IMU rate.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

#include "core/config/deployment.h"
#include "core/imu/nav_state.h"

namespace superodom {

class ImuPropagator {
 public:
  // gravity: magnitude [m/s^2]; g_W = (0, 0, -gravity).
  explicit ImuPropagator(const ImuNoise& noise, double gravity = 9.81);

  // Starts from x (time x.t) with the 15x15 error-state covariance cov. Forgets the previous
  // sample, so the first propagate() after reset uses its own sample over [x.t, t].
  void reset(const NavState& x, const Matrix15d& cov);

  // Integrates one raw IMU sample stamped t [ns] (t >= state().t). The interval
  // [state().t, t] uses the mean of the previous and this sample (midpoint rule), or this sample
  // alone right after reset(). A sample with t == state().t only updates the held measurement.
  // Throws std::invalid_argument for t < state().t or non-finite input.
  void propagate(int64_t t, const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro);

  const NavState& state() const { return x_; }
  const Matrix15d& covariance() const { return P_; }
  bool hasSample() const { return has_sample_; }

  // State at an arbitrary time t >= previous sample time: linear interpolation between the last
  // two propagated states (rotation along the geodesic) inside the last interval, and constant
  // bias-corrected measurement extrapolation after the newest sample. Throws std::out_of_range
  // for t before the previous sample (the history is not kept).
  NavState predictAt(int64_t t) const;

  Eigen::Vector3d gravityW() const { return g_W_; }

 private:
  void covarianceStep(double dt, const Eigen::Matrix3d& R, const Eigen::Vector3d& a,
                      const Eigen::Vector3d& w);

  ImuNoise noise_;
  Eigen::Vector3d g_W_;
  NavState x_, x_prev_;
  Matrix15d P_;
  bool has_sample_ = false;
  bool has_prev_state_ = false;
  Eigen::Vector3d last_acc_ = Eigen::Vector3d::Zero(), last_gyro_ = Eigen::Vector3d::Zero();
};

}  // namespace superodom
