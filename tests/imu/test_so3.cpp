#include <gtest/gtest.h>

#include <random>

#include "core/imu/so3.h"

namespace superodom {
namespace {

using so3::Exp;
using so3::hat;
using so3::Log;

TEST(So3, ExpLogRoundTrip) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    Eigen::Vector3d phi(u(rng), u(rng), u(rng));
    phi *= (i % 4 == 0) ? 1e-7 : 3.0 / std::max(1.0, phi.norm());  // tiny and large angles
    EXPECT_LT((Log(so3::expQuat(phi)) - phi).norm(), 1e-9 * std::max(1.0, phi.norm()));
    // Matrix and quaternion forms agree, and Exp matches Eigen's angle-axis.
    const Eigen::Matrix3d R = Exp(phi);
    const Eigen::Matrix3d R_ref =
        phi.norm() > 0 ? Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix()
                       : Eigen::Matrix3d::Identity();
    EXPECT_LT((R - R_ref).norm(), 1e-12);
    EXPECT_LT((Log(R) - phi).norm(), 1e-8);
  }
}

TEST(So3, HatIsCrossProduct) {
  const Eigen::Vector3d a(0.3, -1.2, 2.0), b(-0.7, 0.4, 1.1);
  EXPECT_LT((hat(a) * b - a.cross(b)).norm(), 1e-15);
}

TEST(So3, RightJacobianFirstOrder) {
  // Exp(phi + d) ~ Exp(phi) Exp(Jr(phi) d), checked by central differences of Log(Exp(phi)^T
  // Exp(phi + d)) along each axis.
  for (const Eigen::Vector3d& phi :
       {Eigen::Vector3d(0.1, -0.2, 0.3), Eigen::Vector3d(1.5, 0.4, -2.0),
        Eigen::Vector3d(1e-6, 0.0, 2e-6)}) {
    Eigen::Matrix3d J_num;
    const double h = 1e-6;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d d = h * Eigen::Vector3d::Unit(k);
      const Eigen::Vector3d plus =
          Log(Eigen::Matrix3d(Exp(phi).transpose() * Exp(Eigen::Vector3d(phi + d))));
      const Eigen::Vector3d minus =
          Log(Eigen::Matrix3d(Exp(phi).transpose() * Exp(Eigen::Vector3d(phi - d))));
      J_num.col(k) = (plus - minus) / (2 * h);
    }
    EXPECT_LT((so3::Jr(phi) - J_num).norm(), 1e-7) << phi.transpose();
    EXPECT_LT((so3::JrInv(phi) * so3::Jr(phi) - Eigen::Matrix3d::Identity()).norm(), 1e-10);
  }
}

}  // namespace
}  // namespace superodom
