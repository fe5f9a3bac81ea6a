#include "vio_factors.h"

#include <Eigen/Eigenvalues>
#include <cmath>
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

ceres::CostFunction* ReprojectionFactor::create(const Eigen::Vector2d& m_a,
                                                const Eigen::Vector2d& m_k,
                                                const Eigen::Isometry3d& T_B_Ca,
                                                const Eigen::Isometry3d& T_B_Ck, double sqrt_info) {
  return new ReprojectionCost(m_a, m_k, T_B_Ca, T_B_Ck, sqrt_info);
}

ReprojectionCost::ReprojectionCost(const Eigen::Vector2d& m_a, const Eigen::Vector2d& m_k,
                                   const Eigen::Isometry3d& T_B_Ca, const Eigen::Isometry3d& T_B_Ck,
                                   double sqrt_info)
    : ray_a_B_(T_B_Ca.linear() * Eigen::Vector3d(m_a.x(), m_a.y(), 1.0)),
      t_B_Ca_(T_B_Ca.translation()),
      R_Ck_B_(T_B_Ck.linear().transpose()),
      t_B_Ck_(T_B_Ck.translation()),
      m_k_(m_k),
      w_(sqrt_info) {}

bool ReprojectionCost::evaluateTangent(double const* const* x, double* r,
                                       Eigen::Matrix<double, 2, 6>* J_a,
                                       Eigen::Matrix<double, 2, 6>* J_k,
                                       Eigen::Vector2d* J_rho) const {
  const Eigen::Map<const Eigen::Vector3d> p_a(x[0]), p_k(x[1]);
  const Eigen::Map<const Eigen::Quaterniond> q_a(x[0] + 3), q_k(x[1] + 3);
  const double rho = x[2][0];
  if (!(std::abs(rho) > 1e-12)) return false;
  const Eigen::Matrix3d R_a = q_a.toRotationMatrix(), R_k = q_k.toRotationMatrix();
  const Eigen::Vector3d f = ray_a_B_ / rho + t_B_Ca_;  // landmark in B_a [m]
  const Eigen::Vector3d p_W = R_a * f + p_a;
  const Eigen::Vector3d p_Bk = R_k.transpose() * (p_W - p_k);
  const Eigen::Vector3d p_Ck = R_Ck_B_ * (p_Bk - t_B_Ck_);
  if (!(std::abs(p_Ck.z()) > 1e-9)) return false;
  const double iz = 1.0 / p_Ck.z();
  r[0] = w_ * (p_Ck.x() * iz - m_k_.x());
  r[1] = w_ * (p_Ck.y() * iz - m_k_.y());
  if (!J_a && !J_k && !J_rho) return true;
  Eigen::Matrix<double, 2, 3> Jpi;
  Jpi << iz, 0, -p_Ck.x() * iz * iz, 0, iz, -p_Ck.y() * iz * iz;
  Jpi *= w_;
  const Eigen::Matrix<double, 2, 3> A = Jpi * R_Ck_B_;         // d r / d p_Bk
  const Eigen::Matrix<double, 2, 3> AW = A * R_k.transpose();  // d r / d p_W
  if (J_a) {
    J_a->leftCols<3>() = AW;
    J_a->rightCols<3>() = -AW * R_a * skew<double>(f);
  }
  if (J_k) {
    J_k->leftCols<3>() = -AW;
    J_k->rightCols<3>() = A * skew<double>(p_Bk);
  }
  if (J_rho) *J_rho = -AW * (R_a * ray_a_B_) / (rho * rho);
  return true;
}

bool ReprojectionCost::Evaluate(double const* const* x, double* residuals,
                                double** jacobians) const {
  if (!jacobians) return evaluateTangent(x, residuals, nullptr, nullptr, nullptr);
  Eigen::Matrix<double, 2, 6> Ja, Jk;
  Eigen::Vector2d Jr;
  if (!evaluateTangent(x, residuals, &Ja, &Jk, &Jr)) return false;
  // Lift to the ambient parameters: J_theta * 4 P_q^T with P_q = 0.5 L(q)[I; 0] (PlusJacobian).
  const auto lift = [](const double* pose, const Eigen::Matrix<double, 2, 6>& Jt, double* out) {
    const double qx = pose[3], qy = pose[4], qz = pose[5], qw = pose[6];
    Eigen::Matrix<double, 4, 3> L;
    L << qw, -qz, qy,  //
        qz, qw, -qx,   //
        -qy, qx, qw,   //
        -qx, -qy, -qz;
    Eigen::Map<Eigen::Matrix<double, 2, 7, Eigen::RowMajor>> J(out);
    J.leftCols<3>() = Jt.leftCols<3>();
    J.rightCols<4>() = 2.0 * Jt.rightCols<3>() * L.transpose();
  };
  if (jacobians[0]) lift(x[0], Ja, jacobians[0]);
  if (jacobians[1]) lift(x[1], Jk, jacobians[1]);
  if (jacobians[2]) {
    jacobians[2][0] = Jr(0);
    jacobians[2][1] = Jr(1);
  }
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
