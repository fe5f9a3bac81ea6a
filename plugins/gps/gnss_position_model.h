// The GNSS measurement model of the "gps" plugin: the covariance a fix's ABSOLUTE_POSITION
// factor carries, and the plugin's own jump check. Positions are in the local ENU frame E of
// the GNSS origin [m].
#pragma once

#include <superodom/plugin_abi.h>

#include <Eigen/Core>
#include <string>

namespace superodom::gps {

struct GnssCovarianceConfig {
  // Used when the fix has no usable covariance (type UNKNOWN, all zero, or not positive
  // definite): a typical autonomous single-point fix.
  double unknown_sigma_horizontal_m = 3.0;
  double unknown_sigma_vertical_m = 6.0;
  // Floor on every axis' standard deviation, also for delivered covariances.
  double min_sigma_m = 0.01;
  // Extra floor on the Up axis only [m]; 0 = none. Single-frequency receivers often report a
  // vertical sigma far below their real altitude error (the Husky bag: sigma_U 1.8 m reported,
  // altitude wandering by 35 m over a closed loop), and a wrong Up pulls a ground robot's
  // attitude through the planar wheel constraint.
  double min_sigma_vertical_m = 0.0;
};

// The ENU covariance [m^2] of a fix. Delivered covariances are used as they are (the ABI and
// NavSatFix both give them in ENU); DIAGONAL_KNOWN keeps only the diagonal. `source` is set to
// "message" or the reason the fallback was used.
Eigen::Matrix3d fixCovariance(const sod_gnss_fix& fix, const GnssCovarianceConfig& config,
                              std::string* source);

// Rejects a fix whose horizontal distance from the previous accepted one is more than the
// platform could have moved: |p - p_prev|_EN > max_speed * dt + margin_sigmas * sqrt(tr_h(P) +
// tr_h(P_prev)), with tr_h the horizontal trace. After `max_consecutive` rejections in a row the
// new position is accepted (so a bad first fix cannot lock the plugin out forever).
struct JumpCheckConfig {
  double max_speed_mps = 0.0;  // <= 0 disables the check
  double margin_sigmas = 3.0;
  int max_consecutive = 5;
};

class JumpCheck {
 public:
  explicit JumpCheck(const JumpCheckConfig& config = {}) : config_(config) {}

  // Returns true when the fix is accepted (and becomes the reference). `distance` and `allowed`
  // receive the test's numbers [m] for the log.
  bool accept(double t_s, const Eigen::Vector3d& p_E, const Eigen::Matrix3d& P, double* distance,
              double* allowed);

 private:
  JumpCheckConfig config_;
  bool have_ = false;
  double t_prev_ = 0.0;
  Eigen::Vector3d p_prev_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d P_prev_ = Eigen::Matrix3d::Zero();
  int rejected_run_ = 0;
};

}  // namespace superodom::gps
