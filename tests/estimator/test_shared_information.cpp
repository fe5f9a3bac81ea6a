// weighting.shared_information (core/estimator/shared_information.h): the composition of
// relative poses against numerical differentiation, and the ellipsoidal / covariance
// intersection discounts against their closed forms.
#include "core/estimator/shared_information.h"
#include "core/imu/so3.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

namespace superodom {
namespace {

RelativePoseEstimate pose(const Eigen::Vector3d& t, const Eigen::Vector3d& rotvec) {
  RelativePoseEstimate e;
  e.t = t;
  e.q = Eigen::Quaterniond(so3::Exp(rotvec));
  return e;
}

// Tangent [dp_B0, dtheta] of b relative to a (t_b = t_a + dp, R_b = R_a Exp(dtheta)).
Eigen::Matrix<double, 6, 1> minus(const RelativePoseEstimate& b, const RelativePoseEstimate& a) {
  Eigen::Matrix<double, 6, 1> d;
  d.head<3>() = b.t - a.t;
  d.tail<3>() = so3::Log((a.q.conjugate() * b.q).toRotationMatrix());
  return d;
}

RelativePoseEstimate plus(RelativePoseEstimate a, const Eigen::Matrix<double, 6, 1>& d) {
  a.t += d.head<3>();
  a.q = (a.q * Eigen::Quaterniond(so3::Exp(Eigen::Vector3d(d.tail<3>())))).normalized();
  return a;
}

Matrix6d randomSpd(std::mt19937& rng, double lo, double hi) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), lg(std::log(lo), std::log(hi));
  Matrix6d A;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) A(r, c) = u(rng);
  Eigen::HouseholderQR<Matrix6d> qr(A);
  const Matrix6d Q = qr.householderQ();
  Eigen::Matrix<double, 6, 1> ev;
  for (int i = 0; i < 6; ++i) ev(i) = std::exp(lg(rng));
  return Q * ev.asDiagonal() * Q.transpose();
}

TEST(SharedInformation, CompositionJacobiansMatchNumericalDifferentiation) {
  const RelativePoseEstimate ab = pose({0.3, -0.1, 0.05}, {0.1, -0.2, 0.3});
  const RelativePoseEstimate bc = pose({0.2, 0.4, -0.1}, {-0.3, 0.05, 0.2});
  Matrix6d J_ab, J_bc;
  composeJacobians(ab, bc, &J_ab, &J_bc);
  const RelativePoseEstimate ac = composeRelativePoses(ab, bc);
  const double h = 1e-6;
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
    d(k) = h;
    const Eigen::Matrix<double, 6, 1> num_ab = (minus(composeRelativePoses(plus(ab, d), bc), ac) -
                                                minus(composeRelativePoses(plus(ab, -d), bc), ac)) /
                                               (2 * h);
    const Eigen::Matrix<double, 6, 1> num_bc = (minus(composeRelativePoses(ab, plus(bc, d)), ac) -
                                                minus(composeRelativePoses(ab, plus(bc, -d)), ac)) /
                                               (2 * h);
    EXPECT_LT((num_ab - J_ab.col(k)).cwiseAbs().maxCoeff(), 1e-8) << "column " << k;
    EXPECT_LT((num_bc - J_bc.col(k)).cwiseAbs().maxCoeff(), 1e-8) << "column " << k;
  }
  // Estimate: T_ac = T_ab T_bc.
  EXPECT_LT((ac.t - (ab.t + ab.q * bc.t)).norm(), 1e-15);
  EXPECT_LT(so3::Log((ac.q.conjugate() * ab.q * bc.q).toRotationMatrix()).norm(), 1e-12);
}

TEST(SharedInformation, ComposedCovarianceMatchesMonteCarlo) {
  std::mt19937 rng(3);
  RelativePoseEstimate ab = pose({1.0, 0.2, 0.0}, {0.0, 0.0, 0.4});
  RelativePoseEstimate bc = pose({0.8, -0.3, 0.1}, {0.1, 0.0, -0.2});
  ab.covariance = randomSpd(rng, 1e-6, 1e-4);
  bc.covariance = randomSpd(rng, 1e-6, 1e-4);
  const RelativePoseEstimate ac = composeRelativePoses(ab, bc);
  const Eigen::LLT<Matrix6d> la(ab.covariance), lb(bc.covariance);
  std::normal_distribution<double> n(0.0, 1.0);
  Matrix6d S = Matrix6d::Zero();
  const int N = 20000;
  for (int i = 0; i < N; ++i) {
    Eigen::Matrix<double, 6, 1> za, zb;
    for (int k = 0; k < 6; ++k) za(k) = n(rng), zb(k) = n(rng);
    const auto e =
        minus(composeRelativePoses(plus(ab, la.matrixL() * za), plus(bc, lb.matrixL() * zb)), ac);
    S += e * e.transpose() / N;
  }
  for (int k = 0; k < 6; ++k) EXPECT_NEAR(S(k, k) / ac.covariance(k, k), 1.0, 0.05) << "axis " << k;
}

