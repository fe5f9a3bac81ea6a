// Absolute pose factor: a measured T_W_B (e.g. a map-based localiser) on one node.
// Parameter block: pose[7]. Residual (6) = S * [p - p_meas, Log(q_meas^-1 q)], cov 6x6 over
// [dp_W, dtheta_B] (SDK order, right perturbation).
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace superodom {

class AbsolutePoseFactor : public ceres::SizedCostFunction<6, 7> {
 public:
  AbsolutePoseFactor(const Eigen::Vector3d& p_W, const Eigen::Quaterniond& q_WB,
                     const Eigen::Matrix<double, 6, 6>& covariance);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Vector3d p_meas_;
  Eigen::Quaterniond q_meas_;
  Eigen::Matrix<double, 6, 6> sqrt_info_;
};

}  // namespace superodom
