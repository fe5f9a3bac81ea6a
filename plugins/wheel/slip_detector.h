// Wheel slip detection: the wheel-derived relative motion T_B0_B1 is compared with the IMU's
// prediction of the same motion (the IMU is the primary sensor, Super Odometry Sec. III) and
// flagged when their difference is beyond a chi-square gate.
#pragma once

#include "plugins/wheel/wheel_odometry.h"

namespace superodom::wheel {

// IMU-predicted relative pose T_B0_B1 = T_W_B0^-1 * T_W_B1 from two predicted states, with
// covariance J0 P0 J0^T + J1 P1 J1^T over [dp_B0, dtheta]. P0, P1 are the 6x6 [dp_W, dtheta_B]
// blocks of the predicted states. The two states are treated as independent: an upper bound
// on the relative uncertainty (their errors are positively correlated), so the gate errs
// towards fewer false slip alarms.
//   J0 = [[-R_W_B0^T, [t_B0_B1]_x], [0, -R_B0_B1^T]],  J1 = [[R_W_B0^T, 0], [0, I]]
void predictedRelativePose(const Pose& T_W_B0, const Matrix6& P0, const Pose& T_W_B1,
                           const Matrix6& P1, Pose* T_B0_B1, Matrix6* P);
void predictedRelativePoseJacobians(const Pose& T_W_B0, const Pose& T_W_B1, Matrix6* J0,
                                    Matrix6* J1);

// The IMU's own prediction of T_B0_B1: the state at t0 carried over [t0, t1] by the
// preintegrated IMU delta (Forster et al. 2015, eqs. 26-27, the ABI's alpha/beta/gamma with
// gravity kept out):
//   R_B0_B1 = gamma(b_g),   t_B0_B1 = R_W_B0^T (v_W0 dt + g_W dt^2 / 2) + alpha(b_a, b_g),
// with the delta's first-order bias correction to the state's biases (Forster eq. 44). Its
// covariance is J P0 J^T + Sigma_delta[alpha, gamma] (the delta's noise comes after t0, so the two
// are independent). Unlike predictedRelativePose it depends only on the velocity, tilt and bias
// uncertainty at t0, not on the absolute position uncertainty, which grows without bound while the
// wheels are distrusted and would blind the gate (a 2.5x wheel spin read as "consistent again").
struct ImuStateAtT0 {
  Pose T_W_B;
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();  // [m/s]
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero(), b_g = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 15, 15> P = Eigen::Matrix<double, 15, 15>::Zero();  // ABI state tangent
};
struct ImuDelta {
  double dt = 0.0;  // t1 - t0 [s]
  Eigen::Vector3d alpha = Eigen::Vector3d::Zero();
  Eigen::Matrix3d gamma = Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 6, 6> cov_alpha_gamma = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Vector3d b_a_lin = Eigen::Vector3d::Zero(), b_g_lin = Eigen::Vector3d::Zero();
  Eigen::Matrix3d d_alpha_d_ba = Eigen::Matrix3d::Zero(), d_alpha_d_bg = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d d_gamma_d_bg = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g_W = Eigen::Vector3d(0.0, 0.0, -9.81);  // [m/s^2]
};
// J (6x15) is the derivative of T_B0_B1 (ABI tangent) with respect to the state error at t0.
void imuRelativePose(const ImuStateAtT0& x0, const ImuDelta& delta, Pose* T_B0_B1, Matrix6* P,
                     Eigen::Matrix<double, 6, 15>* J = nullptr);

// Residual between two estimates of the same relative pose, [t_a - t_b, Log(R_b^T R_a)].
Eigen::Matrix<double, 6, 1> relativePoseResidual(const Pose& a, const Pose& b);

// Squared Mahalanobis distance of the residual under P_a + P_b (6 degrees of freedom).
double mahalanobisSquared(const Pose& a, const Matrix6& P_a, const Pose& b, const Matrix6& P_b);

// Health hysteresis: slip starts at the first factor beyond the gate and ends after
// `recovery_factors` consecutive consistent factors.
struct SlipConfig {
  bool enabled = true;
  double gate_chi2 = 22.46;         // chi-square(6 dof) 99.9 % quantile
  double covariance_scale = 100.0;  // minimum covariance inflation while slipping
  // Upper bound on the inflation. At 1e6 a factor of 1 cm / 0.5 deg becomes 10 m / 500 deg: no
  // information left. Beyond it the disagreement only grows the numbers: a wheel spin whose own
  // d2_wheel reaches 1e12 would otherwise scale the covariance by 1e12.
  double max_covariance_scale = 1e6;
  int recovery_factors = 5;
  // How long a factor may wait for the IMU prediction to cover its end time [s] (plugin only).
  double max_delay_s = 0.25;
};

class SlipDetector {
 public:
  explicit SlipDetector(const SlipConfig& config = {}) : config_(config) {}

  struct Verdict {
    double d2 = 0.0;  // squared Mahalanobis distance of this factor
    bool inconsistent = false;
    bool slipping = false;   // the state after this factor
    bool changed = false;    // slipping toggled with this factor
    double inflation = 1.0;  // multiply the wheel covariance by this
  };

  // Feeds one factor's test statistic d2 = r^T (P_wheel + P_imu)^-1 r and, optionally, the
  // wheel factor's own d2_wheel = r^T P_wheel^-1 r. While slipping the inflation is at least
  // d2_wheel, so the inflated factor's own covariance covers its disagreement with the IMU
  // (r^T (k P_wheel)^-1 r <= 1): spinning wheels that report a consistent wrong speed then cannot
  // pull the velocity, which IMU + wheel only observe through the wheels, towards it.
  Verdict update(double d2, double d2_wheel = 0.0);
  bool slipping() const { return slipping_; }

 private:
  SlipConfig config_;
  bool slipping_ = false;
  int consistent_run_ = 0;
};

}  // namespace superodom::wheel
