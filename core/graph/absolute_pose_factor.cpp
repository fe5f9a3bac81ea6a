#include "core/graph/absolute_pose_factor.h"

#include <stdexcept>

#include "core/graph/factor_utils.h"
#include "core/imu/so3.h"

namespace superodom {

AbsolutePoseFactor::AbsolutePoseFactor(const Eigen::Vector3d& p_W, const Eigen::Quaterniond& q_WB,
                                       const Eigen::Matrix<double, 6, 6>& covariance)
    : p_meas_(p_W), q_meas_(q_WB.normalized()) {
  if (!p_W.allFinite() || !q_WB.coeffs().allFinite() || q_WB.norm() < 1e-6) {
    throw std::invalid_argument("AbsolutePoseFactor: measurement not finite or zero quaternion");
  }
  sqrt_info_ = sqrtInformation<6>(covariance, "AbsolutePoseFactor");
}

bool AbsolutePoseFactor::Evaluate(double const* const* parameters, double* residuals,
                                  double** jacobians) const {
  const Eigen::Map<const Eigen::Vector3d> p(parameters[0]);
  const Eigen::Map<const Eigen::Quaterniond> q(parameters[0] + 3);
  Eigen::Matrix<double, 6, 1> r;
  r.head<3>() = p - p_meas_;
  r.tail<3>() = so3::Log(Eigen::Quaterniond(q_meas_.conjugate() * q));
  Eigen::Map<Eigen::Matrix<double, 6, 1>> r_out(residuals);
  r_out = sqrt_info_ * r;
  if (jacobians && jacobians[0]) {
    Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Identity();
    J.block<3, 3>(3, 3) = so3::JrInv(r.tail<3>());
    Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> out(jacobians[0]);
    out.leftCols<6>() = sqrt_info_ * J;
    out.col(6).setZero();
  }
  return true;
}

}  // namespace superodom
