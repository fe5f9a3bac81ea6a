// Analytic Jacobians of the back end against central differences: PoseManifold Plus/Minus and
// the relative-pose Jacobian used to map the window covariance onto T_B0_B1.
#include <gtest/gtest.h>

#include <random>

#include "vio_factors.h"

namespace superodom::visual {
namespace {

Eigen::Matrix<double, 7, 1> randomPose(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  Eigen::Matrix<double, 7, 1> x;
  x << n(rng), n(rng), n(rng), q.x(), q.y(), q.z(), q.w();
  return x;
}

TEST(VioJacobians, PoseManifoldPlusAndMinus) {
  std::mt19937 rng(11);
  PoseManifold M;
  for (int trial = 0; trial < 20; ++trial) {
    const auto x = randomPose(rng);
    Eigen::Matrix<double, 7, 6, Eigen::RowMajor> J;
    M.PlusJacobian(x.data(), J.data());
    for (int k = 0; k < 6; ++k) {
      const double h = 1e-6;
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      Eigen::Matrix<double, 7, 1> a, b;
      d(k) = h;
      M.Plus(x.data(), d.data(), a.data());
      d(k) = -h;
      M.Plus(x.data(), d.data(), b.data());
      EXPECT_LT(((a - b) / (2 * h) - J.col(k)).norm(), 1e-8);
    }
    // Minus(Plus(x, d), x) == d and MinusJacobian * PlusJacobian == I.
    Eigen::Matrix<double, 6, 1> d;
    d << 0.1, -0.2, 0.3, 0.05, -0.04, 0.02;
    Eigen::Matrix<double, 7, 1> y;
    Eigen::Matrix<double, 6, 1> back;
    M.Plus(x.data(), d.data(), y.data());
    M.Minus(y.data(), x.data(), back.data());
    EXPECT_LT((back - d).norm(), 1e-12);
    Eigen::Matrix<double, 6, 7, Eigen::RowMajor> Jm;
    M.MinusJacobian(x.data(), Jm.data());
    EXPECT_LT((Jm * J - Eigen::Matrix<double, 6, 6>::Identity()).norm(), 1e-12);
  }
}

TEST(VioJacobians, RelativePoseJacobian) {
  std::mt19937 rng(12);
  PoseManifold M;
  auto rel = [](const Eigen::Matrix<double, 7, 1>& a, const Eigen::Matrix<double, 7, 1>& b) {
    const Eigen::Quaterniond qa(a(6), a(3), a(4), a(5)), qb(b(6), b(3), b(4), b(5));
    Eigen::Matrix<double, 7, 1> r;
    const Eigen::Vector3d p = qa.conjugate() * (b.head<3>() - a.head<3>());
    const Eigen::Quaterniond q = qa.conjugate() * qb;
    r << p, q.x(), q.y(), q.z(), q.w();
    return r;
  };
  for (int trial = 0; trial < 20; ++trial) {
    const auto xi = randomPose(rng), xj = randomPose(rng);
    const Eigen::Quaterniond qi(xi(6), xi(3), xi(4), xi(5)), qj(xj(6), xj(3), xj(4), xj(5));
    const auto J = relativePoseJacobian(xi.head<3>(), qi, xj.head<3>(), qj);
    const auto r0 = rel(xi, xj);
    for (int k = 0; k < 12; ++k) {
      const double h = 1e-6;
      Eigen::Matrix<double, 6, 1> num;
      Eigen::Matrix<double, 6, 1> out[2];
      for (int s = 0; s < 2; ++s) {
        Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
        d(k % 6) = s ? -h : h;
        Eigen::Matrix<double, 7, 1> a = xi, b = xj;
        if (k < 6)
          M.Plus(xi.data(), d.data(), a.data());
        else
          M.Plus(xj.data(), d.data(), b.data());
        const auto r = rel(a, b);
        M.Minus(r.data(), r0.data(), out[s].data());
      }
      num = (out[0] - out[1]) / (2 * h);
      EXPECT_LT((num - J.col(k)).norm(), 1e-6) << "column " << k;
    }
  }
}

}  // namespace
}  // namespace superodom::visual
