// Shared helpers of the factors: whitening by the square root of the information.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <stdexcept>
#include <string>

namespace superodom {

// Returns S with S^T S = cov^-1 (S = L^-1 for cov = L L^T), so that S * r has unit covariance
// when r has covariance cov. Throws std::invalid_argument naming `who` when cov is not finite,
// not symmetric or not positive definite.
template <int N>
Eigen::Matrix<double, N, N> sqrtInformation(const Eigen::Matrix<double, N, N>& cov,
                                            const char* who) {
  if (!cov.allFinite()) throw std::invalid_argument(std::string(who) + ": covariance not finite");
  if ((cov - cov.transpose()).cwiseAbs().maxCoeff() > 1e-9 * (1.0 + cov.cwiseAbs().maxCoeff())) {
    throw std::invalid_argument(std::string(who) + ": covariance not symmetric");
  }
  const Eigen::Matrix<double, N, N> sym = 0.5 * (cov + cov.transpose());
  Eigen::LLT<Eigen::Matrix<double, N, N>> llt(sym);
  if (llt.info() != Eigen::Success || !(sym.diagonal().minCoeff() > 0.0)) {
    throw std::invalid_argument(std::string(who) + ": covariance not positive definite");
  }
  Eigen::Matrix<double, N, N> S = Eigen::Matrix<double, N, N>::Identity();
  llt.matrixL().solveInPlace(S);
  return S;
}

}  // namespace superodom
