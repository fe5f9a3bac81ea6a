// SO(3)/SE(3) helpers the wheel plugin needs (plugins may not include core/, so the few
// functions live here). Right-perturbation convention of the ABI: R = R_hat * Exp(dtheta).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace superodom::wheel {

// [w]_x such that [w]_x * u = w x u.
inline Eigen::Matrix3d skew(const Eigen::Vector3d& w) {
  Eigen::Matrix3d S;
  S << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return S;
}

// Exp: so(3) -> SO(3) (Rodrigues), with the second-order series near zero.
inline Eigen::Matrix3d expSO3(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  const Eigen::Matrix3d W = skew(phi);
  if (theta < 1e-8) return Eigen::Matrix3d::Identity() + W + 0.5 * W * W;
  return Eigen::Matrix3d::Identity() + std::sin(theta) / theta * W +
         (1.0 - std::cos(theta)) / (theta * theta) * W * W;
}

// Log: SO(3) -> so(3), via the angle-axis form (robust near pi, unlike the trace formula).
inline Eigen::Vector3d logSO3(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

// Left Jacobian of SO(3), V(phi) = sum_k [phi]_x^k / (k+1)!: the translation of
// Exp_SE3([rho, phi]) is V(phi) * rho, i.e. a constant body twist (v, w) held for dt moves the
// frame by V(w dt) * v dt (exact for constant twist; Barfoot, State Estimation, eq. 7.86).
inline Eigen::Matrix3d leftJacobianSO3(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  const Eigen::Matrix3d W = skew(phi);
  if (theta < 1e-5) return Eigen::Matrix3d::Identity() + 0.5 * W + W * W / 6.0;
  const double t2 = theta * theta;
  return Eigen::Matrix3d::Identity() + (1.0 - std::cos(theta)) / t2 * W +
         (theta - std::sin(theta)) / (t2 * theta) * W * W;
}

// A rigid transform T_A_B: p_A = R * p_B + t.
struct Pose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Pose operator*(const Pose& o) const { return {R * o.R, R * o.t + t}; }
  Pose inverse() const { return {R.transpose(), -(R.transpose() * t)}; }
};

}  // namespace superodom::wheel
