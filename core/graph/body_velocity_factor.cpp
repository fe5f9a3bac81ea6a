#include "core/graph/body_velocity_factor.h"

#include <stdexcept>

#include <Eigen/Geometry>

#include "core/graph/factor_utils.h"
#include "core/imu/so3.h"

namespace superodom {

BodyVelocityFactor::BodyVelocityFactor(const Eigen::Vector3d& v_B,
                                       const Eigen::Matrix3d& covariance)
    : v_meas_(v_B) {
  if (!v_B.allFinite()) throw std::invalid_argument("BodyVelocityFactor: velocity not finite");
  sqrt_info_ = sqrtInformation<3>(covariance, "BodyVelocityFactor");
}

bool BodyVelocityFactor::Evaluate(double const* const* parameters, double* residuals,
                                  double** jacobians) const {
  const Eigen::Map<const Eigen::Quaterniond> q(parameters[0] + 3);
  const Eigen::Map<const Eigen::Vector3d> v_W(parameters[1]);
  const Eigen::Matrix3d R_T = q.toRotationMatrix().transpose();
  const Eigen::Vector3d v_B = R_T * v_W;
  Eigen::Map<Eigen::Vector3d> r_out(residuals);
  r_out = sqrt_info_ * (v_B - v_meas_);
  if (!jacobians) return true;
  if (jacobians[0]) {
    Eigen::Map<Eigen::Matrix<double, 3, 7, Eigen::RowMajor>> out(jacobians[0]);
    out.setZero();
    // (R Exp(d))^T v = Exp(-d) R^T v ~ v_B + [v_B]x d.
    out.middleCols<3>(3) = sqrt_info_ * so3::hat(v_B);
  }
  if (jacobians[1]) {
    Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> j_out(jacobians[1]);
    j_out = sqrt_info_ * R_T;
  }
  return true;
}

}  // namespace superodom
