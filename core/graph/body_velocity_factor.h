// Body-frame velocity factor (wheel odometry, radar Doppler): v_B = R_WB^T v_W.
// Parameter blocks: pose[7], velocity[3]. Residual (3) = S (R_WB^T v_W - v_meas_B), cov 3x3
// [m^2/s^2]; S^T S = cov^-1.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

namespace superodom {

class BodyVelocityFactor : public ceres::SizedCostFunction<3, 7, 3> {
 public:
  BodyVelocityFactor(const Eigen::Vector3d& v_B, const Eigen::Matrix3d& covariance);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Vector3d v_meas_;
  Eigen::Matrix3d sqrt_info_;
};

}  // namespace superodom
