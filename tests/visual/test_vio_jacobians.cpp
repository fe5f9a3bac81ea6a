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

// The IMU end pieces of a retimed factor (visual_odometry.h): imuPiece's state Jacobian,
// imuTransition, and the composition / inversion Jacobians against central differences, and
// retimeCovariance against a Monte Carlo of the nonlinear pieces.
namespace {
ImuDelta randomDelta(std::mt19937& rng, double dt) {
  std::uniform_real_distribution<double> u(-1, 1);
  const auto v3 = [&](double s) { return Eigen::Vector3d(s * u(rng), s * u(rng), s * u(rng)); };
  const auto m3 = [&](double s) {
    Eigen::Matrix3d M;
    for (int i = 0; i < 9; ++i) M.data()[i] = s * u(rng);
    return M;
  };
  ImuDelta d;
  d.dt = dt;
  d.alpha = v3(0.05);
  d.beta = v3(0.5) + Eigen::Vector3d(0, 0, 9.81 * dt);
  d.gamma = expQuat<double>(v3(0.1));
  d.gravity_W = Eigen::Vector3d(0, 0, -9.81);
  d.bias_a = v3(0.05);
  d.bias_g = v3(0.005);
  d.dalpha_dba = m3(0.5 * dt * dt);
  d.dalpha_dbg = m3(0.1 * dt * dt);
  d.dbeta_dba = m3(dt);
  d.dbeta_dbg = m3(0.2 * dt);
  d.dgamma_dbg = -dt * Eigen::Matrix3d::Identity() + m3(0.1 * dt);
  Eigen::Matrix<double, 9, 9> L;
  for (int i = 0; i < 81; ++i) L.data()[i] = 1e-3 * u(rng);
  d.covariance = L * L.transpose() + 1e-8 * Eigen::Matrix<double, 9, 9>::Identity();
  return d;
}

Eigen::Matrix<double, 6, 1> tangentBetween(const Eigen::Isometry3d& M0,
                                           const Eigen::Isometry3d& M) {
  Eigen::Matrix<double, 6, 1> e;
  e << M.translation() - M0.translation(),
      logQuat<double>(Eigen::Quaterniond(M0.linear().transpose() * M.linear()));
  return e;
}

Eigen::Isometry3d plusTangent(const Eigen::Isometry3d& T, const Eigen::Matrix<double, 6, 1>& d) {
  Eigen::Isometry3d out = T;
  out.translation() += d.head<3>();
  out.linear() = T.linear() * expQuat<double>(d.tail<3>()).toRotationMatrix();
  return out;
}

struct State12 {
  Eigen::Matrix3d R;
  Eigen::Vector3d v, ba, bg;
  State12 plus(const Eigen::Matrix<double, 12, 1>& d) const {
    return {R * expQuat<double>(d.segment<3>(0)).toRotationMatrix(), v + d.segment<3>(3),
            ba + d.segment<3>(6), bg + d.segment<3>(9)};
  }
};
}  // namespace

TEST(VioJacobians, ImuPieceStateJacobianMatchesNumeric) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 5; ++trial) {
    const ImuDelta d = randomDelta(rng, 0.0375);
    const State12 x{expQuat<double>(Eigen::Vector3d(u(rng), u(rng), u(rng))).toRotationMatrix(),
                    Eigen::Vector3d(1.2 * u(rng), 1.2 * u(rng), 0.3 * u(rng)),
                    d.bias_a + Eigen::Vector3d(0.01 * u(rng), 0.01 * u(rng), 0.01 * u(rng)),
                    d.bias_g + Eigen::Vector3d(0.002 * u(rng), 0.002 * u(rng), 0.002 * u(rng))};
    const ImuPiece p0 = imuPiece(x.R, x.v, x.ba, x.bg, d);
    // At the linearisation biases the value is the plain formula.
    const ImuPiece pl = imuPiece(x.R, x.v, d.bias_a, d.bias_g, d);
    const double dt = d.dt;
    EXPECT_LT((pl.T.translation() -
               (x.R.transpose() * (x.v * dt + 0.5 * d.gravity_W * dt * dt) + d.alpha))
                  .norm(),
              1e-15);
    EXPECT_LT((pl.T.linear() - d.gamma.toRotationMatrix()).norm(), 1e-12);
    EXPECT_TRUE(p0.noise.isApprox(d.covariance.topLeftCorner<6, 6>()));
    const double h = 1e-6;
    for (int k = 0; k < 12; ++k) {
      const Eigen::Matrix<double, 12, 1> e = h * Eigen::Matrix<double, 12, 1>::Unit(k);
      const State12 a = x.plus(e), b = x.plus(-e);
      const Eigen::Matrix<double, 6, 1> col =
          (tangentBetween(p0.T, imuPiece(a.R, a.v, a.ba, a.bg, d).T) -
           tangentBetween(p0.T, imuPiece(b.R, b.v, b.ba, b.bg, d).T)) /
          (2 * h);
      EXPECT_LT((p0.J_state.col(k) - col).norm(), 1e-7) << "trial " << trial << " column " << k;
    }
  }
}

