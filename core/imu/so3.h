// SO(3) helpers on Eigen types: hat (skew), Exp, Log, right Jacobian Jr and its inverse.
// Conventions (Forster et al. 2015, "IMU Preintegration on Manifold", Sec. II / eqs. (3)-(8)):
//   Exp(phi) = I + sin|phi|/|phi| [phi]x + (1-cos|phi|)/|phi|^2 [phi]x^2      (eq. 3)
//   Exp(phi + dphi) ~ Exp(phi) Exp(Jr(phi) dphi)                              (eq. 7)
//   Log(Exp(phi) Exp(dphi)) ~ phi + Jr^-1(phi) dphi                            (eq. 8)
// Rotation perturbations are on the right (R = R_hat * Exp(dtheta)), as in the SDK.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace superodom::so3 {

// Skew-symmetric matrix [v]x so that hat(a) * b = a x b.
template <typename T>
inline Eigen::Matrix<T, 3, 3> hat(const Eigen::Matrix<T, 3, 1>& v) {
  Eigen::Matrix<T, 3, 3> m;
  m << T(0), -v.z(), v.y(), v.z(), T(0), -v.x(), -v.y(), v.x(), T(0);
  return m;
}

// Exp map to a unit quaternion. Uses the Taylor series near zero so that it is accurate (and
// differentiable for Ceres Jets) for tiny angles.
template <typename T>
inline Eigen::Quaternion<T> expQuat(const Eigen::Matrix<T, 3, 1>& phi) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T theta_sq = phi.squaredNorm();
  T real, imag_scale;
  if (theta_sq < T(1e-10)) {
    // sin(x/2)/x ~ 1/2 - x^2/48; cos(x/2) ~ 1 - x^2/8.
    imag_scale = T(0.5) - theta_sq / T(48.0);
    real = T(1.0) - theta_sq / T(8.0);
  } else {
    const T theta = sqrt(theta_sq);
    const T half = T(0.5) * theta;
    imag_scale = sin(half) / theta;
    real = cos(half);
  }
  return Eigen::Quaternion<T>(real, imag_scale * phi.x(), imag_scale * phi.y(),
                              imag_scale * phi.z());
}

// Exp map to a rotation matrix (eq. 3).
template <typename T>
inline Eigen::Matrix<T, 3, 3> Exp(const Eigen::Matrix<T, 3, 1>& phi) {
  return expQuat(phi).toRotationMatrix();
}

// Log map of a unit quaternion to the rotation vector in (-pi, pi].
template <typename T>
inline Eigen::Matrix<T, 3, 1> Log(const Eigen::Quaternion<T>& q_in) {
  using std::atan2;
  using std::sqrt;
  // q and -q are the same rotation; pick w >= 0 so that the angle is in [0, pi].
  Eigen::Quaternion<T> q = q_in;
  if (q.w() < T(0)) q.coeffs() = -q.coeffs();
  const T sin_half_sq = q.vec().squaredNorm();
  if (sin_half_sq < T(1e-16)) {
    // theta/sin(theta/2) ~ 2 / w * (1 + ...) for tiny angles.
    return T(2.0) / q.w() * q.vec();
  }
  const T sin_half = sqrt(sin_half_sq);
  const T theta = T(2.0) * atan2(sin_half, q.w());
  return (theta / sin_half) * q.vec();
}

template <typename T>
inline Eigen::Matrix<T, 3, 1> Log(const Eigen::Matrix<T, 3, 3>& R) {
  return Log(Eigen::Quaternion<T>(R));
}

// Right Jacobian of SO(3) (Forster eq. 8 / Chirikjian):
//   Jr(phi) = I - (1-cos|phi|)/|phi|^2 [phi]x + (|phi|-sin|phi|)/|phi|^3 [phi]x^2
inline Eigen::Matrix3d rightJacobian(const Eigen::Vector3d& phi) {
  const double theta_sq = phi.squaredNorm();
  const Eigen::Matrix3d W = hat(phi);
  if (theta_sq < 1e-8) {
    return Eigen::Matrix3d::Identity() - 0.5 * W + W * W / 6.0;
  }
  const double theta = std::sqrt(theta_sq);
  return Eigen::Matrix3d::Identity() - (1.0 - std::cos(theta)) / theta_sq * W +
         (theta - std::sin(theta)) / (theta_sq * theta) * W * W;
}

// Inverse right Jacobian:
//   Jr^-1(phi) = I + 1/2 [phi]x + (1/|phi|^2 - (1+cos|phi|)/(2|phi| sin|phi|)) [phi]x^2
inline Eigen::Matrix3d rightJacobianInverse(const Eigen::Vector3d& phi) {
  const double theta_sq = phi.squaredNorm();
  const Eigen::Matrix3d W = hat(phi);
  if (theta_sq < 1e-8) {
    return Eigen::Matrix3d::Identity() + 0.5 * W + W * W / 12.0;
  }
  const double theta = std::sqrt(theta_sq);
  return Eigen::Matrix3d::Identity() + 0.5 * W +
         (1.0 / theta_sq - (1.0 + std::cos(theta)) / (2.0 * theta * std::sin(theta))) * W * W;
}

// Short aliases matching the paper's notation.
inline Eigen::Matrix3d Jr(const Eigen::Vector3d& phi) { return rightJacobian(phi); }
inline Eigen::Matrix3d JrInv(const Eigen::Vector3d& phi) { return rightJacobianInverse(phi); }

}  // namespace superodom::so3
