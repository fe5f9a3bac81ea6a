#include "plugins/gps/gnss_position_model.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

namespace superodom::gps {

Eigen::Matrix3d fixCovariance(const sod_gnss_fix& fix, const GnssCovarianceConfig& config,
                              std::string* source) {
  Eigen::Matrix3d P =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(fix.position_covariance);
  std::string why;
  if (fix.covariance_type == SOD_GNSS_COV_UNKNOWN) {
    why = "covariance type unknown";
  } else if (!P.allFinite()) {
    why = "non-finite covariance";
  } else if (P.isZero(0.0)) {
    why = "all-zero covariance";
  } else {
    if (fix.covariance_type == SOD_GNSS_COV_DIAGONAL_KNOWN)
      P = Eigen::Matrix3d(P.diagonal().asDiagonal());
    // Into a temporary: P = 0.5 (P + P^T) assigned in place reads coefficients it has already
    // overwritten (Eigen aliasing), and the result is not symmetric.
    const Eigen::Matrix3d P_sym = 0.5 * (P + P.transpose());
    P = P_sym;
    if (Eigen::LLT<Eigen::Matrix3d>(P).info() != Eigen::Success)
      why = "covariance not positive definite";
  }
  if (!why.empty()) {
    const double h = config.unknown_sigma_horizontal_m, v = config.unknown_sigma_vertical_m;
    P = Eigen::Vector3d(h * h, h * h, v * v).asDiagonal();
  }
  // Raise each axis to the floor; adding a non-negative diagonal keeps P positive definite.
  const double floor2 = config.min_sigma_m * config.min_sigma_m;
  for (int i = 0; i < 3; ++i) P(i, i) = std::max(P(i, i), floor2);
  P(2, 2) = std::max(P(2, 2), config.min_sigma_vertical_m * config.min_sigma_vertical_m);
  if (source) *source = why.empty() ? "message" : why;
  return P;
}

bool JumpCheck::accept(double t_s, const Eigen::Vector3d& p_E, const Eigen::Matrix3d& P,
                       double* distance, double* allowed) {
  *distance = 0.0;
  *allowed = 0.0;
  if (config_.max_speed_mps > 0.0 && have_) {
    const double dt = std::abs(t_s - t_prev_);
    *distance = (p_E - p_prev_).head<2>().norm();
    *allowed = config_.max_speed_mps * dt +
               config_.margin_sigmas * std::sqrt(P.topLeftCorner<2, 2>().trace() +
                                                 P_prev_.topLeftCorner<2, 2>().trace());
    if (*distance > *allowed && ++rejected_run_ <= config_.max_consecutive) return false;
  }
  rejected_run_ = 0;
  have_ = true;
  t_prev_ = t_s;
  p_prev_ = p_E;
  P_prev_ = P;
  return true;
}

}  // namespace superodom::gps
