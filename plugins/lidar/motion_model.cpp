#include "motion_model.h"

#include <Eigen/Cholesky>

namespace superodom {
namespace lidar {

void MotionModel::start(sod_time_ns t, const Pose& T_M_B) {
  started_ = true;
  have_rate_ = false;
  t_ = t;
  T_ = T_M_B;
  v_.setZero();
  omega_.setZero();
  P_v_ = Mat3::Identity() * p_.initial_velocity_sigma * p_.initial_velocity_sigma;
}

MotionPrediction MotionModel::predict(sod_time_ns t, const ImuDelta* imu) const {
  MotionPrediction out;
  const double dt = static_cast<double>(t - t_) * 1e-9;
  const bool with_imu = imu && have_world_;
  const double q = with_imu ? p_.imu_acc_sigma : p_.cv_acc_sigma;
  const double q2 = q * q;
  Mat3 P_pp = dt * dt * P_v_ + Mat3::Identity() * (q2 * dt * dt * dt / 3.0);
  out.P_pv = dt * P_v_ + Mat3::Identity() * (q2 * dt * dt / 2.0);
  out.P_vv = P_v_ + Mat3::Identity() * (q2 * dt);
  Mat3 P_rr;
  if (with_imu) {
    const Vec3 g_M = R_W_M_.transpose() * imu->gravity_W;
    out.T_M_B.R = T_.R * imu->gamma;
    out.T_M_B.t = T_.t + v_ * dt + 0.5 * g_M * dt * dt + T_.R * imu->alpha;
    out.v_M = v_ + g_M * dt + T_.R * imu->beta;
    P_pp += T_.R * imu->cov_alpha * T_.R.transpose();
    P_rr = imu->cov_gamma;
    out.with_imu = true;
  } else {
    out.T_M_B.R = T_.R * expSO3(omega_ * dt);
    out.T_M_B.t = T_.t + v_ * dt;
    out.v_M = v_;
    const double r = p_.cv_gyro_sigma * p_.cv_gyro_sigma * dt * dt * dt / 3.0;
    P_rr = Mat3::Identity() * (have_rate_ ? r : 1.0);  // no rate yet: 1 rad
  }
  out.covariance.topLeftCorner<3, 3>() = P_pp;
  out.covariance.bottomRightCorner<3, 3>() = P_rr;
  return out;
}

void MotionModel::update(sod_time_ns t, const Pose& T_M_B, const Mat3& P_post,
                         const MotionPrediction& pred) {
  const double dt = static_cast<double>(t - t_) * 1e-9;
  const Mat3 P_pp = pred.covariance.topLeftCorner<3, 3>();
  // K = P_vp P_pp^-1 (P_vp = P_pv^T).
  const Mat3 K = P_pp.ldlt().solve(pred.P_pv).transpose();
  v_ = pred.v_M + K * (T_M_B.t - pred.T_M_B.t);
  Mat3 P = pred.P_vv - K * pred.P_pv + K * P_post * K.transpose();
  P_v_ = 0.5 * (P + P.transpose());
  if (dt > 0) {
    omega_ = logSO3(T_.R.transpose() * T_M_B.R) / dt;
    have_rate_ = true;
  }
  t_ = t;
  T_ = T_M_B;
}

void MotionModel::carry(sod_time_ns t, const MotionPrediction& pred) {
  v_ = pred.v_M;
  P_v_ = pred.P_vv;
  t_ = t;
  T_ = pred.T_M_B;
}

}  // namespace lidar
}  // namespace superodom
