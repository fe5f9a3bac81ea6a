// Relative pose factor: an odometry engine's measured motion T_B0_B1 between two node times
// (paper Sec. IV-A: the constraint each engine hands back to the IMU-centric graph).
//
// Parameter blocks: pose_0[7], pose_1[7]. Residual (6) = S * [r_p, r_theta]:
//   r_p = R_0^T (p_1 - p_0) - t_B0_B1,   r_theta = Log( q_B0_B1^-1 * q_0^-1 * q_1 ),
// the measurement model T_true = (t_meas + n_p, R_meas Exp(n_theta)), so that cov is the 6x6
// covariance over [dp in B0, dtheta] (SDK order, right perturbation). S^T S = cov^-1.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace superodom {

class RelativePoseFactor : public ceres::SizedCostFunction<6, 7, 7> {
 public:
  RelativePoseFactor(const Eigen::Vector3d& t_B0_B1, const Eigen::Quaterniond& q_B0_B1,
                     const Eigen::Matrix<double, 6, 6>& covariance);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Vector3d t_meas_;
  Eigen::Quaterniond q_meas_;
  Eigen::Matrix<double, 6, 6> sqrt_info_;
};

}  // namespace superodom
