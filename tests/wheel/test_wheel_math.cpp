// The wheel plugin's maths, linked from its sources: every analytic Jacobian against central
// differences, the constant-twist step against fine Euler integration, and the propagated
// covariance against a Monte-Carlo simulation of the same noise model (fixed seed).
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>

#include "plugins/wheel/slip_detector.h"
#include "plugins/wheel/wheel_odometry.h"

namespace superodom::wheel {
namespace {

using Vector6 = Eigen::Matrix<double, 6, 1>;

// The ABI's perturbation: t + dp, R * Exp(dtheta).
Pose perturb(const Pose& T, const Vector6& xi) {
  return {T.R * expSO3(xi.tail<3>()), T.t + xi.head<3>()};
}
// Its inverse: the tangent vector taking `ref` to `T`.
Vector6 tangent(const Pose& T, const Pose& ref) {
  Vector6 xi;
  xi.head<3>() = T.t - ref.t;
  xi.tail<3>() = logSO3(ref.R.transpose() * T.R);
  return xi;
}

// Central-difference Jacobian of f: R^6 -> SE(3) at 0, in the ABI tangent.
template <class F>
Matrix6 numericJacobian(F f) {
  const double h = 1e-6;
  const Pose f0 = f(Vector6::Zero());
  Matrix6 J;
  for (int i = 0; i < 6; ++i) {
    Vector6 d = Vector6::Zero();
    d[i] = h;
    J.col(i) = (tangent(f(d), f0) - tangent(f(-d), f0)) / (2 * h);
  }
  return J;
}

Pose randomPose(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  return {expSO3(Eigen::Vector3d(u(rng), u(rng), u(rng)) * 1.5),
          Eigen::Vector3d(u(rng), u(rng), u(rng)) * 2.0};
}

TEST(WheelMath, ExpLogRoundTrip) {
  std::mt19937 rng(1);
  for (int k = 0; k < 20; ++k) {
    std::uniform_real_distribution<double> u(-1.5, 1.5);
    const Eigen::Vector3d phi(u(rng), u(rng), u(rng));
    EXPECT_LT((logSO3(expSO3(phi)) - phi).norm(), 1e-12);
    EXPECT_LT(
        (expSO3(phi) - Eigen::Matrix3d(Eigen::AngleAxisd(phi.norm(), phi.normalized()))).norm(),
        1e-12);
  }
}

TEST(WheelMath, ConstantTwistStepMatchesFineEulerIntegration) {
  const Eigen::Vector3d v(0.9, 0.1, -0.05), w(0.2, -0.3, 1.1);
  const double T = 1.3;
  const int n = 200000;
  Pose X;
  for (int i = 0; i < n; ++i) X = X * Pose{expSO3(w * T / n), v * T / n};
  EXPECT_LT((leftJacobianSO3(w * T) * v * T - X.t).norm(), 1e-5);
  EXPECT_LT((expSO3(w * T) - X.R).norm(), 1e-9);
  // And the small-angle branch agrees with the closed form just above its threshold.
  const Eigen::Vector3d tiny(3e-6, -2e-6, 4e-6), small(3e-5, -2e-5, 4e-5);
  EXPECT_LT((leftJacobianSO3(small) - leftJacobianSO3(small * (1 + 1e-9))).norm(), 1e-12);
  EXPECT_LT((leftJacobianSO3(tiny) - Eigen::Matrix3d::Identity() - 0.5 * skew(tiny)).norm(), 1e-10);
}

TEST(WheelMath, SensorToBodyJacobianMatchesNumeric) {
  std::mt19937 rng(2);
  for (int k = 0; k < 10; ++k) {
    const Pose T_S = randomPose(rng), T_B_S = randomPose(rng);
    const Matrix6 J = sensorToBodyJacobian(T_S, T_B_S);
    const Matrix6 Jn = numericJacobian(
        [&](const Vector6& xi) { return T_B_S * perturb(T_S, xi) * T_B_S.inverse(); });
    EXPECT_LT((J - Jn).norm(), 1e-6) << "J=\n" << J << "\nnumeric=\n" << Jn;
  }
}

TEST(WheelMath, PredictedRelativePoseJacobiansMatchNumeric) {
  std::mt19937 rng(3);
  for (int k = 0; k < 10; ++k) {
    const Pose T0 = randomPose(rng), T1 = randomPose(rng);
    Matrix6 J0, J1;
    predictedRelativePoseJacobians(T0, T1, &J0, &J1);
    const Matrix6 J0n =
        numericJacobian([&](const Vector6& xi) { return perturb(T0, xi).inverse() * T1; });
    const Matrix6 J1n =
        numericJacobian([&](const Vector6& xi) { return T0.inverse() * perturb(T1, xi); });
    EXPECT_LT((J0 - J0n).norm(), 1e-6);
    EXPECT_LT((J1 - J1n).norm(), 1e-6);
  }
}

TEST(WheelMath, StepJacobiansMatchNumeric) {
  std::mt19937 rng(4);
  for (int k = 0; k < 10; ++k) {
    const Pose Tk = randomPose(rng), step = randomPose(rng);
    Matrix6 F, G;
    stepJacobians(Tk.R, step.t, step.R, &F, &G);
    const Matrix6 Fn = numericJacobian([&](const Vector6& xi) { return perturb(Tk, xi) * step; });
    const Matrix6 Gn = numericJacobian([&](const Vector6& n) { return Tk * perturb(step, n); });
    EXPECT_LT((F - Fn).norm(), 1e-6);
    EXPECT_LT((G - Gn).norm(), 1e-6);
  }
}

// The first-order covariance of a 40-step curved drive agrees with 4000 simulated drives whose
// every step is corrupted by noise drawn from the model's own step covariance.
TEST(WheelMath, PropagatedCovarianceMatchesMonteCarlo) {
  WheelNoiseModel model;
  model.use_message_covariance = false;
  model.forward_sigma_per_sqrt_m = 0.05;
  model.yaw_sigma_per_sqrt_m = 0.02;
  model.yaw_sigma_per_sqrt_rad = 0.05;
  WheelOdometryIntegrator integ(model);
  BodyTwist twist;
  twist.v_S = Eigen::Vector3d(1.0, 0.0, 0.0);
  twist.w_S = Eigen::Vector3d(0.0, 0.0, 0.6);
  const double dt = 0.05;
  const int steps = 40;
  integ.reset(twist);
  for (int k = 0; k < steps; ++k) integ.integrate(twist, dt);
  const Matrix6 P = integ.propagatedCovariance();

  const Pose step{expSO3(twist.w_S * dt), leftJacobianSO3(twist.w_S * dt) * twist.v_S * dt};
  const Matrix6 Q = integ.stepNoise(twist, twist.v_S.norm() * dt, (twist.w_S * dt).norm(), dt);
  const Eigen::LLT<Matrix6> llt(Q + 1e-30 * Matrix6::Identity());
  const Matrix6 L = llt.matrixL();
  std::mt19937 rng(5);
  std::normal_distribution<double> normal;
  const int samples = 4000;
  Matrix6 S = Matrix6::Zero();
  for (int s = 0; s < samples; ++s) {
    Pose X;
    for (int k = 0; k < steps; ++k) {
      Vector6 z;
      for (int i = 0; i < 6; ++i) z[i] = normal(rng);
      X = X * perturb(step, L * z);
    }
    const Vector6 e = tangent(X, integ.T_S0_S());
    S += e * e.transpose() / samples;
  }
  // Compare the observed block (x, y, yaw): 4000 samples give ~2.2 % standard error on a
  // variance, so 10 % of the largest entry bounds every entry.
  const int idx[3] = {0, 1, 5};
  double max_entry = 0;
  for (int i : idx)
    for (int j : idx) max_entry = std::max(max_entry, std::abs(P(i, j)));
  for (int i : idx)
    for (int j : idx) EXPECT_NEAR(S(i, j), P(i, j), 0.1 * max_entry) << "entry " << i << "," << j;
  EXPECT_NEAR(S(0, 0), P(0, 0), 0.1 * P(0, 0));
  EXPECT_NEAR(S(5, 5), P(5, 5), 0.1 * P(5, 5));
}

TEST(WheelMath, EncodersToTwist) {
  // 0.165 m wheels, 0.555 m track (a Husky-like base): left 2 rad/s, right 4 rad/s.
  const BodyTwist t = twistFromEncoders(2.0, 4.0, 0.165, 0.555);
  EXPECT_NEAR(t.v_S.x(), 0.165 * 3.0, 1e-12);
  EXPECT_NEAR(t.w_S.z(), 0.165 * 2.0 / 0.555, 1e-12);
  EXPECT_EQ(t.v_S.tail<2>().norm() + t.w_S.head<2>().norm(), 0.0);
  EXPECT_THROW(twistFromEncoders(1, 1, 0.0, 0.5), std::invalid_argument);
}

TEST(WheelMath, CalibrationScalesTwistAndCovariance) {
  BodyTwist t;
  t.v_S = Eigen::Vector3d(1.0, 0.1, 0.0);
  t.w_S = Eigen::Vector3d(0.01, 0.02, 0.5);
  // A full covariance with correlations between speed and yaw rate.
  Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Identity();
  A(5, 0) = 0.3;
  A(1, 5) = -0.2;
  t.covariance = 0.01 * A * A.transpose();
  const BodyTwist c = calibrated(t, WheelCalibration{0.97, 1.06});
  EXPECT_NEAR((c.v_S - 0.97 * t.v_S).norm(), 0.0, 1e-15);
  EXPECT_NEAR((c.w_S - Eigen::Vector3d(0.01, 0.02, 1.06 * 0.5)).norm(), 0.0, 1e-15);
  // Sigma' = D Sigma D: variances scale by k^2, cross terms by the product of their scales.
  EXPECT_NEAR(c.covariance(0, 0), 0.97 * 0.97 * t.covariance(0, 0), 1e-15);
  EXPECT_NEAR(c.covariance(5, 5), 1.06 * 1.06 * t.covariance(5, 5), 1e-15);
  EXPECT_NEAR(c.covariance(0, 5), 0.97 * 1.06 * t.covariance(0, 5), 1e-15);
  EXPECT_NEAR(c.covariance(3, 4), t.covariance(3, 4), 1e-15);
  // Monte-Carlo: scaling samples of the twist reproduces the mapped covariance.
  std::mt19937 rng(11);
  std::normal_distribution<double> n01;
  const Eigen::Matrix<double, 6, 6> L = t.covariance.llt().matrixL();
  Eigen::Matrix<double, 6, 6> S = Eigen::Matrix<double, 6, 6>::Zero();
  const int num = 20000;
  for (int k = 0; k < num; ++k) {
    Eigen::Matrix<double, 6, 1> z;
    for (int i = 0; i < 6; ++i) z[i] = n01(rng);
    const Eigen::Matrix<double, 6, 1> e = L * z;
    BodyTwist s = t;
    s.v_S += e.head<3>();
    s.w_S += e.tail<3>();
    const BodyTwist cs = calibrated(s, WheelCalibration{0.97, 1.06});
    Eigen::Matrix<double, 6, 1> d;
    d << cs.v_S - c.v_S, cs.w_S - c.w_S;
    S += d * d.transpose() / num;
  }
  EXPECT_LT((S - c.covariance).cwiseAbs().maxCoeff(), 0.05 * c.covariance.diagonal().maxCoeff());
  // The identity calibration changes nothing; a non-positive scale is a precondition error.
  const BodyTwist same = calibrated(t, WheelCalibration{});
  EXPECT_EQ((same.covariance - t.covariance).norm() + (same.w_S - t.w_S).norm(), 0.0);
  EXPECT_THROW(calibrated(t, WheelCalibration{0.0, 1.0}), std::invalid_argument);
  EXPECT_THROW(calibrated(t, WheelCalibration{1.0, -1.0}), std::invalid_argument);
}

TEST(WheelMath, MahalanobisOfKnownResidual) {
  Pose a, b;
  a.t = Eigen::Vector3d(0.3, 0.0, 0.0);
  a.R = expSO3(Eigen::Vector3d(0, 0, 0.02));
  const Matrix6 Pa = Matrix6::Identity() * 0.01, Pb = Matrix6::Identity() * 0.01;
  // r = (0.3, 0, 0, 0, 0, 0.02) under 0.02 I.
  EXPECT_NEAR(mahalanobisSquared(a, Pa, b, Pb), (0.09 + 0.0004) / 0.02, 1e-9);
  EXPECT_TRUE(std::isinf(mahalanobisSquared(a, Matrix6::Zero(), b, Matrix6::Zero())));
}

TEST(WheelMath, SlipHysteresis) {
  SlipConfig cfg;
  cfg.gate_chi2 = 10.0;
  cfg.covariance_scale = 50.0;
  cfg.recovery_factors = 3;
  SlipDetector det(cfg);
  EXPECT_FALSE(det.update(5.0).slipping);
  auto v = det.update(1000.0);
  EXPECT_TRUE(v.slipping && v.changed && v.inconsistent);
  EXPECT_DOUBLE_EQ(v.inflation, 100.0);  // d2 / gate beats the configured minimum of 50
  EXPECT_DOUBLE_EQ(det.update(1.0).inflation, 50.0);
  EXPECT_TRUE(det.update(1.0).slipping);
  v = det.update(1.0);  // third consistent factor in a row
  EXPECT_FALSE(v.slipping);
  EXPECT_TRUE(v.changed);
  EXPECT_DOUBLE_EQ(v.inflation, 1.0);
  EXPECT_TRUE(det.update(std::nan("")).slipping);  // NaN statistic counts as inconsistent
}

}  // namespace
}  // namespace superodom::wheel
