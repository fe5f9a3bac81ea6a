// The slip detector's IMU prediction of T_B0_B1 from the state at t0 and the preintegrated delta
// (imuRelativePose): exact on a delta built from a known motion, its 6x15 Jacobian against
// central differences, and its covariance against a Monte-Carlo run (fixed seed).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "plugins/wheel/slip_detector.h"

namespace superodom::wheel {
namespace {

using Vector6 = Eigen::Matrix<double, 6, 1>;
using Vector15 = Eigen::Matrix<double, 15, 1>;

Vector6 tangent(const Pose& T, const Pose& ref) {
  Vector6 xi;
  xi.head<3>() = T.t - ref.t;
  xi.tail<3>() = logSO3(ref.R.transpose() * T.R);
  return xi;
}

// The state error of the ABI tangent [dp_W, dtheta_B, dv_W, db_a, db_g] applied to x.
ImuStateAtT0 perturb(ImuStateAtT0 x, const Vector15& e) {
  x.T_W_B.t += e.segment<3>(0);
  x.T_W_B.R = x.T_W_B.R * expSO3(e.segment<3>(3));
  x.v_W += e.segment<3>(6);
  x.b_a += e.segment<3>(9);
  x.b_g += e.segment<3>(12);
  return x;
}

// A tilted, moving state and a 0.1 s delta with non-trivial bias Jacobians, linearised at
// biases different from the state's (so the first-order correction is exercised).
void example(ImuStateAtT0* x0, ImuDelta* d) {
  x0->T_W_B.R = expSO3(Eigen::Vector3d(0.05, -0.08, 1.1));
  x0->T_W_B.t = Eigen::Vector3d(3.0, -2.0, 0.4);
  x0->v_W = Eigen::Vector3d(1.1, 0.6, -0.05);
  x0->b_a = Eigen::Vector3d(0.02, -0.03, 0.01);
  x0->b_g = Eigen::Vector3d(0.002, 0.001, -0.003);
  Eigen::Matrix<double, 15, 15> A = Eigen::Matrix<double, 15, 15>::Random();
  x0->P = 1e-4 * (A * A.transpose()) + 1e-6 * Eigen::Matrix<double, 15, 15>::Identity();
  d->dt = 0.1;
  d->alpha = Eigen::Vector3d(0.01, 0.004, 0.049);
  d->gamma = expSO3(Eigen::Vector3d(0.002, -0.001, 0.03));
  d->b_a_lin = Eigen::Vector3d(0.01, -0.01, 0.0);
  d->b_g_lin = Eigen::Vector3d(0.0, 0.002, -0.001);
  d->d_alpha_d_ba = -0.005 * Eigen::Matrix3d::Identity() + 1e-4 * Eigen::Matrix3d::Random();
  d->d_alpha_d_bg = 2e-4 * Eigen::Matrix3d::Random();
  d->d_gamma_d_bg = -0.1 * Eigen::Matrix3d::Identity() + 1e-3 * Eigen::Matrix3d::Random();
  Matrix6 B = Matrix6::Random();
  d->cov_alpha_gamma = 1e-7 * (B * B.transpose()) + 1e-9 * Matrix6::Identity();
}

TEST(WheelImuPrediction, ExactForADeltaOfAKnownMotion) {
  // Two states of a motion and the delta that joins them (ABI: p1 = p0 + v0 dt + g dt^2/2 +
  // R0 alpha, R1 = R0 gamma), with the delta linearised at the state's biases.
  ImuStateAtT0 x0;
  ImuDelta d;
  example(&x0, &d);
  d.b_a_lin = x0.b_a;
  d.b_g_lin = x0.b_g;
  Pose T1;
  T1.R = x0.T_W_B.R * expSO3(Eigen::Vector3d(0.01, 0.02, 0.2));
  T1.t = x0.T_W_B.t + Eigen::Vector3d(0.12, 0.05, -0.01);
  d.gamma = x0.T_W_B.R.transpose() * T1.R;
  d.alpha =
      x0.T_W_B.R.transpose() * (T1.t - x0.T_W_B.t - x0.v_W * d.dt - 0.5 * d.dt * d.dt * d.g_W);
  Pose T;
  Matrix6 P;
  imuRelativePose(x0, d, &T, &P);
  const Pose truth = x0.T_W_B.inverse() * T1;
  EXPECT_LT(tangent(T, truth).norm(), 1e-12);
  // Position of B0 in W does not matter to a relative motion: no dp_W column.
  Eigen::Matrix<double, 6, 15> J;
  imuRelativePose(x0, d, &T, &P, &J);
  EXPECT_EQ(J.leftCols<3>().norm(), 0.0);
}

TEST(WheelImuPrediction, JacobianMatchesCentralDifferences) {
  ImuStateAtT0 x0;
  ImuDelta d;
  example(&x0, &d);
  Pose T0;
  Matrix6 P;
  Eigen::Matrix<double, 6, 15> J;
  imuRelativePose(x0, d, &T0, &P, &J);
  const double h = 1e-6;
  Eigen::Matrix<double, 6, 15> Jn;
  for (int i = 0; i < 15; ++i) {
    Vector15 e = Vector15::Zero();
    e[i] = h;
    Pose Tp, Tm;
    Matrix6 dummy;
    imuRelativePose(perturb(x0, e), d, &Tp, &dummy);
    imuRelativePose(perturb(x0, -e), d, &Tm, &dummy);
    Jn.col(i) = (tangent(Tp, T0) - tangent(Tm, T0)) / (2 * h);
  }
  EXPECT_LT((J - Jn).cwiseAbs().maxCoeff(), 1e-7) << "analytic\n" << J << "\nnumeric\n" << Jn;
}

TEST(WheelImuPrediction, CovarianceMatchesMonteCarlo) {
  ImuStateAtT0 x0;
  ImuDelta d;
  example(&x0, &d);
  Pose T0;
  Matrix6 P;
  imuRelativePose(x0, d, &T0, &P);
  const Eigen::Matrix<double, 15, 15> L0 = x0.P.llt().matrixL();
  const Matrix6 Ld = d.cov_alpha_gamma.llt().matrixL();
  std::mt19937 rng(7);
  std::normal_distribution<double> n01;
  const int kSamples = 20000;
  Matrix6 C = Matrix6::Zero();
  for (int k = 0; k < kSamples; ++k) {
    Vector15 z0;
    Vector6 zd;
    for (int i = 0; i < 15; ++i) z0[i] = n01(rng);
    for (int i = 0; i < 6; ++i) zd[i] = n01(rng);
    const Vector6 nd = Ld * zd;
    ImuDelta dk = d;
    dk.alpha += nd.head<3>();
    dk.gamma = d.gamma * expSO3(nd.tail<3>());  // right perturbation, as the ABI's covariance
    Pose T;
    Matrix6 dummy;
    imuRelativePose(perturb(x0, L0 * z0), dk, &T, &dummy);
    const Vector6 e = tangent(T, T0);
    C += e * e.transpose();
  }
  C /= kSamples;
  // Sampling error of a covariance entry ~ sqrt(2 / N) of its scale: 1 % at N = 20000.
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) {
      const double scale = std::sqrt(P(i, i) * P(j, j));
      EXPECT_NEAR(C(i, j), P(i, j), 0.04 * scale) << i << "," << j;
    }
  }
}

