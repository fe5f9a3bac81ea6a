#include "core/graph/pose_manifold.h"

#include "core/imu/so3.h"

namespace superodom {

bool PoseManifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  Eigen::Map<Eigen::Vector3d> p_out(x_plus_delta);
  Eigen::Map<Eigen::Quaterniond> q_out(x_plus_delta + 3);
  p_out = posePosition(x) + Eigen::Map<const Eigen::Vector3d>(delta);
  q_out = (poseRotation(x) *
           so3::expQuat(Eigen::Vector3d(Eigen::Map<const Eigen::Vector3d>(delta + 3))))
              .normalized();
  return true;
}

bool PoseManifold::PlusJacobian(const double* /*x*/, double* jacobian) const {
  // Lifted convention (see header): [I6; 0] row-major 7x6.
  Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  J.topRows<6>().setIdentity();
  return true;
}

bool PoseManifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  Eigen::Map<Eigen::Matrix<double, 6, 1>> d(y_minus_x);
  d.head<3>() = posePosition(y) - posePosition(x);
  d.tail<3>() = so3::Log(Eigen::Quaterniond(poseRotation(x).conjugate() * poseRotation(y)));
  return true;
}

bool PoseManifold::MinusJacobian(const double* /*x*/, double* jacobian) const {
  // Consistent with the lifted PlusJacobian: MinusJacobian * PlusJacobian = I6.
  Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  J.leftCols<6>().setIdentity();
  return true;
}

}  // namespace superodom
