// The engine's own motion model: the prior of the scan matching when the host's IMU prediction
// is no better (params.motion_prior "engine", README "Motion prior").
//
// State after scan k: the registered body pose T_M_B_k, the body velocity v_M_k [m/s] and its
// covariance P_v (3x3, over v_M). With an IMU delta (alpha, beta, gamma) over [t_k, t_k+1]
// (Forster et al. 2015, sod_imu_delta; gravity g_M in the map frame) the prediction is
//   R_k+1 = R_k gamma,  p_k+1 = p_k + v_k dt + 1/2 g_M dt^2 + R_k alpha,
//   v_k+1 = v_k + g_M dt + R_k beta;
// without one (no IMU, or the map frame's gravity not known yet) it is constant velocity: the
// velocity and the angular rate of the last registrations held. The covariance of [p, v] grows by
// P_v over dt plus white acceleration of density q (integrated twice: q^2 dt^3/3, q^2 dt^2/2,
// q^2 dt; Bar-Shalom et al. 2001, 6.2.2), q = imu_acc_sigma with the IMU (its unmodelled part:
// held bias, tilt error g*dtheta) or cv_acc_sigma without (the whole acceleration).
//
// After the registration, the posterior position p+ (covariance P+) updates the velocity by
// conditioning the joint Gaussian of [p, v] on it:
//   v+ = v- + P_vp P_pp^-1 (p+ - p-),  P_v+ = P_vv - P_vp P_pp^-1 P_pv + K P+ K^T,
// so a direction the scan does not observe (p+ = p-, P+ = P_pp) keeps the IMU-integrated
// velocity, and a well-observed one follows the registrations. Frames: M the odometry map
// frame, B the body (IMU).
#pragma once

#include "se3.h"

#include <superodom/plugin_abi.h>

namespace superodom {
namespace lidar {

struct MotionModelParams {
  double imu_acc_sigma = 0.05;  // [m/s^2/sqrt(Hz)] unmodelled acceleration with the IMU
  double cv_acc_sigma = 2.0;    // [m/s^2/sqrt(Hz)] acceleration at constant velocity
  double cv_gyro_sigma = 1.0;   // [rad/s/sqrt(Hz)] angular acceleration at constant velocity
  double initial_velocity_sigma = 1.0;  // [m/s] before two registrations
};

// The IMU delta between two scans in the body frame at the first (sod_imu_delta's meaning).
struct ImuDelta {
  Vec3 alpha = Vec3::Zero(), beta = Vec3::Zero();
  Mat3 gamma = Mat3::Identity();
  Mat3 cov_alpha = Mat3::Zero(), cov_gamma = Mat3::Zero();
  Vec3 gravity_W = Vec3(0, 0, -9.81);
};

struct MotionPrediction {
  Pose T_M_B;
  Mat6 covariance = Mat6::Zero();  // over [dp_M, dtheta_B]
  Mat3 P_pv = Mat3::Zero(), P_vv = Mat3::Zero();
  Vec3 v_M = Vec3::Zero();
  bool with_imu = false;
};

class MotionModel {
 public:
  explicit MotionModel(const MotionModelParams& p) : p_(p) {}

  bool started() const { return started_; }
  // The map frame's attitude in the host's world frame (from a scan with both a registered pose
  // and an IMU prediction): gravity in M is R_W_M^T g_W.
  void setWorldAttitude(const Mat3& R_W_M) {
    R_W_M_ = R_W_M;
    have_world_ = true;
  }
  bool hasWorldAttitude() const { return have_world_; }

  // The first registered pose (velocity unknown).
  void start(sod_time_ns t, const Pose& T_M_B);
  // The prediction at t (> the last update's time), with the IMU delta if `imu` is not null.
  MotionPrediction predict(sod_time_ns t, const ImuDelta* imu) const;
  // The scan at t registered at T_M_B with the position's posterior covariance P_post (3x3 over
  // dp_M), given the prediction that was its prior.
  void update(sod_time_ns t, const Pose& T_M_B, const Mat3& P_post, const MotionPrediction& pred);
  // No registration at t: the prediction is carried.
  void carry(sod_time_ns t, const MotionPrediction& pred);

  const Vec3& velocity() const { return v_; }
  const Mat3& velocityCovariance() const { return P_v_; }

 private:
  MotionModelParams p_;
  bool started_ = false, have_world_ = false, have_rate_ = false;
  sod_time_ns t_ = 0;
  Pose T_;                                        // T_M_B at t_
  Vec3 v_ = Vec3::Zero(), omega_ = Vec3::Zero();  // v_M [m/s], body rate [rad/s]
  Mat3 P_v_ = Mat3::Identity();
  Mat3 R_W_M_ = Mat3::Identity();
};

}  // namespace lidar
}  // namespace superodom
