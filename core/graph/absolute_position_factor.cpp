#include "core/graph/absolute_position_factor.h"

#include <cmath>
#include <stdexcept>

#include <Eigen/Geometry>

#include "core/graph/factor_utils.h"
#include "core/imu/so3.h"

namespace superodom {

namespace {
void checkMeasurement(const Eigen::Vector3d& p, const Eigen::Vector3d& lever, const char* who) {
  if (!p.allFinite() || !lever.allFinite()) {
    throw std::invalid_argument(std::string(who) + ": measurement or lever arm not finite");
  }
}
}  // namespace

AbsolutePositionFactor::AbsolutePositionFactor(const Eigen::Vector3d& p_meas_W,
                                               const Eigen::Vector3d& lever_B,
                                               const Eigen::Matrix3d& covariance)
    : p_meas_(p_meas_W), lever_(lever_B) {
  checkMeasurement(p_meas_W, lever_B, "AbsolutePositionFactor");
  sqrt_info_ = sqrtInformation<3>(covariance, "AbsolutePositionFactor");
}

bool AbsolutePositionFactor::Evaluate(double const* const* parameters, double* residuals,
                                      double** jacobians) const {
  const Eigen::Map<const Eigen::Vector3d> p(parameters[0]);
  const Eigen::Map<const Eigen::Quaterniond> q(parameters[0] + 3);
  const Eigen::Matrix3d R = q.toRotationMatrix();
  Eigen::Map<Eigen::Vector3d> r_out(residuals);
  r_out = sqrt_info_ * (p + R * lever_ - p_meas_);
  if (jacobians && jacobians[0]) {
    Eigen::Map<Eigen::Matrix<double, 3, 7, Eigen::RowMajor>> out(jacobians[0]);
    out.leftCols<3>() = sqrt_info_;
    // R Exp(d) l ~ R l + R [d]x l = R l - R [l]x d.
    out.middleCols<3>(3) = -sqrt_info_ * R * so3::hat(lever_);
    out.col(6).setZero();
  }
  return true;
}

AbsolutePositionEnuFactor::AbsolutePositionEnuFactor(const Eigen::Vector3d& p_meas_E,
                                                     const Eigen::Vector3d& lever_B,
                                                     const Eigen::Matrix3d& covariance)
    : p_meas_(p_meas_E), lever_(lever_B) {
  checkMeasurement(p_meas_E, lever_B, "AbsolutePositionEnuFactor");
  sqrt_info_ = sqrtInformation<3>(covariance, "AbsolutePositionEnuFactor");
}

bool AbsolutePositionEnuFactor::Evaluate(double const* const* parameters, double* residuals,
                                         double** jacobians) const {
  const Eigen::Map<const Eigen::Vector3d> p(parameters[0]);
  const Eigen::Map<const Eigen::Quaterniond> q(parameters[0] + 3);
  const double yaw = parameters[1][0];
  const Eigen::Map<const Eigen::Vector3d> t_E(parameters[1] + 1);
  const Eigen::Matrix3d R = q.toRotationMatrix();
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d x_W = p + R * lever_;
  Eigen::Map<Eigen::Vector3d> r_out(residuals);
  r_out = sqrt_info_ * (Rz * x_W + t_E - p_meas_);
  if (!jacobians) return true;
  if (jacobians[0]) {
    Eigen::Map<Eigen::Matrix<double, 3, 7, Eigen::RowMajor>> out(jacobians[0]);
    out.leftCols<3>() = sqrt_info_ * Rz;
    out.middleCols<3>(3) = -sqrt_info_ * Rz * R * so3::hat(lever_);
    out.col(6).setZero();
  }
  if (jacobians[1]) {
    Eigen::Map<Eigen::Matrix<double, 3, 4, Eigen::RowMajor>> out(jacobians[1]);
    // d(Rz(yaw) x)/d yaw = e_z x (Rz x).
    out.col(0) = sqrt_info_ * Eigen::Vector3d::UnitZ().cross(Rz * x_W);
    out.rightCols<3>() = sqrt_info_;
  }
  return true;
}

}  // namespace superodom
