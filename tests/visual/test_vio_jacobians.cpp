// Analytic Jacobians of the back end against central differences: PoseManifold Plus/Minus, the
// relative-pose Jacobian used to map the window covariance onto T_B0_B1, and the analytic
// reprojection cost (tangent Jacobians, and the ambient ones Ceres sees).
#include <gtest/gtest.h>

#include <random>

#include "vio_factors.h"
#include "visual_odometry.h"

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

TEST(VioJacobians, ReprojectionCostMatchesNumericAndAutoDiffReference) {
  std::mt19937 rng(13);
  std::normal_distribution<double> n(0, 1);
  PoseManifold M;
  Eigen::Isometry3d T_B_C = Eigen::Isometry3d::Identity();
  T_B_C.linear() = (Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitZ()) *
                    Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()) *
                    Eigen::AngleAxisd(0.03, Eigen::Vector3d(1, 2, 3).normalized()))
                       .toRotationMatrix();
  T_B_C.translation() = Eigen::Vector3d(0.12, -0.03, 0.05);
  for (int trial = 0; trial < 20; ++trial) {
    auto xa = randomPose(rng);
    // Keyframe k close to a (a small motion), so that the landmark stays in front of both.
    Eigen::Matrix<double, 6, 1> d;
    for (int i = 0; i < 6; ++i) d(i) = 0.1 * n(rng);
    Eigen::Matrix<double, 7, 1> xk;
    M.Plus(xa.data(), d.data(), xk.data());
    const Eigen::Vector2d m_a(0.3 * n(rng), 0.3 * n(rng)), m_k(0.3 * n(rng), 0.3 * n(rng));
    double rho = 1.0 / (3.0 + std::abs(n(rng)));
    const double w = 330.0;
    ReprojectionCost cost(m_a, m_k, T_B_C, T_B_C, w);
    const double* x[3] = {xa.data(), xk.data(), &rho};
    Eigen::Vector2d r;
    Eigen::Matrix<double, 2, 6> Ja, Jk;
    Eigen::Vector2d Jr;
    ASSERT_TRUE(cost.evaluateTangent(x, r.data(), &Ja, &Jk, &Jr));
    // Residual equals the templated (AutoDiff-able) reference functor.
    ReprojectionFactor ref(m_a, m_k, T_B_C, T_B_C, w);
    Eigen::Vector2d r_ref;
    ref(xa.data(), xk.data(), &rho, r_ref.data());
    EXPECT_LT((r - r_ref).norm(), 1e-9);
    // Tangent Jacobians against central differences through PoseManifold::Plus.
    const double h = 1e-6;
    for (int b = 0; b < 2; ++b) {
      for (int k = 0; k < 6; ++k) {
        Eigen::Vector2d out[2];
        for (int s = 0; s < 2; ++s) {
          Eigen::Matrix<double, 6, 1> dd = Eigen::Matrix<double, 6, 1>::Zero();
          dd(k) = s ? -h : h;
          Eigen::Matrix<double, 7, 1> a = xa, kk = xk;
          if (b == 0)
            M.Plus(xa.data(), dd.data(), a.data());
          else
            M.Plus(xk.data(), dd.data(), kk.data());
          const double* xp[3] = {a.data(), kk.data(), &rho};
          cost.evaluateTangent(xp, out[s].data(), nullptr, nullptr, nullptr);
        }
        const Eigen::Vector2d num = (out[0] - out[1]) / (2 * h);
        const Eigen::Vector2d ana =
            b == 0 ? Eigen::Vector2d(Ja.col(k)) : Eigen::Vector2d(Jk.col(k));
        EXPECT_LT((num - ana).norm(), 1e-5 * std::max(1.0, ana.norm()))
            << "block " << b << " col " << k;
      }
    }
    {
      Eigen::Vector2d out[2];
      for (int s = 0; s < 2; ++s) {
        double rr = rho + (s ? -h : h);
        const double* xp[3] = {xa.data(), xk.data(), &rr};
        cost.evaluateTangent(xp, out[s].data(), nullptr, nullptr, nullptr);
      }
      EXPECT_LT(((out[0] - out[1]) / (2 * h) - Jr).norm(), 1e-5 * std::max(1.0, Jr.norm()));
    }
    // Ambient Jacobians (what Ceres gets) times PlusJacobian reproduce the tangent ones.
    Eigen::Matrix<double, 2, 7, Eigen::RowMajor> Aa, Ak;
    Eigen::Vector2d Ar, r2;
    double* jac[3] = {Aa.data(), Ak.data(), Ar.data()};
    ASSERT_TRUE(cost.Evaluate(x, r2.data(), jac));
    Eigen::Matrix<double, 7, 6, Eigen::RowMajor> Pa, Pk;
    M.PlusJacobian(xa.data(), Pa.data());
    M.PlusJacobian(xk.data(), Pk.data());
    EXPECT_LT((Aa * Pa - Ja).norm(), 1e-9 * std::max(1.0, Ja.norm()));
    EXPECT_LT((Ak * Pk - Jk).norm(), 1e-9 * std::max(1.0, Jk.norm()));
    EXPECT_LT((Ar - Jr).norm(), 1e-12 * std::max(1.0, Jr.norm()));
    EXPECT_LT((r2 - r).norm(), 1e-12);
  }
}

// The covariance of a factor moved onto other end times, T' = A T B (visual_odometry.h):
// retimeJacobian against central differences over T's tangent [dp, dtheta] (right).
TEST(VioJacobians, RetimeJacobianMatchesNumeric) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto randomPose = [&](double t_scale, double r_scale) {
    const Eigen::Vector3d w(u(rng), u(rng), u(rng));
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(r_scale * w.norm(), w.normalized()).toRotationMatrix();
    T.translation() = t_scale * Eigen::Vector3d(u(rng), u(rng), u(rng));
    return T;
  };
  for (int trial = 0; trial < 5; ++trial) {
    // End pieces of ~10 ms of walking, a keyframe interval of ~0.25 s (and larger).
    const Eigen::Isometry3d A = randomPose(0.05, 0.2), T = randomPose(0.5, 0.8),
                            B = randomPose(0.05, 0.2);
    const Eigen::Isometry3d M0 = A * T * B;
    const Eigen::Matrix<double, 6, 6> J = retimeJacobian(A, T, B);
    const double h = 1e-6;
    const auto tangentOf = [&](const Eigen::Matrix<double, 6, 1>& d) {
      Eigen::Isometry3d Tp = T;
      Tp.translation() += d.head<3>();
      Tp.linear() = T.linear() * expQuat<double>(d.tail<3>()).toRotationMatrix();
      const Eigen::Isometry3d M = A * Tp * B;
      const Eigen::AngleAxisd dR(M0.linear().transpose() * M.linear());
      Eigen::Matrix<double, 6, 1> e;
      e << M.translation() - M0.translation(), dR.angle() * dR.axis();
      return e;
    };
    for (int k = 0; k < 6; ++k) {
      const Eigen::Matrix<double, 6, 1> d = h * Eigen::Matrix<double, 6, 1>::Unit(k);
      const Eigen::Matrix<double, 6, 1> col = (tangentOf(d) - tangentOf(-d)) / (2 * h);
      EXPECT_LT((J.col(k) - col).norm(), 1e-6) << "trial " << trial << " column " << k;
    }
  }
}

}  // namespace
}  // namespace superodom::visual
