#include "core/ros1/ros_covariance.h"

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace superodom::ros1 {
namespace {

using Mat15 = Eigen::Matrix<double, 15, 15, Eigen::RowMajor>;
using Mat6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
using Mat6x15 = Eigen::Matrix<double, 6, 15>;

Eigen::Matrix3d rotationOf(const double q[4]) {
  return Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix();
}

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

void store(const Mat6& m, double out36[36]) {
  // Symmetrised: J P J^T is symmetric up to rounding, and consumers (rviz, robot_localization)
  // expect an exactly symmetric matrix.
  Eigen::Map<Mat6> out(out36);
  out = 0.5 * (m + m.transpose());
}

}  // namespace

void poseCovarianceToRos(const double cov15[225], const double q_WB[4], double out36[36]) {
  const Eigen::Map<const Mat15> P(cov15);
  Mat6x15 J = Mat6x15::Zero();
  J.block<3, 3>(0, 0).setIdentity();       // dp_W
  J.block<3, 3>(3, 3) = rotationOf(q_WB);  // dphi_W = R dtheta_B
  store(J * P * J.transpose(), out36);
}

void twistCovarianceToRos(const double cov15[225], const double q_WB[4], const double v_W[3],
                          double gyro_white_variance, double out36[36]) {
  const Eigen::Map<const Mat15> P(cov15);
  const Eigen::Matrix3d R = rotationOf(q_WB);
  const Eigen::Vector3d v_B = R.transpose() * Eigen::Vector3d(v_W[0], v_W[1], v_W[2]);
  Mat6x15 J = Mat6x15::Zero();
  J.block<3, 3>(0, 3) = skew(v_B);                      // dtheta_B
  J.block<3, 3>(0, 6) = R.transpose();                  // dv_W
  J.block<3, 3>(3, 12) = -Eigen::Matrix3d::Identity();  // db_g
  Mat6 S = J * P * J.transpose();
  S.block<3, 3>(3, 3).diagonal().array() += gyro_white_variance;
  store(S, out36);
}

}  // namespace superodom::ros1
