#include "core/graph/relative_pose_factor.h"

#include <stdexcept>

#include "core/graph/factor_utils.h"
#include "core/imu/so3.h"

namespace superodom {

RelativePoseFactor::RelativePoseFactor(const Eigen::Vector3d& t_B0_B1,
                                       const Eigen::Quaterniond& q_B0_B1,
                                       const Eigen::Matrix<double, 6, 6>& covariance)
    : t_meas_(t_B0_B1), q_meas_(q_B0_B1.normalized()) {
  if (!t_B0_B1.allFinite() || !q_B0_B1.coeffs().allFinite() || q_B0_B1.norm() < 1e-6) {
    throw std::invalid_argument("RelativePoseFactor: measurement not finite or zero quaternion");
  }
  sqrt_info_ = sqrtInformation<6>(covariance, "RelativePoseFactor");
}

bool RelativePoseFactor::Evaluate(double const* const* parameters, double* residuals,
                                  double** jacobians) const {
  const Eigen::Map<const Eigen::Vector3d> p0(parameters[0]), p1(parameters[1]);
  const Eigen::Map<const Eigen::Quaterniond> q0(parameters[0] + 3), q1(parameters[1] + 3);
  const Eigen::Matrix3d R0_T = q0.toRotationMatrix().transpose();
  const Eigen::Vector3d d_B0 = R0_T * (p1 - p0);
  Eigen::Matrix<double, 6, 1> r;
  r.head<3>() = d_B0 - t_meas_;
  r.tail<3>() = so3::Log(Eigen::Quaterniond(q_meas_.conjugate() * (q0.conjugate() * q1)));
  Eigen::Map<Eigen::Matrix<double, 6, 1>> r_out(residuals);
  r_out = sqrt_info_ * r;
  if (!jacobians) return true;
  const Eigen::Matrix3d Jr_inv = so3::JrInv(r.tail<3>());
  using J7 = Eigen::Matrix<double, 6, 7, Eigen::RowMajor>;
  if (jacobians[0]) {
    Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
    J.block<3, 3>(0, 0) = -R0_T;
    J.block<3, 3>(0, 3) = so3::hat(d_B0);
    J.block<3, 3>(3, 3) = -Jr_inv * (q1.toRotationMatrix().transpose() * R0_T.transpose());
    Eigen::Map<J7> out(jacobians[0]);
    out.leftCols<6>() = sqrt_info_ * J;
    out.col(6).setZero();
  }
  if (jacobians[1]) {
    Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
    J.block<3, 3>(0, 0) = R0_T;
    J.block<3, 3>(3, 3) = Jr_inv;
    Eigen::Map<J7> out(jacobians[1]);
    out.leftCols<6>() = sqrt_info_ * J;
    out.col(6).setZero();
  }
  return true;
}

}  // namespace superodom
