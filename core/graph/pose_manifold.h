// Parameter blocks of one graph node and the pose manifold.
//
//   pose[7]     = (p_W x, y, z [m], q_WB x, y, z, w)   -- quaternion order of the SDK / Eigen
//   velocity[3] = v_W [m/s]
//   bias[6]     = (b_a [m/s^2], b_g [rad/s])
//   T_E_W[4]    = (yaw [rad], t_E x, y, z [m]) when ENU factors are used (roll/pitch fixed by
//                 gravity: both frames are gravity-aligned)
//
// PoseManifold: tangent [dp_W, dtheta_B], Plus(x, d) = (p + dp, q * Exp(dtheta)) (RIGHT
// perturbation, the SDK convention).
//
// "Lifted Jacobian" convention (as VINS-Mono's local parameterisation): every factor of this
// module writes, in its 7-column Jacobian for a pose block, the derivative with respect to the
// TANGENT [dp, dtheta] in columns 0..5 and zeros in column 6; PlusJacobian() returns [I6; 0], so
// Ceres' product J_ambient * PlusJacobian is exactly the analytic tangent Jacobian. Consequently a
// pose Jacobian of these factors is NOT d r / d(q_x..q_w); tests check columns 0..5 against
// central differences along the tangent.
#pragma once

#include <ceres/manifold.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace superodom {

class PoseManifold : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

// Views of the raw blocks.
inline Eigen::Map<const Eigen::Vector3d> posePosition(const double* pose) {
  return Eigen::Map<const Eigen::Vector3d>(pose);
}
inline Eigen::Map<const Eigen::Quaterniond> poseRotation(const double* pose) {
  return Eigen::Map<const Eigen::Quaterniond>(pose + 3);
}

}  // namespace superodom
