// Small SO(3)/SE(3) helpers for the LiDAR odometry (header-only, Eigen only).
//
// Conventions follow sdk/include/superodom/plugin_abi.h: a pose T_A_B maps p_B to
// p_A = R_A_B * p_B + t_A_B; a pose is perturbed as (t + dp, R * Exp(dtheta)), i.e. the
// translation additively in the frame it is expressed in and the rotation on the right; tangent
// order is [dp(3), dtheta(3)]. Exp/Log and the right Jacobians follow Forster et al. 2015/2017
// ("On-Manifold Preintegration", eqs. 3, 8 and 7/8 of the supplementary).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>

namespace superodom {
namespace lidar {

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

inline Mat3 skew(const Vec3& v) {
  Mat3 S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

// Exp: so(3) -> SO(3), Rodrigues' formula (Forster eq. 3).
inline Mat3 expSO3(const Vec3& phi) {
  const double theta = phi.norm();
  if (theta < 1e-10) return Mat3::Identity() + skew(phi);
  return Eigen::AngleAxisd(theta, phi / theta).toRotationMatrix();
}

// Log: SO(3) -> so(3) (Forster eq. 5), via Eigen's numerically careful angle-axis.
inline Vec3 logSO3(const Mat3& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

// Right Jacobian J_r(phi): Exp(phi + dphi) ~ Exp(phi) Exp(J_r(phi) dphi) (Forster eq. 8).
inline Mat3 rightJacobianSO3(const Vec3& phi) {
  const double theta = phi.norm();
  const Mat3 W = skew(phi);
  if (theta < 1e-6) return Mat3::Identity() - 0.5 * W + W * W / 6.0;
  const double t2 = theta * theta;
  return Mat3::Identity() - (1.0 - std::cos(theta)) / t2 * W +
         (theta - std::sin(theta)) / (t2 * theta) * W * W;
}

// Inverse right Jacobian: Log(Exp(phi) Exp(dphi)) ~ phi + J_r^-1(phi) dphi (Forster eq. 9).
inline Mat3 rightJacobianInvSO3(const Vec3& phi) {
  const double theta = phi.norm();
  const Mat3 W = skew(phi);
  if (theta < 1e-6) return Mat3::Identity() + 0.5 * W + W * W / 12.0;
  const double t2 = theta * theta;
  return Mat3::Identity() + 0.5 * W +
         (1.0 / t2 - (1.0 + std::cos(theta)) / (2.0 * theta * std::sin(theta))) * W * W;
}

// Rigid transform T_A_B.
struct Pose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();

  Vec3 operator*(const Vec3& p) const { return R * p + t; }
  Pose operator*(const Pose& o) const { return Pose{R * o.R, R * o.t + t}; }
  Pose inverse() const { return Pose{R.transpose(), -(R.transpose() * t)}; }

  // (t + dp, R Exp(dtheta)) with xi = [dp, dtheta].
  Pose boxplus(const Vec6& xi) const {
    Pose out{R * expSO3(xi.tail<3>()), t + xi.head<3>()};
    const Eigen::Quaterniond q(out.R);  // re-orthonormalise after many updates
    out.R = q.normalized().toRotationMatrix();
    return out;
  }

  Eigen::Matrix4d matrix() const {
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    M.topLeftCorner<3, 3>() = R;
    M.topRightCorner<3, 1>() = t;
    return M;
  }

  static Pose fromMatrix(const Eigen::Matrix4d& M) {
    Pose p;
    p.R = Eigen::Quaterniond(M.topLeftCorner<3, 3>()).normalized().toRotationMatrix();
    p.t = M.topRightCorner<3, 1>();
    return p;
  }

  // Roll-pitch-yaw (rotation about x, then y, then z: R = Rz(yaw) Ry(pitch) Rx(roll)) [rad].
  static Pose fromXyzRpy(double x, double y, double z, double roll, double pitch, double yaw) {
    Pose p;
    p.R = (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
           Eigen::AngleAxisd(roll, Vec3::UnitX()))
              .toRotationMatrix();
    p.t = Vec3(x, y, z);
    return p;
  }
};

// Linear interpolation of translation and geodesic interpolation of rotation, s in [0, 1].
inline Pose interpolate(const Pose& a, const Pose& b, double s) {
  Pose out;
  out.R = a.R * expSO3(s * logSO3(a.R.transpose() * b.R));
  out.t = (1.0 - s) * a.t + s * b.t;
  return out;
}

}  // namespace lidar
}  // namespace superodom
