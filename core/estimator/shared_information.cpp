#include "core/estimator/shared_information.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/imu/so3.h"

namespace superodom {

void composeJacobians(const RelativePoseEstimate& ab, const RelativePoseEstimate& bc,
                      Matrix6d* J_ab, Matrix6d* J_bc) {
  const Eigen::Matrix3d R_ab = ab.q.toRotationMatrix();
  const Eigen::Matrix3d R_bc = bc.q.toRotationMatrix();
  J_ab->setZero();
  J_ab->block<3, 3>(0, 0).setIdentity();
  // R_ab Exp(dtheta) t_bc ~ R_ab t_bc - R_ab [t_bc]x dtheta.
  J_ab->block<3, 3>(0, 3) = -R_ab * so3::hat(bc.t);
  // R_ab Exp(dtheta) R_bc = R_ab R_bc Exp(R_bc^T dtheta).
  J_ab->block<3, 3>(3, 3) = R_bc.transpose();
  J_bc->setZero();
  J_bc->block<3, 3>(0, 0) = R_ab;
  J_bc->block<3, 3>(3, 3).setIdentity();
}

RelativePoseEstimate composeRelativePoses(const RelativePoseEstimate& ab,
                                          const RelativePoseEstimate& bc) {
  Matrix6d J_ab, J_bc;
  composeJacobians(ab, bc, &J_ab, &J_bc);
  RelativePoseEstimate ac;
  ac.t = ab.t + ab.q * bc.t;
  ac.q = (ab.q * bc.q).normalized();
  ac.covariance = J_ab * ab.covariance * J_ab.transpose() + J_bc * bc.covariance * J_bc.transpose();
  ac.covariance = 0.5 * (ac.covariance + ac.covariance.transpose()).eval();
  return ac;
}

namespace {

// w in [0, 1] maximising sum_i log(w + (1 - w) lambda_i), the log det of the CI information in
// the reference-whitened basis. Concave in w, so the derivative sum_i (1 - lambda_i) /
// (w + (1 - w) lambda_i) is decreasing: bisection on its sign.
double ciOmega(const Eigen::Matrix<double, 6, 1>& lambda) {
  auto slope = [&](double w) {
    double s = 0.0;
    for (int i = 0; i < 6; ++i) s += (1.0 - lambda(i)) / (w + (1.0 - w) * lambda(i));
    return s;
  };
  if (slope(0.0) <= 0.0) return 0.0;
  if (slope(1.0) >= 0.0) return 1.0;
  double lo = 0.0, hi = 1.0;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (slope(mid) > 0.0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

SharedInformationResult discountSharedInformation(const Matrix6d& factor_cov,
                                                  const Matrix6d& reference_cov,
                                                  SharedInformationRule rule) {
  const Matrix6d Sf = 0.5 * (factor_cov + factor_cov.transpose());
  const Matrix6d Sr = 0.5 * (reference_cov + reference_cov.transpose());
  Eigen::LLT<Matrix6d> llt_r(Sr), llt_f(Sf);
  if (llt_r.info() != Eigen::Success || llt_f.info() != Eigen::Success)
    throw std::invalid_argument("discountSharedInformation: covariance not positive definite");
  const Matrix6d L = llt_r.matrixL();
  // M = L^T Omega_f L = (L_f^-1 L)^T (L_f^-1 L), formed without inverting Sigma_f.
  const Matrix6d A = llt_f.matrixL().solve(L);
  const Matrix6d M = A.transpose() * A;
  Eigen::SelfAdjointEigenSolver<Matrix6d> es(0.5 * (M + M.transpose()));
  const Eigen::Matrix<double, 6, 1> lambda = es.eigenvalues().cwiseMax(1e-300);
  SharedInformationResult out;
  out.omega = rule == SharedInformationRule::kCovarianceIntersection ? ciOmega(lambda) : 0.0;
  const double c = 1.0 - out.omega;
  Eigen::Matrix<double, 6, 1> g;
  for (int i = 0; i < 6; ++i) {
    g(i) = std::max(c * (lambda(i) - 1.0), std::min(lambda(i), 1e-4));
    out.kept_logdet += std::log(g(i)) - std::log(lambda(i));
  }
  // Sigma_out = Omega_out^-1 = L U diag(1/g) U^T L^T.
  const Matrix6d B = L * es.eigenvectors();
  out.covariance = B * g.cwiseInverse().asDiagonal() * B.transpose();
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose()).eval();
  return out;
}

}  // namespace superodom
