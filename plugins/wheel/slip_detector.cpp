#include "plugins/wheel/slip_detector.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

namespace superodom::wheel {

void predictedRelativePoseJacobians(const Pose& T_W_B0, const Pose& T_W_B1, Matrix6* J0,
                                    Matrix6* J1) {
  const Pose T_B0_B1 = T_W_B0.inverse() * T_W_B1;
  // Perturbing T_W_B0 by (dp_W, dtheta): t = Exp(-dtheta) R0^T (p1 - p0 - dp_W), and
  // R = Exp(-dtheta) R0^T R1 = R_B0_B1 Exp(-R_B0_B1^T dtheta).
  J0->setZero();
  J0->block<3, 3>(0, 0) = -T_W_B0.R.transpose();
  J0->block<3, 3>(0, 3) = skew(T_B0_B1.t);
  J0->block<3, 3>(3, 3) = -T_B0_B1.R.transpose();
  // Perturbing T_W_B1: t = R0^T (p1 + dp_W - p0), R = R_B0_B1 Exp(dtheta).
  J1->setZero();
  J1->block<3, 3>(0, 0) = T_W_B0.R.transpose();
  J1->block<3, 3>(3, 3) = Eigen::Matrix3d::Identity();
}

void predictedRelativePose(const Pose& T_W_B0, const Matrix6& P0, const Pose& T_W_B1,
                           const Matrix6& P1, Pose* T_B0_B1, Matrix6* P) {
  *T_B0_B1 = T_W_B0.inverse() * T_W_B1;
  Matrix6 J0, J1;
  predictedRelativePoseJacobians(T_W_B0, T_W_B1, &J0, &J1);
  const Matrix6 S = J0 * P0 * J0.transpose() + J1 * P1 * J1.transpose();
  *P = 0.5 * (S + S.transpose());
}

Eigen::Matrix<double, 6, 1> relativePoseResidual(const Pose& a, const Pose& b) {
  Eigen::Matrix<double, 6, 1> r;
  r.head<3>() = a.t - b.t;
  r.tail<3>() = logSO3(b.R.transpose() * a.R);
  return r;
}

double mahalanobisSquared(const Pose& a, const Matrix6& P_a, const Pose& b, const Matrix6& P_b) {
  const Eigen::Matrix<double, 6, 1> r = relativePoseResidual(a, b);
  const Eigen::LLT<Matrix6> llt(P_a + P_b);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  return r.dot(llt.solve(r));
}

SlipDetector::Verdict SlipDetector::update(double d2) {
  Verdict v;
  v.d2 = d2;
  v.inconsistent = !(d2 <= config_.gate_chi2);  // NaN counts as inconsistent
  const bool was = slipping_;
  if (v.inconsistent) {
    slipping_ = true;
    consistent_run_ = 0;
  } else if (slipping_ && ++consistent_run_ >= config_.recovery_factors) {
    slipping_ = false;
    consistent_run_ = 0;
  }
  v.slipping = slipping_;
  v.changed = slipping_ != was;
  if (slipping_) {
    // At least the configured scale; more when the disagreement is larger, so that the
    // inflated factor would itself sit at the gate.
    const double needed = std::isfinite(d2) ? d2 / config_.gate_chi2 : config_.covariance_scale;
    v.inflation = std::max(config_.covariance_scale, needed);
  }
  return v;
}

}  // namespace superodom::wheel