TEST(VioJacobians, ImuTransitionMatchesNumeric) {
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 5; ++trial) {
    const ImuDelta d = randomDelta(rng, 0.2);
    const State12 x{expQuat<double>(Eigen::Vector3d(u(rng), u(rng), u(rng))).toRotationMatrix(),
                    Eigen::Vector3d(u(rng), u(rng), u(rng)), d.bias_a, d.bias_g};
    // The state at b from the state at a (Forster eq. 33-35 with the first-order bias correction).
    const auto propagate = [&](const State12& s) {
      const Eigen::Vector3d dba = s.ba - d.bias_a, dbg = s.bg - d.bias_g;
      State12 o;
      o.R =
          s.R * (d.gamma * expQuat<double>(Eigen::Vector3d(d.dgamma_dbg * dbg))).toRotationMatrix();
      o.v = s.v + d.gravity_W * d.dt + s.R * (d.beta + d.dbeta_dba * dba + d.dbeta_dbg * dbg);
      o.ba = s.ba;
      o.bg = s.bg;
      return o;
    };
    const auto errorOf = [&](const State12& o, const State12& s) {
      Eigen::Matrix<double, 12, 1> e;
      e << logQuat<double>(Eigen::Quaterniond(o.R.transpose() * s.R)), s.v - o.v, s.ba - o.ba,
          s.bg - o.bg;
      return e;
    };
    Eigen::Matrix<double, 12, 6> N;
    const Matrix12d F = imuTransition(x.R, d, &N);
    const State12 xb = propagate(x);
    const double h = 1e-6;
    for (int k = 0; k < 12; ++k) {
      const Eigen::Matrix<double, 12, 1> e = h * Eigen::Matrix<double, 12, 1>::Unit(k);
      const Eigen::Matrix<double, 12, 1> col =
          (errorOf(xb, propagate(x.plus(e))) - errorOf(xb, propagate(x.plus(-e)))) / (2 * h);
      EXPECT_LT((F.col(k) - col).norm(), 1e-7) << "trial " << trial << " column " << k;
    }
    // gamma's noise on the right of the attitude, beta's added to the velocity through R_WA.
    EXPECT_TRUE((N.block<3, 3>(0, 0).isIdentity()));
    EXPECT_TRUE((N.block<3, 3>(3, 3).isApprox(x.R)));
  }
}

TEST(VioJacobians, ComposeAndInverseJacobiansMatchNumeric) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto randomPose = [&](double ts, double rs) {
    Eigen::Matrix<double, 6, 1> d;
    d << ts * u(rng), ts * u(rng), ts * u(rng), rs * u(rng), rs * u(rng), rs * u(rng);
    return plusTangent(Eigen::Isometry3d::Identity(), d);
  };
  for (int trial = 0; trial < 5; ++trial) {
    const Eigen::Isometry3d A = randomPose(0.05, 0.2), T = randomPose(0.5, 0.8),
                            B = randomPose(0.05, 0.2);
    const Eigen::Isometry3d M0 = A * T * B;
    const auto JA = composeJacobianA(A, T * B), JB = composeJacobianB(A * T),
               JI = inverseJacobian(A);
    const double h = 1e-6;
    for (int k = 0; k < 6; ++k) {
      const Eigen::Matrix<double, 6, 1> d = h * Eigen::Matrix<double, 6, 1>::Unit(k);
      const Eigen::Matrix<double, 6, 1> cA = (tangentBetween(M0, plusTangent(A, d) * T * B) -
                                              tangentBetween(M0, plusTangent(A, -d) * T * B)) /
                                             (2 * h);
      const Eigen::Matrix<double, 6, 1> cB = (tangentBetween(M0, A * T * plusTangent(B, d)) -
                                              tangentBetween(M0, A * T * plusTangent(B, -d))) /
                                             (2 * h);
      const Eigen::Matrix<double, 6, 1> cI =
          (tangentBetween(A.inverse(), plusTangent(A, d).inverse()) -
           tangentBetween(A.inverse(), plusTangent(A, -d).inverse())) /
          (2 * h);
      EXPECT_LT((JA.col(k) - cA).norm(), 1e-7) << "trial " << trial << " column " << k;
      EXPECT_LT((JB.col(k) - cB).norm(), 1e-7) << "trial " << trial << " column " << k;
      EXPECT_LT((JI.col(k) - cI).norm(), 1e-7) << "trial " << trial << " column " << k;
    }
  }
}

