// IMU preintegration factor between consecutive nodes i and j (paper Sec. IV-A eq. (2);
// Forster et al. 2015 eq. (45), bias handling as in VINS-Mono).
//
// Parameter blocks: pose_i[7], velocity_i[3], bias_i[6], pose_j[7], velocity_j[3], bias_j[6].
// Residual (15) = S * [r_p, r_theta, r_v, r_ba, r_bg] with, dt = t_j - t_i, g_W = (0,0,-g),
// db = b_i - b_lin (first-order bias correction of Forster eq. 44):
//   r_p     = R_i^T (p_j - p_i - v_i dt - 1/2 g_W dt^2) - alpha(b_i)
//   r_theta = Log( gamma(b_g,i)^T R_i^T R_j )
//   r_v     = R_i^T (v_j - v_i - g_W dt) - beta(b_i)
//   r_ba    = b_a,j - b_a,i,     r_bg = b_g,j - b_g,i      (bias random walk)
// S^T S = blockdiag(preintegration covariance, sigma_ba^2 dt I, sigma_bg^2 dt I)^-1.
// Jacobians are analytic, with respect to the tangent of each block (lifted convention for the
// pose, see pose_manifold.h).
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <memory>

#include "core/imu/preintegration.h"

namespace superodom {

class ImuFactor : public ceres::SizedCostFunction<15, 7, 3, 6, 7, 3, 6> {
 public:
  // gravity_W e.g. (0, 0, -9.81). The preintegration is shared (the graph may re-integrate it
  // with a new bias; call updateWhitening() afterwards).
  ImuFactor(std::shared_ptr<const ImuPreintegration> preintegration,
            const Eigen::Vector3d& gravity_W);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

  // Recomputes S from the preintegration's current covariance.
  void updateWhitening();

  const ImuPreintegration& preintegration() const { return *pre_; }
  const Eigen::Matrix<double, 15, 15>& sqrtInformation() const { return sqrt_info_; }

 private:
  std::shared_ptr<const ImuPreintegration> pre_;
  Eigen::Vector3d g_W_;
  Eigen::Matrix<double, 15, 15> sqrt_info_;
};

}  // namespace superodom
