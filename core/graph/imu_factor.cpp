#include "core/graph/imu_factor.h"

#include <stdexcept>

#include "core/graph/factor_utils.h"
#include "core/graph/pose_manifold.h"
#include "core/imu/so3.h"

namespace superodom {

ImuFactor::ImuFactor(std::shared_ptr<const ImuPreintegration> preintegration,
                     const Eigen::Vector3d& gravity_W)
    : pre_(std::move(preintegration)), g_W_(gravity_W) {
  if (!pre_) throw std::invalid_argument("ImuFactor: null preintegration");
  if (!(pre_->deltaTime() > 0.0)) {
    throw std::invalid_argument("ImuFactor: preintegration spans no time (no samples integrated)");
  }
  updateWhitening();
}

void ImuFactor::updateWhitening() {
  const double dt = pre_->deltaTime();
  Eigen::Matrix<double, 15, 15> cov = Eigen::Matrix<double, 15, 15>::Zero();
  cov.topLeftCorner<9, 9>() = pre_->covariance();
  const ImuNoise& n = pre_->noise();
  cov.block<3, 3>(9, 9).diagonal().setConstant(n.acc_random_walk * n.acc_random_walk * dt);
  cov.block<3, 3>(12, 12).diagonal().setConstant(n.gyro_random_walk * n.gyro_random_walk * dt);
  // A floor far below any real sensor keeps S finite for zero-noise configurations.
  cov.diagonal().array() += 1e-18;
  sqrt_info_ = superodom::sqrtInformation<15>(cov, "ImuFactor");
}

bool ImuFactor::Evaluate(double const* const* parameters, double* residuals,
                         double** jacobians) const {
  using so3::hat;
  const Eigen::Map<const Eigen::Vector3d> p_i(parameters[0]);
  const Eigen::Map<const Eigen::Quaterniond> q_i(parameters[0] + 3);
  const Eigen::Map<const Eigen::Vector3d> v_i(parameters[1]);
  const Eigen::Map<const Eigen::Vector3d> ba_i(parameters[2]), bg_i(parameters[2] + 3);
  const Eigen::Map<const Eigen::Vector3d> p_j(parameters[3]);
  const Eigen::Map<const Eigen::Quaterniond> q_j(parameters[3] + 3);
  const Eigen::Map<const Eigen::Vector3d> v_j(parameters[4]);
  const Eigen::Map<const Eigen::Vector3d> ba_j(parameters[5]), bg_j(parameters[5] + 3);

  const ImuPreintegration& pre = *pre_;
  const double dt = pre.deltaTime();
  const Eigen::Vector3d dbg = bg_i - pre.biasG();
  const Eigen::Vector3d dbg_theta = pre.dGammaDbg() * dbg;
  const Eigen::Quaterniond gamma_c = pre.gamma() * so3::expQuat(dbg_theta);
  const Eigen::Matrix3d R_i_T = q_i.toRotationMatrix().transpose();
  const Eigen::Vector3d dp_W = p_j - p_i - v_i * dt - 0.5 * g_W_ * dt * dt;
  const Eigen::Vector3d dv_W = v_j - v_i - g_W_ * dt;
  const Eigen::Quaterniond q_err = gamma_c.conjugate() * (q_i.conjugate() * q_j);

  Eigen::Matrix<double, 15, 1> r;
  r.segment<3>(0) = R_i_T * dp_W - pre.correctedAlpha(ba_i, bg_i);
  r.segment<3>(3) = so3::Log(q_err);
  r.segment<3>(6) = R_i_T * dv_W - pre.correctedBeta(ba_i, bg_i);
  r.segment<3>(9) = ba_j - ba_i;
  r.segment<3>(12) = bg_j - bg_i;
  Eigen::Map<Eigen::Matrix<double, 15, 1>> r_out(residuals);
  r_out = sqrt_info_ * r;
  if (!jacobians) return true;

  const Eigen::Matrix3d Jr_inv = so3::JrInv(r.segment<3>(3));
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  using J7 = Eigen::Matrix<double, 15, 7, Eigen::RowMajor>;
  using J3 = Eigen::Matrix<double, 15, 3, Eigen::RowMajor>;
  using J6 = Eigen::Matrix<double, 15, 6, Eigen::RowMajor>;
  if (jacobians[0]) {  // pose_i: [dp_i, dtheta_i]
    Eigen::Matrix<double, 15, 6> J = Eigen::Matrix<double, 15, 6>::Zero();
    J.block<3, 3>(0, 0) = -R_i_T;
    J.block<3, 3>(0, 3) = hat(Eigen::Vector3d(R_i_T * dp_W));
    // R_i Exp(d): E = gamma_c^T Exp(-d) R_i^T R_j = E Exp(-(R_j^T R_i) d).
    J.block<3, 3>(3, 3) = -Jr_inv * (q_j.toRotationMatrix().transpose() * R_i_T.transpose());
    J.block<3, 3>(6, 3) = hat(Eigen::Vector3d(R_i_T * dv_W));
    Eigen::Map<J7> out(jacobians[0]);
    out.leftCols<6>() = sqrt_info_ * J;
    out.col(6).setZero();
  }
  if (jacobians[1]) {  // v_i
    Eigen::Matrix<double, 15, 3> J = Eigen::Matrix<double, 15, 3>::Zero();
    J.block<3, 3>(0, 0) = -R_i_T * dt;
    J.block<3, 3>(6, 0) = -R_i_T;
    Eigen::Map<J3> j_out(jacobians[1]);
    j_out = sqrt_info_ * J;
  }
  if (jacobians[2]) {  // bias_i = (b_a, b_g)
    Eigen::Matrix<double, 15, 6> J = Eigen::Matrix<double, 15, 6>::Zero();
    J.block<3, 3>(0, 0) = -pre.dAlphaDba();
    J.block<3, 3>(0, 3) = -pre.dAlphaDbg();
    // gamma_c(bg + d) = gamma_c Exp(Jr(Jg dbg) Jg d): E' = Exp(-.) E = E Exp(-E^T Jr Jg d).
    J.block<3, 3>(3, 3) =
        -Jr_inv * q_err.toRotationMatrix().transpose() * so3::Jr(dbg_theta) * pre.dGammaDbg();
    J.block<3, 3>(6, 0) = -pre.dBetaDba();
    J.block<3, 3>(6, 3) = -pre.dBetaDbg();
    J.block<3, 3>(9, 0) = -I;
    J.block<3, 3>(12, 3) = -I;
    Eigen::Map<J6> j_out(jacobians[2]);
    j_out = sqrt_info_ * J;
  }
  if (jacobians[3]) {  // pose_j
    Eigen::Matrix<double, 15, 6> J = Eigen::Matrix<double, 15, 6>::Zero();
    J.block<3, 3>(0, 0) = R_i_T;
    J.block<3, 3>(3, 3) = Jr_inv;
    Eigen::Map<J7> out(jacobians[3]);
    out.leftCols<6>() = sqrt_info_ * J;
    out.col(6).setZero();
  }
  if (jacobians[4]) {  // v_j
    Eigen::Matrix<double, 15, 3> J = Eigen::Matrix<double, 15, 3>::Zero();
    J.block<3, 3>(6, 0) = R_i_T;
    Eigen::Map<J3> j_out(jacobians[4]);
    j_out = sqrt_info_ * J;
  }
  if (jacobians[5]) {  // bias_j
    Eigen::Matrix<double, 15, 6> J = Eigen::Matrix<double, 15, 6>::Zero();
    J.block<3, 3>(9, 0) = I;
    J.block<3, 3>(12, 3) = I;
    Eigen::Map<J6> j_out(jacobians[5]);
    j_out = sqrt_info_ * J;
  }
  return true;
}

}  // namespace superodom