TEST(SharedInformation, EllipsoidalIntersectionOfDiagonalsIsTheExcessPerAxis) {
  // Factor sigma 1 cm on every axis; reference 1 mm on x, y and the rotations, 1 m on z (blind).
  Eigen::Matrix<double, 6, 1> f, r;
  f << 1e-4, 1e-4, 1e-4, 1e-4, 4e-4, 1e-4;
  r << 1e-6, 1e-6, 1.0, 1e-6, 1e-2, 4e-4;
  const auto out = discountSharedInformation(Matrix6d(f.asDiagonal()), Matrix6d(r.asDiagonal()),
                                             SharedInformationRule::kEllipsoidalIntersection);
  const Matrix6d info = out.covariance.inverse();
  for (int i = 0; i < 6; ++i) {
    const double lambda = r(i) / f(i);  // factor-to-reference information ratio
    const double expect = std::max(lambda - 1.0, std::min(lambda, 1e-4)) / r(i);
    EXPECT_NEAR(info(i, i) / expect, 1.0, 1e-9) << "axis " << i;
  }
  // Axis 2 (reference blind): the factor keeps 1 - 1e-4 of its information. Axes 0, 1, 3:
  // the reference is 100x better, so the factor keeps 1e-4 of the reference's (= its own).
  EXPECT_NEAR(info(2, 2) * f(2), 1.0 - 1e-4, 1e-9);
  EXPECT_NEAR(info(0, 0) * f(0), 1e-4 / 1e-2, 1e-9);
  EXPECT_EQ(out.omega, 0.0);
  EXPECT_LT(out.kept_logdet, 0.0);
}

TEST(SharedInformation, DiscountNeverAddsInformationAndIsInvariantToTheBasis) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    const Matrix6d Sf = randomSpd(rng, 1e-6, 1.0), Sr = randomSpd(rng, 1e-8, 10.0);
    for (auto rule : {SharedInformationRule::kEllipsoidalIntersection,
                      SharedInformationRule::kCovarianceIntersection}) {
      const auto out = discountSharedInformation(Sf, Sr, rule);
      // Omega_f - Omega_out >= 0 (Loewner), relative to Omega_f's scale.
      const Matrix6d d = Sf.inverse() - out.covariance.inverse();
      Eigen::SelfAdjointEigenSolver<Matrix6d> es(0.5 * (d + d.transpose()));
      EXPECT_GT(es.eigenvalues().minCoeff(), -1e-9 * Sf.inverse().norm());
      // A change of basis T (e.g. another tangent convention) commutes with the rule.
      const Matrix6d T = randomSpd(rng, 0.1, 10.0);
      const auto out_t =
          discountSharedInformation(T * Sf * T.transpose(), T * Sr * T.transpose(), rule);
      const Matrix6d back = T * out.covariance * T.transpose();
      EXPECT_LT((out_t.covariance - back).norm() / back.norm(), 1e-6);
    }
  }
}

TEST(SharedInformation, CovarianceIntersectionWeightMaximisesTheFusedDeterminant) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const Matrix6d Sf = randomSpd(rng, 1e-4, 1.0), Sr = randomSpd(rng, 1e-4, 1.0);
    const auto out =
        discountSharedInformation(Sf, Sr, SharedInformationRule::kCovarianceIntersection);
    const Matrix6d Of = Sf.inverse(), Or = Sr.inverse();
    auto logdet = [&](double w) { return std::log((w * Or + (1 - w) * Of).determinant()); };
    double best_w = 0, best = -1e300;
    for (int k = 0; k <= 1000; ++k) {
      const double w = k / 1000.0;
      if (logdet(w) > best) best = logdet(w), best_w = w;
    }
    EXPECT_NEAR(out.omega, best_w, 2e-3);
    // The kept information is (1 - w) times the ellipsoidal excess.
    const auto ei =
        discountSharedInformation(Sf, Sr, SharedInformationRule::kEllipsoidalIntersection);
    if (out.omega < 0.99) {
      const Matrix6d a = ei.covariance.inverse() * (1 - out.omega);
      const Matrix6d b = out.covariance.inverse();
      // Equal on the directions where the factor has the larger information.
      Eigen::GeneralizedSelfAdjointEigenSolver<Matrix6d> g(Of, Or);
      for (int i = 0; i < 6; ++i) {
        if (g.eigenvalues()(i) < 1.01) continue;
        const Eigen::Matrix<double, 6, 1> v = g.eigenvectors().col(i);
        EXPECT_NEAR(v.dot(b * v) / v.dot(a * v), 1.0, 1e-6);
      }
    }
  }
}

TEST(SharedInformation, EqualInformationLeavesNone) {
  std::mt19937 rng(5);
  const Matrix6d S = randomSpd(rng, 1e-6, 1e-2);
  const auto out = discountSharedInformation(S, S, SharedInformationRule::kEllipsoidalIntersection);
  // lambda = 1 everywhere: 1e-4 of the reference's information is kept.
  EXPECT_LT((out.covariance - 1e4 * S).norm() / (1e4 * S.norm()), 1e-9);
  EXPECT_NEAR(out.kept_logdet, 6 * std::log(1e-4), 1e-9);
}

}  // namespace
}  // namespace superodom
