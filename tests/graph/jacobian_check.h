// Test helper: compares a cost function's analytic Jacobians with central differences along the
// tangent of each parameter block (pose blocks: p + dp, q * Exp(dtheta); lifted convention, so the
// analytic tangent Jacobian is the first 6 of 7 columns).
#pragma once

#include <ceres/cost_function.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/graph/pose_manifold.h"

namespace superodom::test {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// is_pose[k]: block k is a pose[7]. Returns the largest relative error found.
inline double checkJacobians(const ceres::CostFunction& cost, std::vector<std::vector<double>> x,
                             const std::vector<bool>& is_pose, double tol = 1e-6,
                             const std::string& name = "") {
  const int m = cost.num_residuals();
  const auto& sizes = cost.parameter_block_sizes();
  std::vector<const double*> params;
  for (auto& b : x) params.push_back(b.data());
  std::vector<RowMajorMatrix> J;
  std::vector<double*> J_ptrs;
  for (size_t k = 0; k < x.size(); ++k) J.emplace_back(m, sizes[k]);
  for (auto& j : J) J_ptrs.push_back(j.data());
  Eigen::VectorXd r(m);
  EXPECT_TRUE(cost.Evaluate(params.data(), r.data(), J_ptrs.data())) << name;
  PoseManifold pm;
  const double h = 1e-6;
  double worst = 0.0;
  for (size_t k = 0; k < x.size(); ++k) {
    const int tangent = is_pose[k] ? 6 : sizes[k];
    if (is_pose[k]) {
      EXPECT_LT(J[k].col(6).norm(), 1e-15) << name << ": lifted pose column not zero";
    }
    for (int d = 0; d < tangent; ++d) {
      Eigen::VectorXd rp(m), rm(m);
      for (int s : {+1, -1}) {
        std::vector<std::vector<double>> xs = x;
        if (is_pose[k]) {
          Eigen::Matrix<double, 6, 1> delta = Eigen::Matrix<double, 6, 1>::Zero();
          delta(d) = s * h;
          pm.Plus(x[k].data(), delta.data(), xs[k].data());
        } else {
          xs[k][d] += s * h;
        }
        std::vector<const double*> ps;
        for (auto& b : xs) ps.push_back(b.data());
        EXPECT_TRUE(cost.Evaluate(ps.data(), (s > 0 ? rp : rm).data(), nullptr));
      }
      const Eigen::VectorXd num = (rp - rm) / (2 * h);
      const Eigen::VectorXd ana = J[k].col(d);
      const double err = (num - ana).norm() / std::max(1.0, ana.norm());
      worst = std::max(worst, err);
      EXPECT_LT(err, tol) << name << ": block " << k << " tangent " << d << "\n analytic "
                          << ana.transpose() << "\n numeric  " << num.transpose();
    }
  }
  return worst;
}

}  // namespace superodom::test
