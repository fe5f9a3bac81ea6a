// The IMU-rate state's 15x15 covariance in the layouts nav_msgs/Odometry uses.
//
// Input: row-major 15x15 over the error state [dp_W, dtheta_B, dv_W, db_a, db_g] with
// p = p_hat + dp_W, R_WB = R_hat Exp(dtheta_B), v_W = v_hat + dv_W (core/imu/imu_propagator.h).
//
// Pose (geometry_msgs/PoseWithCovariance, in header.frame_id = W): (x, y, z, rotation about the
// fixed X, Y, Z axes of W). The body-frame rotation error becomes the world-frame one,
// R = Exp(dphi_W) R_hat with dphi_W = R_hat dtheta_B, so
//   Sigma_pose = J Sigma J^T,  J = [I 0; 0 R_hat] on the (dp_W, dtheta_B) blocks.
// Twist (geometry_msgs/TwistWithCovariance, in child_frame_id = B): v_B = R^T v_W and the
// bias-corrected rate omega_B = gyro - b_g. To first order
//   dv_B = R_hat^T dv_W + [v_B]x dtheta_B,   domega_B = -db_g + n_g,
// with n_g the gyro's white noise over one sample (variance sigma_g^2 / dt per axis, sigma_g the
// continuous noise density [rad/s/sqrt(Hz)], dt the IMU period).
#pragma once

namespace superodom::ros1 {

void poseCovarianceToRos(const double cov15[225], const double q_WB_xyzw[4], double out36[36]);
void twistCovarianceToRos(const double cov15[225], const double q_WB_xyzw[4], const double v_W[3],
                          double gyro_white_variance, double out36[36]);

}  // namespace superodom::ros1