// A factor over image times [t0, t1] moved to sweep stamps [s0, s1] with s0 > t0 (piece A used
// inverted) and s1 > t1: the covariance the pieces add, against samples of the host's state error
// at a_0 = t0 carried to a_1 = t1 by the IMU (plus that interval's noise) and of the pieces' noise.
TEST(VioJacobians, RetimeCovarianceMatchesMonteCarlo) {
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> n01(0, 1);
  const ImuDelta dA = randomDelta(rng, 0.0375), dB = randomDelta(rng, 0.0375),
                 d01 = randomDelta(rng, 0.2);
  const State12 x0{expQuat<double>(Eigen::Vector3d(0.1, -0.2, 0.7)).toRotationMatrix(),
                   Eigen::Vector3d(1.1, 0.2, -0.05), dA.bias_a, dA.bias_g};
  // The host's predicted covariance: a few cm/s, mrad, and bias sigmas, correlated.
  Eigen::Matrix<double, 12, 12> L = Eigen::Matrix<double, 12, 12>::Zero();
  const double sig[12] = {0.01, 0.01, 0.002, 0.04,  0.01,  0.01,
                          0.02, 0.02, 0.02,  0.002, 0.002, 0.002};
  for (int i = 0; i < 12; ++i) {
    L(i, i) = sig[i];
    for (int j = 0; j < i; ++j) L(i, j) = 0.3 * sig[i] * u(rng);
  }
  const Matrix12d P0 = L * L.transpose();
  Eigen::Matrix<double, 12, 6> N;
  const Matrix12d Phi = imuTransition(x0.R, d01, &N);
  const Eigen::Matrix<double, 6, 6> Qgb = d01.covariance.bottomRightCorner<6, 6>();
  const Matrix12d Q01 = N * Qgb * N.transpose();
  // State at a_1 (the nominal one carried by the delta; biases unchanged).
  const State12 x1{x0.R * d01.gamma.toRotationMatrix(),
                   x0.v + d01.gravity_W * d01.dt + x0.R * d01.beta, dB.bias_a, dB.bias_g};
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = expQuat<double>(Eigen::Vector3d(0.02, 0.05, -0.1)).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.25, 0.02, -0.01);
  const auto pieceAt = [&](const State12& s, const ImuDelta& d) {
    return imuPiece(s.R, s.v, s.ba, s.bg, d);
  };
  const ImuPiece pA = pieceAt(x0, dA), pB = pieceAt(x1, dB);
  const Eigen::Isometry3d A = pA.T.inverse(), B = pB.T, M0 = A * T * B;
  ImuPiece pc[2] = {pA, pB};
  const Eigen::Matrix<double, 6, 6> K[2] = {composeJacobianA(A, T * B) * inverseJacobian(pA.T),
                                            composeJacobianB(A * T)};
  const Eigen::Matrix<double, 6, 6> S = retimeCovariance(pc, K, P0, Phi, Q01);
  // Monte Carlo.
  const Eigen::Matrix<double, 6, 6> LA = pA.noise.llt().matrixL(), LB = pB.noise.llt().matrixL();
  const Eigen::Matrix<double, 6, 6> LQ = Qgb.llt().matrixL();
  const int n = 40000;
  Eigen::Matrix<double, 6, 6> S_mc = Eigen::Matrix<double, 6, 6>::Zero();
  const auto g12 = [&]() {
    Eigen::Matrix<double, 12, 1> z;
    for (int i = 0; i < 12; ++i) z(i) = n01(rng);
    return z;
  };
  const auto g6 = [&]() {
    Eigen::Matrix<double, 6, 1> z;
    for (int i = 0; i < 6; ++i) z(i) = n01(rng);
    return z;
  };
  for (int i = 0; i < n; ++i) {
    const Eigen::Matrix<double, 12, 1> e0 = L * g12();
    const Eigen::Matrix<double, 12, 1> e1 = Phi * e0 + N * (LQ * g6());
    const Eigen::Isometry3d a = plusTangent(pieceAt(x0.plus(e0), dA).T, LA * g6()).inverse();
    const Eigen::Isometry3d b = plusTangent(pieceAt(x1.plus(e1), dB).T, LB * g6());
    const Eigen::Matrix<double, 6, 1> e = tangentBetween(M0, a * T * b);
    S_mc += e * e.transpose() / n;
  }
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(S_mc(i, i), S(i, i), 0.05 * S(i, i)) << "diagonal " << i;
  // Correlation structure: whitened by S, the sample covariance is the identity within sampling.
  const Eigen::Matrix<double, 6, 6> Li =
      S.llt().matrixL().solve(Eigen::Matrix<double, 6, 6>::Identity());
  EXPECT_LT((Li * S_mc * Li.transpose() - Eigen::Matrix<double, 6, 6>::Identity()).norm(), 0.1);
  // The two ends' state errors are not independent: treated as such the covariance differs.
  Matrix12d P1 = Phi * P0 * Phi.transpose() + Q01;
  const Eigen::Matrix<double, 6, 12> M0j = K[0] * pA.J_state, M1j = K[1] * pB.J_state;
  const Eigen::Matrix<double, 6, 6> S_ind =
      M0j * P0 * M0j.transpose() + M1j * P1 * M1j.transpose() + K[0] * pA.noise * K[0].transpose() +
      K[1] * pB.noise * K[1].transpose();
  EXPECT_GT((Li * S_ind * Li.transpose() - Eigen::Matrix<double, 6, 6>::Identity()).norm(), 0.2);
}

}  // namespace superodom::visual
