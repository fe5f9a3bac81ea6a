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

void imuRelativePose(const ImuStateAtT0& x0, const ImuDelta& d, Pose* T_B0_B1, Matrix6* P,
                     Eigen::Matrix<double, 6, 15>* J_out) {
  const Eigen::Vector3d dba = x0.b_a - d.b_a_lin, dbg = x0.b_g - d.b_g_lin;
  const Eigen::Vector3d phi = d.d_gamma_d_bg * dbg;
  const Eigen::Vector3d alpha = d.alpha + d.d_alpha_d_ba * dba + d.d_alpha_d_bg * dbg;
  const Eigen::Matrix3d R0t = x0.T_W_B.R.transpose();
  const Eigen::Vector3d w = d.dt * x0.v_W + 0.5 * d.dt * d.dt * d.g_W;  // W displacement less alpha
  T_B0_B1->R = d.gamma * expSO3(phi);
  T_B0_B1->t = R0t * w + alpha;
  // State tangent at t0: [dp_W, dtheta_B, dv_W, db_a, db_g], R0 = R0_hat Exp(dtheta).
  //  R0^T w = Exp(-dtheta) R0_hat^T w ~ R0_hat^T w + [R0_hat^T w]x dtheta;
  //  gamma Exp(phi + A dbg) = gamma Exp(phi) Exp(J_r(phi) A dbg).
  Eigen::Matrix<double, 6, 15> J = Eigen::Matrix<double, 6, 15>::Zero();
  J.block<3, 3>(0, 3) = skew(R0t * w);
  J.block<3, 3>(0, 6) = d.dt * R0t;
  J.block<3, 3>(0, 9) = d.d_alpha_d_ba;
  J.block<3, 3>(0, 12) = d.d_alpha_d_bg;
  J.block<3, 3>(3, 12) = leftJacobianSO3(-phi) * d.d_gamma_d_bg;  // J_r(phi) = J_l(-phi)
  // The delta's rotation noise is a right perturbation of gamma; moved past Exp(phi).
  Matrix6 G = Matrix6::Identity();
  G.block<3, 3>(3, 3) = expSO3(phi).transpose();
  const Matrix6 S = J * x0.P * J.transpose() + G * d.cov_alpha_gamma * G.transpose();
  *P = 0.5 * (S + S.transpose());
  if (J_out) *J_out = J;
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

SlipDetector::Verdict SlipDetector::update(double d2, double d2_wheel) {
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
    // inflated factor would itself sit at the gate, and its own covariance covers the residual
    // (d2_wheel). Scaling by d2 / gate alone is not enough: d2 is small when the IMU prediction is
    // uncertain, yet a slip that lasts seconds still drags the velocity through every factor.
    const double needed = std::isfinite(d2) ? d2 / config_.gate_chi2 : config_.covariance_scale;
    const double own = std::isfinite(d2_wheel) ? d2_wheel : config_.covariance_scale;
    v.inflation = std::min(std::max({config_.covariance_scale, needed, own}),
                           std::max(config_.covariance_scale, config_.max_covariance_scale));
  }
  return v;
}

}  // namespace superodom::wheel
