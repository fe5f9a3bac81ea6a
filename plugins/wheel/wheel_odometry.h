// Wheel odometry: dead-reckoning of the wheel frame S from body twists, and the relative-pose
// factor T_B0_B1 it yields in the body (IMU) frame B with an honest covariance.
//
// Frames: S is the wheel odometry frame (ROS base_link: x forward, y left, z up), B the IMU
// frame, T_B_S the extrinsic. Tangent order everywhere is [dp(3), dtheta(3)] with the ABI's
// perturbation t = t_hat + dp (in the reference frame of the relative pose, S0 or B0) and
// R = R_hat * Exp(dtheta).
#pragma once

#include <Eigen/Core>

#include "plugins/wheel/so3.h"

namespace superodom::wheel {

using Matrix6 = Eigen::Matrix<double, 6, 6>;

// How wheel odometry errs (see README.md for the model). Sigmas are standard deviations.
struct WheelNoiseModel {
  // Random-walk slip model: variance grows linearly with distance d [m] and turned angle a [rad]
  // of every integration step, so it is independent of the message rate.
  double forward_sigma_per_sqrt_m = 0.02;  // forward translation [m/sqrt(m)]
  double lateral_sigma_per_sqrt_m = 0.02;  // lateral translation [m/sqrt(m)] (lateral_observed)
  double yaw_sigma_per_sqrt_m = 0.005;     // heading from distance [rad/sqrt(m)]
  double yaw_sigma_per_sqrt_rad = 0.1;     // heading from turning [rad/sqrt(rad)]
  // Use the message's twist covariance (variance of the displacement = dt^2 * Sigma_twist) for
  // the observed axes instead of the slip model when the message carries one.
  bool use_message_covariance = true;
  // Lateral translation observed (non-holonomic constraint trusted, or a holonomic base).
  bool lateral_observed = false;
  // Planar motion: z, roll and pitch of S do not change; the twist is projected on the plane.
  bool planar_motion = false;
  double planar_sigma_translation = 0.01;  // z per factor [m]
  double planar_sigma_rotation = 0.01;     // roll, pitch per factor [rad]
  // Directions the wheels do not observe: large but finite per factor.
  double unobserved_sigma_translation = 1.0;  // [m]
  double unobserved_sigma_rotation = 1.0;     // [rad]
  // Added to every axis so that a standing robot still yields a positive-definite covariance.
  double min_sigma_translation = 1e-3;  // [m]
  double min_sigma_rotation = 1e-3;     // [rad]
};

// Body twist of S expressed in S at one instant.
struct BodyTwist {
  Eigen::Vector3d v_S = Eigen::Vector3d::Zero();  // [m/s]
  Eigen::Vector3d w_S = Eigen::Vector3d::Zero();  // [rad/s]
  Matrix6 covariance = Matrix6::Zero();           // [v, w]; zero = unknown
  bool hasCovariance() const { return !covariance.isZero(0.0); }
};

// Multiplicative corrections of the wheel odometry's own calibration (measured per robot, see
// docs/husky.md): the effective rolling radius (speed_scale = true speed / reported speed) and,
// for a skid-steer base, the effective track width (yaw_rate_scale = true yaw rate / reported
// yaw rate about z_S, which absorbs the skid of the wheels in turns).
struct WheelCalibration {
  double speed_scale = 1.0;     // on v_S
  double yaw_rate_scale = 1.0;  // on w_S.z()
};

// The twist with the calibration applied: v_S' = k_v v_S, w_z' = k_w w_z, and the covariance
// carried through the same diagonal map, Sigma' = D Sigma D with D = diag(k_v I3, 1, 1, k_w).
BodyTwist calibrated(const BodyTwist& twist, const WheelCalibration& calibration);

// Differential drive: body twist from left/right wheel angular speeds [rad/s].
BodyTwist twistFromEncoders(double wheel_speed_left, double wheel_speed_right,
                            double wheel_radius_m, double track_width_m);

// Integrates T_S0_S(t) and its covariance from twists between a start time and now.
class WheelOdometryIntegrator {
 public:
  explicit WheelOdometryIntegrator(const WheelNoiseModel& model = {}) : model_(model) {}

  // Restarts the interval at `start` (T_S0_S = identity, zero covariance).
  void reset(const BodyTwist& start);

  // One step of dt [s] from the previous twist to `next`: the mean twist is held constant over
  // the step, so T_Sk_Sk+1 = Exp_SE3(mean twist * dt) exactly (so3.h), and the covariance is
  // propagated to first order, P <- F P F^T + G Q G^T with
  //   F = [[I, -R_k [dt_k]_x], [0, dR^T]],  G = diag(R_k, I)
  // (dt_k, dR the step's translation and rotation, R_k the rotation of S_k in S0).
  void integrate(const BodyTwist& next, double dt);

  const Pose& T_S0_S() const { return T_S0_S_; }
  const Matrix6& propagatedCovariance() const { return P_; }
  double distance() const { return distance_; }   // path length [m]
  double turnedAngle() const { return turned_; }  // sum of |rotation| [rad]

  // Covariance of T_S0_S as a factor: propagated slip covariance plus the unobserved/planar
  // directions and the floor (all in S0).
  Matrix6 factorCovariance() const;

  // The step noise Q over [dp_Sk, dtheta] of one step (exposed for tests).
  Matrix6 stepNoise(const BodyTwist& next, double distance, double angle, double dt) const;

  // The twist as the model uses it (planar projection applied).
  BodyTwist projected(const BodyTwist& twist) const;

 private:
  WheelNoiseModel model_;
  BodyTwist last_;
  Pose T_S0_S_;
  Matrix6 P_ = Matrix6::Zero();
  double distance_ = 0.0, turned_ = 0.0;
};

// Jacobians of one integration step T_S0_Sk+1 = T_S0_Sk * (dR, dp) in the ABI tangent: F with
// respect to the error of T_S0_Sk, G with respect to the step's noise [dp_Sk, dtheta].
void stepJacobians(const Eigen::Matrix3d& R_S0_Sk, const Eigen::Vector3d& dp,
                   const Eigen::Matrix3d& dR, Matrix6* F, Matrix6* G);

// T_B0_B1 = T_B_S * T_S0_S1 * T_S_B and its covariance J * P_S * J^T, with
//   J = [[R_B_S, R_B_S R_S0_S1 [R_B_S^T t_B_S]_x], [0, R_B_S]]
// (derived by perturbing T_S0_S1 in the ABI's tangent; tested numerically).
void sensorToBody(const Pose& T_S0_S1, const Matrix6& P_S, const Pose& T_B_S, Pose* T_B0_B1,
                  Matrix6* P_B);
Matrix6 sensorToBodyJacobian(const Pose& T_S0_S1, const Pose& T_B_S);

}  // namespace superodom::wheel
