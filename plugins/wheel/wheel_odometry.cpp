#include "plugins/wheel/wheel_odometry.h"

#include <cmath>
#include <stdexcept>

namespace superodom::wheel {

BodyTwist twistFromEncoders(double wheel_speed_left, double wheel_speed_right,
                            double wheel_radius_m, double track_width_m) {
  if (!(wheel_radius_m > 0.0) || !(track_width_m > 0.0))
    throw std::invalid_argument("twistFromEncoders: wheel radius and track width must be > 0");
  // Rim speeds [m/s]; forward speed is their mean, yaw rate their difference over the track.
  const double v_left = wheel_radius_m * wheel_speed_left;
  const double v_right = wheel_radius_m * wheel_speed_right;
  BodyTwist twist;
  twist.v_S = Eigen::Vector3d(0.5 * (v_left + v_right), 0.0, 0.0);
  twist.w_S = Eigen::Vector3d(0.0, 0.0, (v_right - v_left) / track_width_m);
  return twist;
}

BodyTwist calibrated(const BodyTwist& twist, const WheelCalibration& calibration) {
  if (!(calibration.speed_scale > 0.0) || !(calibration.yaw_rate_scale > 0.0))
    throw std::invalid_argument("calibrated: speed_scale and yaw_rate_scale must be > 0");
  Eigen::Matrix<double, 6, 1> d;
  d << Eigen::Vector3d::Constant(calibration.speed_scale), 1.0, 1.0, calibration.yaw_rate_scale;
  BodyTwist out = twist;
  out.v_S = d.head<3>().cwiseProduct(twist.v_S);
  out.w_S = d.tail<3>().cwiseProduct(twist.w_S);
  out.covariance = d.asDiagonal() * twist.covariance * d.asDiagonal();
  return out;
}

BodyTwist WheelOdometryIntegrator::projected(const BodyTwist& twist) const {
  if (!model_.planar_motion) return twist;
  BodyTwist p = twist;
  p.v_S.z() = 0.0;
  p.w_S.x() = 0.0;
  p.w_S.y() = 0.0;
  return p;
}

void WheelOdometryIntegrator::reset(const BodyTwist& start) {
  last_ = projected(start);
  T_S0_S_ = Pose();
  P_.setZero();
  distance_ = 0.0;
  turned_ = 0.0;
}

Matrix6 WheelOdometryIntegrator::stepNoise(const BodyTwist& next, double distance, double angle,
                                           double dt) const {
  Matrix6 Q = Matrix6::Zero();
  // Axes the wheels observe, in [v(3), w(3)] index space: forward x, yaw, and lateral y when
  // trusted. The others get their (large) variance once per factor in factorCovariance().
  const int observed[3] = {0, 5, 1};
  const int num_observed = model_.lateral_observed ? 3 : 2;
  if (model_.use_message_covariance && next.hasCovariance()) {
    // Velocity error held over dt: displacement covariance dt^2 * Sigma_twist (per message).
    for (int i = 0; i < num_observed; ++i)
      for (int j = 0; j < num_observed; ++j)
        Q(observed[i], observed[j]) = dt * dt * next.covariance(observed[i], observed[j]);
    return Q;
  }
  Q(0, 0) = model_.forward_sigma_per_sqrt_m * model_.forward_sigma_per_sqrt_m * distance;
  if (model_.lateral_observed)
    Q(1, 1) = model_.lateral_sigma_per_sqrt_m * model_.lateral_sigma_per_sqrt_m * distance;
  Q(5, 5) = model_.yaw_sigma_per_sqrt_m * model_.yaw_sigma_per_sqrt_m * distance +
            model_.yaw_sigma_per_sqrt_rad * model_.yaw_sigma_per_sqrt_rad * angle;
  return Q;
}

void WheelOdometryIntegrator::integrate(const BodyTwist& next_raw, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt))
    throw std::invalid_argument("WheelOdometryIntegrator::integrate: dt must be > 0, got " +
                                std::to_string(dt));
  const BodyTwist next = projected(next_raw);
  // Trapezoidal rule on the twist: the mean of the two samples held over the step.
  const Eigen::Vector3d v = 0.5 * (last_.v_S + next.v_S);
  const Eigen::Vector3d w = 0.5 * (last_.w_S + next.w_S);
  const Eigen::Vector3d phi = w * dt;
  const Eigen::Matrix3d dR = expSO3(phi);
  const Eigen::Vector3d dp = leftJacobianSO3(phi) * v * dt;
  const double step_distance = v.norm() * dt;
  const double step_angle = phi.norm();

  Matrix6 F, G;
  stepJacobians(T_S0_S_.R, dp, dR, &F, &G);
  const Matrix6 Q = stepNoise(next, step_distance, step_angle, dt);
  P_ = F * P_ * F.transpose() + G * Q * G.transpose();

  T_S0_S_ = T_S0_S_ * Pose{dR, dp};
  distance_ += step_distance;
  turned_ += step_angle;
  last_ = next;
}

Matrix6 WheelOdometryIntegrator::factorCovariance() const {
  Matrix6 P = P_;
  const double ut2 = model_.unobserved_sigma_translation * model_.unobserved_sigma_translation;
  const double ur2 = model_.unobserved_sigma_rotation * model_.unobserved_sigma_rotation;
  if (!model_.lateral_observed) P(1, 1) += ut2;
  if (model_.planar_motion) {
    const double pt2 = model_.planar_sigma_translation * model_.planar_sigma_translation;
    const double pr2 = model_.planar_sigma_rotation * model_.planar_sigma_rotation;
    P(2, 2) += pt2;
    P(3, 3) += pr2;
    P(4, 4) += pr2;
  } else {
    P(2, 2) += ut2;
    P(3, 3) += ur2;
    P(4, 4) += ur2;
  }
  for (int i = 0; i < 3; ++i)
    P(i, i) += model_.min_sigma_translation * model_.min_sigma_translation;
  for (int i = 3; i < 6; ++i) P(i, i) += model_.min_sigma_rotation * model_.min_sigma_rotation;
  return 0.5 * (P + P.transpose());
}

void stepJacobians(const Eigen::Matrix3d& R_S0_Sk, const Eigen::Vector3d& dp,
                   const Eigen::Matrix3d& dR, Matrix6* F, Matrix6* G) {
  F->setIdentity();
  F->block<3, 3>(0, 3) = -R_S0_Sk * skew(dp);
  F->block<3, 3>(3, 3) = dR.transpose();
  G->setIdentity();
  G->block<3, 3>(0, 0) = R_S0_Sk;
}

Matrix6 sensorToBodyJacobian(const Pose& T_S0_S1, const Pose& T_B_S) {
  Matrix6 J = Matrix6::Zero();
  J.block<3, 3>(0, 0) = T_B_S.R;
  J.block<3, 3>(0, 3) = T_B_S.R * T_S0_S1.R * skew(T_B_S.R.transpose() * T_B_S.t);
  J.block<3, 3>(3, 3) = T_B_S.R;
  return J;
}

void sensorToBody(const Pose& T_S0_S1, const Matrix6& P_S, const Pose& T_B_S, Pose* T_B0_B1,
                  Matrix6* P_B) {
  *T_B0_B1 = T_B_S * T_S0_S1 * T_B_S.inverse();
  const Matrix6 J = sensorToBodyJacobian(T_S0_S1, T_B_S);
  const Matrix6 P = J * P_S * J.transpose();
  *P_B = 0.5 * (P + P.transpose());
}

}  // namespace superodom::wheel
