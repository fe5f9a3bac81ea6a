#include "core/imu/imu_propagator.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/imu/so3.h"

namespace superodom {

ImuPropagator::ImuPropagator(const ImuNoise& noise, double gravity)
    : noise_(noise), g_W_(0.0, 0.0, -gravity) {
  if (!(gravity > 0.0) || !std::isfinite(gravity)) {
    throw std::invalid_argument("ImuPropagator: gravity must be finite and > 0");
  }
  P_.setZero();
}

void ImuPropagator::reset(const NavState& x, const Matrix15d& cov) {
  if (!cov.allFinite()) throw std::invalid_argument("ImuPropagator::reset: covariance not finite");
  x_ = x;
  x_.q_WB.normalize();
  P_ = 0.5 * (cov + cov.transpose());
  has_sample_ = false;
  has_prev_state_ = false;
}

void ImuPropagator::propagate(int64_t t, const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro) {
  if (!acc.allFinite() || !gyro.allFinite()) {
    throw std::invalid_argument("ImuPropagator::propagate: non-finite IMU sample at t=" +
                                std::to_string(t));
  }
  if (t < x_.t) {
    throw std::invalid_argument("ImuPropagator::propagate: sample t=" + std::to_string(t) +
                                " ns is before the state time " + std::to_string(x_.t));
  }
  if (t == x_.t) {
    last_acc_ = acc;
    last_gyro_ = gyro;
    has_sample_ = true;
    return;
  }
  const double dt = 1e-9 * static_cast<double>(t - x_.t);
  const Eigen::Vector3d acc_m = has_sample_ ? Eigen::Vector3d(0.5 * (acc + last_acc_)) : acc;
  const Eigen::Vector3d gyro_m = has_sample_ ? Eigen::Vector3d(0.5 * (gyro + last_gyro_)) : gyro;
  const Eigen::Vector3d a = acc_m - x_.b_a;
  const Eigen::Vector3d w = gyro_m - x_.b_g;

  x_prev_ = x_;
  has_prev_state_ = true;
  const Eigen::Matrix3d R0 = x_.q_WB.toRotationMatrix();
  const Eigen::Quaterniond dq = so3::expQuat(Eigen::Vector3d(w * dt));
  const Eigen::Quaterniond q1 = (x_.q_WB * dq).normalized();
  // Trapezoid rule on the world acceleration, as in the preintegration.
  const Eigen::Vector3d acc_W = 0.5 * (R0 * a + q1 * a) + g_W_;
  x_.p_W += x_.v_W * dt + 0.5 * acc_W * dt * dt;
  x_.v_W += acc_W * dt;
  x_.q_WB = q1;
  x_.t = t;
  covarianceStep(dt, R0, a, w);
  last_acc_ = acc;
  last_gyro_ = gyro;
  has_sample_ = true;
}

void ImuPropagator::covarianceStep(double dt, const Eigen::Matrix3d& R, const Eigen::Vector3d& a,
                                   const Eigen::Vector3d& w) {
  // Block indices: p 0, theta 3, v 6, ba 9, bg 12.
  const Eigen::Matrix3d D = so3::Exp(Eigen::Vector3d(-w * dt));  // Exp(-w dt)
  const Eigen::Matrix3d A = -R * so3::hat(a) * dt;               // dv/dtheta
  const Eigen::Matrix3d B = -R * dt;                             // dv/dba
  // Row transform M = F P (rows p, theta, v change; rows ba, bg stay).
  Eigen::Matrix<double, 9, 15> M;
  M.middleRows<3>(0) = P_.middleRows<3>(0) + dt * P_.middleRows<3>(6);
  M.middleRows<3>(3).noalias() = D * P_.middleRows<3>(3);
  M.middleRows<3>(3) -= dt * P_.middleRows<3>(12);
  M.middleRows<3>(6) = P_.middleRows<3>(6);
  M.middleRows<3>(6).noalias() += A * P_.middleRows<3>(3);
  M.middleRows<3>(6).noalias() += B * P_.middleRows<3>(9);
  // Column transform P' = M F^T for the 9 changed rows; the bias rows follow by symmetry.
  Eigen::Matrix<double, 9, 9> C;  // P'(0:9, 0:9)
  C.leftCols<3>() = M.middleCols<3>(0) + dt * M.middleCols<3>(6);
  C.middleCols<3>(3).noalias() = M.middleCols<3>(3) * D.transpose();
  C.middleCols<3>(3) -= dt * M.middleCols<3>(12);
  C.rightCols<3>() = M.middleCols<3>(6);
  C.rightCols<3>().noalias() += M.middleCols<3>(3) * A.transpose();
  C.rightCols<3>().noalias() += M.middleCols<3>(9) * B.transpose();
  P_.topLeftCorner<9, 9>() = C;
  P_.block<9, 6>(0, 9) = M.rightCols<6>();
  P_.block<6, 9>(9, 0) = M.rightCols<6>().transpose();
  // Process noise of the continuous densities over dt.
  const double qg = noise_.gyro_noise_density * noise_.gyro_noise_density * dt;
  const double qa = noise_.acc_noise_density * noise_.acc_noise_density * dt;
  const double qba = noise_.acc_random_walk * noise_.acc_random_walk * dt;
  const double qbg = noise_.gyro_random_walk * noise_.gyro_random_walk * dt;
  for (int i = 0; i < 3; ++i) {
    P_(3 + i, 3 + i) += qg;
    P_(6 + i, 6 + i) += qa;  // R qa I R^T = qa I (isotropic)
    P_(9 + i, 9 + i) += qba;
    P_(12 + i, 12 + i) += qbg;
  }
}

NavState ImuPropagator::predictAt(int64_t t) const {
  if (t >= x_.t) {
    const double dt = 1e-9 * static_cast<double>(t - x_.t);
    NavState x = x_;
    if (dt == 0.0) return x;
    // Without a sample yet, assume the gravity reaction (hover) so the state stays put.
    const Eigen::Vector3d a = has_sample_ ? Eigen::Vector3d(last_acc_ - x_.b_a)
                                          : Eigen::Vector3d(-(x_.q_WB.inverse() * g_W_));
    const Eigen::Vector3d w =
        has_sample_ ? Eigen::Vector3d(last_gyro_ - x_.b_g) : Eigen::Vector3d::Zero();
    const Eigen::Quaterniond q1 = (x_.q_WB * so3::expQuat(Eigen::Vector3d(w * dt))).normalized();
    const Eigen::Vector3d acc_W = 0.5 * (x_.q_WB * a + q1 * a) + g_W_;
    x.p_W += x_.v_W * dt + 0.5 * acc_W * dt * dt;
    x.v_W += acc_W * dt;
    x.q_WB = q1;
    x.t = t;
    return x;
  }
  if (!has_prev_state_ || t < x_prev_.t) {
    throw std::out_of_range("ImuPropagator::predictAt: t=" + std::to_string(t) +
                            " ns is before the previous IMU sample (state history not kept)");
  }
  const double u = static_cast<double>(t - x_prev_.t) / static_cast<double>(x_.t - x_prev_.t);
  NavState x = x_prev_;
  x.t = t;
  x.p_W = (1.0 - u) * x_prev_.p_W + u * x_.p_W;
  x.v_W = (1.0 - u) * x_prev_.v_W + u * x_.v_W;
  x.q_WB = x_prev_.q_WB.slerp(u, x_.q_WB);
  return x;
}

}  // namespace superodom
