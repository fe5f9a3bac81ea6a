// Gauge anchor: holds the four directions that no IMU or relative factor can observe -- the
// position p_W and the yaw about the gravity axis z_W of the window's oldest node -- at the
// values they had when that node became the oldest.
//
// Why: with IMU and relative-pose factors only, the window's global position and yaw are a gauge
// (every factor is invariant to a rigid motion about z_W). The marginalisation prior holds them
// only with the information accumulated since the start (sigma of metres after minutes), so a
// solve can slide the whole window by metres for a cost change far below one (measured on the
// Husky drive: 12 m for a cost decrease of 0.46), which shows up as jumps in the keyframes.
// VINS-Mono removes the same drift by re-aligning the window to the old first pose after every
// solve; anchoring inside the solve is the equivalent without the fight between prior and
// re-alignment. The anchor is not marginalised and not part of the reported covariance, so the
// absolute uncertainty still grows as it should.
//
// Parameter block: pose[7]. Residual (4) = [(p - p_a) / sigma_p; z_W^T R_a Log(q_a^-1 q) /
// sigma_yaw] (the world-frame rotation vector's z component = the yaw change for small rotations).
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace superodom {

class GaugeAnchorFactor : public ceres::SizedCostFunction<4, 7> {
 public:
  // sigma_position [m] and sigma_yaw [rad] must be > 0.
  GaugeAnchorFactor(const Eigen::Vector3d& p_W, const Eigen::Quaterniond& q_WB,
                    double sigma_position, double sigma_yaw);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Vector3d p_a_;
  Eigen::Quaterniond q_a_;
  Eigen::RowVector3d z_in_anchor_;  // z_W^T R_a
  double inv_sigma_p_, inv_sigma_yaw_;
};

}  // namespace superodom
