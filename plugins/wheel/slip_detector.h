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

  // Feeds one factor's test statistic d2.
  Verdict update(double d2);
  bool slipping() const { return slipping_; }

 private:
  SlipConfig config_;
  bool slipping_ = false;
  int consistent_run_ = 0;
};

}  // namespace superodom::wheel
