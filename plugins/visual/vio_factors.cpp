#include "vio_factors.h"

#include <Eigen/Eigenvalues>
#include <stdexcept>
#include <string>

namespace superodom::visual {

bool PoseManifold::Plus(const double* x, const double* delta, double* out) const {
  for (int i = 0; i < 3; ++i) out[i] = x[i] + delta[i];
  const Eigen::Map<const Eigen::Quaterniond> q(x + 3);
  Eigen::Map<Eigen::Quaterniond> qo(out + 3);
  qo = (q * expQuat<double>(Eigen::Vector3d(delta[3], delta[4], delta[5]))).normalized();
  return true;
}

bool PoseManifold::PlusJacobian(const double* x, double* jacobian) const {
  // d(q * Exp(dtheta))/d dtheta at 0 = 0.5 * q (x) [dtheta; 0] = 0.5 * L(q) [I; 0], in the
  // storage order (x, y, z, w).
  Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  J.topLeftCorner<3, 3>().setIdentity();
  const double qx = x[3], qy = x[4], qz = x[5], qw = x[6];
  Eigen::Matrix<double, 4, 3> L;
  L << qw, -qz, qy,  //
      qz, qw, -qx,   //
      -qy, qx, qw,   //
      -qx, -qy, -qz;
  J.bottomRightCorner<4, 3>() = 0.5 * L;
  return true;
}

bool PoseManifold::Minus(const double* y, const double* x, double* out) const {
  for (int i = 0; i < 3; ++i) out[i] = y[i] - x[i];
  const Eigen::Map<const Eigen::Quaterniond> qx(x + 3), qy(y + 3);
  const Eigen::Vector3d d = logQuat<double>(qx.conjugate() * qy);
  for (int i = 0; i < 3; ++i) out[3 + i] = d[i];
  return true;
}

bool PoseManifold::MinusJacobian(const double* x, double* jacobian) const {
  // Pseudo-inverse of PlusJacobian (L^T L = I for a unit quaternion): dtheta = 2 L^T dq.
  Eigen::Matrix<double, 7, 6, Eigen::RowMajor> P;
  PlusJacobian(x, P.data());
  Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  J.topLeftCorner<3, 3>().setIdentity();
  J.bottomRightCorner<3, 4>() = 4.0 * P.bottomRightCorner<4, 3>().transpose();
  return true;
}

Eigen::MatrixXd sqrtInformation(const Eigen::MatrixXd& covariance, const char* what) {
  const Eigen::MatrixXd C = 0.5 * (covariance + covariance.transpose());
  if (!C.allFinite()) throw std::invalid_argument(std::string(what) + ": covariance not finite");
  Eigen::LLT<Eigen::MatrixXd> llt(C.inverse());
  if (!(C.diagonal().minCoeff() > 0) || llt.info() != Eigen::Success)
    throw std::invalid_argument(std::string(what) + ": covariance not positive definite");
  return llt.matrixU();
}

ImuFactor::ImuFactor(const ImuDelta& d, double acc_rw, double gyro_rw) : d_(d) {
  Eigen::Matrix<double, 15, 15> C = Eigen::Matrix<double, 15, 15>::Zero();
  C.topLeftCorner<9, 9>() = d.covariance;
  // Tiny floor keeps very short intervals invertible (1e-12 ~ (1 um)^2, (1 urad)^2).
  C.topLeftCorner<9, 9>().diagonal().array() += 1e-12;
  // Bias random walk over dt: sigma^2 = rw^2 * dt (continuous-time density to discrete).
  C.block<3, 3>(9, 9) = Eigen::Matrix3d::Identity() * acc_rw * acc_rw * std::max(d.dt, 1e-3);
  C.block<3, 3>(12, 12) = Eigen::Matrix3d::Identity() * gyro_rw * gyro_rw * std::max(d.dt, 1e-3);
  sqrt_info_ = sqrtInformation(C, "ImuFactor");
}

PosePriorFactor::PosePriorFactor(const Eigen::Vector3d& p, const Eigen::Quaterniond& q,
                                 const Eigen::Matrix<double, 6, 6>& covariance)
    : p_(p), q_(q.normalized()) {
  sqrt_info_ = sqrtInformation(covariance, "PosePriorFactor");
}

VelocityBiasPriorFactor::VelocityBiasPriorFactor(const Eigen::Matrix<double, 9, 1>& vb0,
                                                 const Eigen::Matrix<double, 9, 9>& covariance)
    : vb0_(vb0) {
  sqrt_info_ = sqrtInformation(covariance, "VelocityBiasPriorFactor");
}

Eigen::Matrix<double, 6, 12> relativePoseJacobian(const Eigen::Vector3d& p_i,
                                                  const Eigen::Quaterniond& q_i,
                                                  const Eigen::Vector3d& p_j,
                                                  const Eigen::Quaterniond& q_j) {
  // p_ij = R_i^T (p_j - p_i), R_ij = R_i^T R_j. With p_i + dp_i, R_i Exp(dth_i), ...:
  //   dp_ij  = -R_i^T dp_i + [p_ij]x dth_i + R_i^T dp_j
  //   dth_ij = -R_ij^T dth_i + dth_j
  const Eigen::Matrix3d Ri = q_i.toRotationMatrix();
  const Eigen::Matrix3d Rij = Ri.transpose() * q_j.toRotationMatrix();
  const Eigen::Vector3d p_ij = Ri.transpose() * (p_j - p_i);
  Eigen::Matrix<double, 6, 12> J = Eigen::Matrix<double, 6, 12>::Zero();
  J.block<3, 3>(0, 0) = -Ri.transpose();
  J.block<3, 3>(0, 3) = skew<double>(p_ij);
  J.block<3, 3>(0, 6) = Ri.transpose();
  J.block<3, 3>(3, 3) = -Rij.transpose();
  J.block<3, 3>(3, 9).setIdentity();
  return J;
}

}  // namespace superodom::visual
