// SO(3) helpers for the visual plugin (header-only, templated so that Ceres Jets pass through).
// Quaternions are Eigen's (storage x, y, z, w, Hamilton). Perturbations are on the right:
// R = R_hat * Exp(dtheta), the SDK's convention.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace superodom::visual {

template <typename T>
Eigen::Matrix<T, 3, 3> skew(const Eigen::Matrix<T, 3, 1>& v) {
  Eigen::Matrix<T, 3, 3> S;
  S << T(0), -v(2), v(1), v(2), T(0), -v(0), -v(1), v(0), T(0);
  return S;
}

// Exp: R^3 -> S^3 (unit quaternion of the rotation vector theta [rad]).
template <typename T>
Eigen::Quaternion<T> expQuat(const Eigen::Matrix<T, 3, 1>& theta) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T n2 = theta.squaredNorm();
  if (n2 < T(1e-16)) {
    // Second-order Taylor expansion avoids sqrt(0) (whose derivative is infinite for Jets).
    Eigen::Quaternion<T> q(T(1) - n2 / T(8), theta(0) / T(2), theta(1) / T(2), theta(2) / T(2));
    return q.normalized();
  }
  const T n = sqrt(n2);
  const T s = sin(n / T(2)) / n;
  return Eigen::Quaternion<T>(cos(n / T(2)), s * theta(0), s * theta(1), s * theta(2));
}

// Log: S^3 -> R^3 (rotation vector [rad], |theta| <= pi; q and -q give the same result).
template <typename T>
Eigen::Matrix<T, 3, 1> logQuat(const Eigen::Quaternion<T>& q_in) {
  using std::atan2;
  using std::sqrt;
  Eigen::Quaternion<T> q = q_in;
  if (q.w() < T(0)) q.coeffs() = -q.coeffs();
  const Eigen::Matrix<T, 3, 1> v = q.vec();
  const T n2 = v.squaredNorm();
  if (n2 < T(1e-16)) return T(2) * v / q.w();  // small-angle limit, smooth for Jets
  const T n = sqrt(n2);
  return (T(2) * atan2(n, q.w()) / n) * v;
}

inline Eigen::Quaterniond quatFromXyzw(const double* q) {
  return Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized();
}

}  // namespace superodom::visual
