#include "core/graph/gauge_anchor_factor.h"

#include <cmath>
#include <stdexcept>

#include "core/imu/so3.h"

namespace superodom {

GaugeAnchorFactor::GaugeAnchorFactor(const Eigen::Vector3d& p_W, const Eigen::Quaterniond& q_WB,
                                     double sigma_position, double sigma_yaw)
    : p_a_(p_W), q_a_(q_WB.normalized()) {
  if (!p_W.allFinite() || !q_WB.coeffs().allFinite() || q_WB.norm() < 1e-6) {
    throw std::invalid_argument("GaugeAnchorFactor: anchor pose not finite or zero quaternion");
  }
  if (!(sigma_position > 0.0) || !(sigma_yaw > 0.0) || !std::isfinite(sigma_position) ||
      !std::isfinite(sigma_yaw)) {
    throw std::invalid_argument("GaugeAnchorFactor: sigmas must be finite and > 0");
  }
  z_in_anchor_ = Eigen::Vector3d::UnitZ().transpose() * q_a_.toRotationMatrix();
  inv_sigma_p_ = 1.0 / sigma_position;
  inv_sigma_yaw_ = 1.0 / sigma_yaw;
}

bool GaugeAnchorFactor::Evaluate(double const* const* parameters, double* residuals,
                                 double** jacobians) const {
  const Eigen::Map<const Eigen::Vector3d> p(parameters[0]);
  const Eigen::Map<const Eigen::Quaterniond> q(parameters[0] + 3);
  const Eigen::Vector3d phi = so3::Log(Eigen::Quaterniond(q_a_.conjugate() * q));
  Eigen::Map<Eigen::Vector4d> r(residuals);
  r.head<3>() = inv_sigma_p_ * (p - p_a_);
  r(3) = inv_sigma_yaw_ * z_in_anchor_.dot(phi);
  if (jacobians && jacobians[0]) {
    // Lifted convention (pose_manifold.h): columns 0..5 = d r / d[dp_W, dtheta_B], column 6 = 0.
    // d phi / d dtheta = Jr^-1(phi) for q = q_hat Exp(dtheta).
    Eigen::Map<Eigen::Matrix<double, 4, 7, Eigen::RowMajor>> J(jacobians[0]);
    J.setZero();
    J.block<3, 3>(0, 0) = inv_sigma_p_ * Eigen::Matrix3d::Identity();
    J.block<1, 3>(3, 3) = inv_sigma_yaw_ * z_in_anchor_ * so3::JrInv(phi);
  }
  return true;
}

}  // namespace superodom