TEST(WheelSlipInflation, CoversTheWheelFactorsOwnDisagreement) {
  SlipConfig cfg;
  cfg.gate_chi2 = 10.0;
  cfg.covariance_scale = 50.0;
  SlipDetector det(cfg);
  // The IMU prediction is uncertain (d2 small) but the wheel factor is far off under its own
  // covariance (d2_wheel): inflate by d2_wheel, so r^T (k P_wheel)^-1 r = 1.
  auto v = det.update(30.0, 4000.0);
  EXPECT_TRUE(v.slipping);
  EXPECT_DOUBLE_EQ(v.inflation, 4000.0);
  EXPECT_DOUBLE_EQ(det.update(2000.0, 2500.0).inflation, 2500.0);  // d2_wheel >= d2 > d2 / gate
  EXPECT_DOUBLE_EQ(det.update(1.0, 20.0).inflation, 50.0);         // the configured minimum
  EXPECT_DOUBLE_EQ(det.update(1.0, std::nan("")).inflation, 50.0);
}

TEST(WheelSlipInflation, IsBoundedByMaxCovarianceScale) {
  SlipConfig cfg;
  cfg.gate_chi2 = 10.0;
  cfg.covariance_scale = 50.0;
  cfg.max_covariance_scale = 1e4;
  SlipDetector det(cfg);
  EXPECT_DOUBLE_EQ(det.update(30.0, 1e12).inflation, 1e4);       // a wheel spin far off its own P
  EXPECT_DOUBLE_EQ(det.update(1e9, 3.0).inflation, 1e4);         // d2 / gate = 1e8
  EXPECT_DOUBLE_EQ(det.update(30.0, 4000.0).inflation, 4000.0);  // below the bound: unchanged
  cfg.max_covariance_scale = 10.0;  // a bound below the minimum: the minimum wins
  SlipDetector low(cfg);
  EXPECT_DOUBLE_EQ(low.update(30.0, 1e12).inflation, 50.0);
}

}  // namespace
}  // namespace superodom::wheel
