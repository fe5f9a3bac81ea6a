// Absolute position factors: the position of a body point (e.g. a GNSS antenna at lever_B) in W,
// or in the local ENU frame E through an extra parameter block T_E_W = (yaw, t_E x, y, z).
//
//   AbsolutePositionFactor    (pose[7]):           r = S (p_W + R_WB lever_B - p_meas_W)
//   AbsolutePositionEnuFactor (pose[7], T_E_W[4]):  r = S (Rz(yaw) (p_W + R_WB lever_B) + t_E -
//                                                         p_meas_E)
// W and E are both gravity-aligned, so T_E_W has only yaw and translation (4 DoF).
// cov is the 3x3 position covariance [m^2]; S^T S = cov^-1.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

namespace superodom {

class AbsolutePositionFactor : public ceres::SizedCostFunction<3, 7> {
 public:
  AbsolutePositionFactor(const Eigen::Vector3d& p_meas_W, const Eigen::Vector3d& lever_B,
                         const Eigen::Matrix3d& covariance);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Vector3d p_meas_, lever_;
  Eigen::Matrix3d sqrt_info_;
};

class AbsolutePositionEnuFactor : public ceres::SizedCostFunction<3, 7, 4> {
 public:
  AbsolutePositionEnuFactor(const Eigen::Vector3d& p_meas_E, const Eigen::Vector3d& lever_B,
                            const Eigen::Matrix3d& covariance);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Vector3d p_meas_, lever_;
  Eigen::Matrix3d sqrt_info_;
};

}  // namespace superodom
