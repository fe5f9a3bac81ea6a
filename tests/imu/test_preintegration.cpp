#include "core/imu/preintegration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/imu/so3.h"
#include "tests/imu/imu_sim.h"

namespace superodom {
namespace {

const Eigen::Vector3d kZero = Eigen::Vector3d::Zero();

// Closed-form deltas for a constant body rate w and constant bias-free specific force a over
// T (rotation about a fixed axis u, |w| = om):
//   beta  = [T I + (1-cos om T)/om W + (T - sin(om T)/om) W^2] a
//   alpha = [T^2/2 I + (T/om - sin(om T)/om^2) W + (T^2/2 - (1-cos om T)/om^2) W^2] a
// with W = hat(u).
void closedForm(const Eigen::Vector3d& w, const Eigen::Vector3d& a, double T,
                Eigen::Vector3d* alpha, Eigen::Vector3d* beta, Eigen::Quaterniond* gamma) {
  const double om = w.norm();
  *gamma = so3::expQuat(Eigen::Vector3d(w * T));
  if (om < 1e-12) {
    *alpha = 0.5 * T * T * a;
    *beta = T * a;
    return;
  }
  const Eigen::Matrix3d W = so3::hat(Eigen::Vector3d(w / om));
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const double c = std::cos(om * T), s = std::sin(om * T);
  *beta = (T * I + (1 - c) / om * W + (T - s / om) * W * W) * a;
  *alpha = (0.5 * T * T * I + (T / om - s / (om * om)) * W +
            (0.5 * T * T - (1 - c) / (om * om)) * W * W) *
           a;
}

struct Case {
  const char* name;
  Eigen::Vector3d w, a;
};

TEST(ImuPreintegration, ClosedFormMotionAtRates30HzTo1kHz) {
  const Case cases[] = {
      {"constant acceleration", kZero, Eigen::Vector3d(0.7, -0.4, 1.3)},
      {"constant rotation rate", Eigen::Vector3d(0.3, -0.5, 0.9), kZero},
      {"both", Eigen::Vector3d(0.3, -0.5, 0.9), Eigen::Vector3d(0.7, -0.4, 1.3)},
  };
  const Eigen::Vector3d ba(0.05, -0.02, 0.1), bg(0.01, 0.003, -0.02);
  for (const Case& c : cases) {
    for (double rate : {30.0, 100.0, 200.0, 400.0, 1000.0}) {
      const double T = 2.0;
      const int n = static_cast<int>(std::lround(T * rate));
      ImuPreintegration pre(ba, bg, test::eurocNoise());
      for (int k = 0; k < n; ++k) pre.integrate(1.0 / rate, c.a + ba, c.w + bg);
      Eigen::Vector3d alpha, beta;
      Eigen::Quaterniond gamma;
      closedForm(c.w, c.a, T, &alpha, &beta, &gamma);
      // The rotation is integrated exactly; the trapezoid rule on R a is second order:
      // error <= T^3 |w|^2 |a| / (12 rate^2)-ish, bounded here by 0.02 * T^3 |w|^2 |a| / rate^2.
      const double tol = 1e-10 + 0.02 * T * T * T * c.w.squaredNorm() * c.a.norm() / (rate * rate);
      EXPECT_NEAR(pre.deltaTime(), T, 1e-12);
      EXPECT_LT(so3::Log(Eigen::Quaterniond(gamma.inverse() * pre.gamma())).norm(), 1e-10)
          << c.name << " @" << rate;
      EXPECT_LT((pre.beta() - beta).norm(), tol) << c.name << " @" << rate;
      EXPECT_LT((pre.alpha() - alpha).norm(), tol * T) << c.name << " @" << rate;
    }
  }
}

// Preintegrates the simulated (noise-free) trajectory over [0, T] with linearisation biases.
ImuPreintegration integrateSim(const std::vector<ImuSample>& s, int64_t t1,
                               const Eigen::Vector3d& ba, const Eigen::Vector3d& bg) {
  return ImuPreintegration::fromSamples(s, 0, t1, ba, bg, test::eurocNoise());
}

TEST(ImuPreintegration, PredictsSimulatedTrajectory) {
  test::SimTrajectory traj;
  for (double rate : {30.0, 200.0, 1000.0}) {
    const auto sim = test::simulateImu(traj, rate, 1.1, test::eurocNoise(), kZero, kZero, 1, false);
    const int64_t t1 = 1000000000;
    const auto pre = integrateSim(sim.samples, t1, kZero, kZero);
    const NavState x1 = pre.predict(traj.state(0), traj.gW());
    const NavState truth = traj.state(t1);
    // Second-order scheme: errors scale with 1/rate^2 (0.2 mm at 30 Hz in this motion).
    const double tol = 1.0 / (rate * rate);
    EXPECT_LT((x1.p_W - truth.p_W).norm(), tol) << rate;
    EXPECT_LT((x1.v_W - truth.v_W).norm(), 2 * tol) << rate;
    EXPECT_LT(so3::Log(Eigen::Quaterniond(truth.q_WB.inverse() * x1.q_WB)).norm(), tol) << rate;
    EXPECT_EQ(x1.t, t1);
  }
}

TEST(ImuPreintegration, BiasJacobiansMatchNumericalReintegration) {
  test::SimTrajectory traj;
  const auto sim = test::simulateImu(traj, 200.0, 1.0, test::eurocNoise(), kZero, kZero, 2, false);
  const int64_t t1 = 1000000000;
  const Eigen::Vector3d ba0(0.02, -0.03, 0.05), bg0(0.004, -0.002, 0.003);
  const auto pre = integrateSim(sim.samples, t1, ba0, bg0);
  const double h = 1e-5;
  Eigen::Matrix3d Jaa, Jag, Jba, Jbg, Jgg;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d d = h * Eigen::Vector3d::Unit(k);
    const auto pa = integrateSim(sim.samples, t1, ba0 + d, bg0);
    const auto ma = integrateSim(sim.samples, t1, ba0 - d, bg0);
    const auto pg = integrateSim(sim.samples, t1, ba0, bg0 + d);
    const auto mg = integrateSim(sim.samples, t1, ba0, bg0 - d);
    Jaa.col(k) = (pa.alpha() - ma.alpha()) / (2 * h);
    Jba.col(k) = (pa.beta() - ma.beta()) / (2 * h);
    Jag.col(k) = (pg.alpha() - mg.alpha()) / (2 * h);
    Jbg.col(k) = (pg.beta() - mg.beta()) / (2 * h);
    Jgg.col(k) = (so3::Log(Eigen::Quaterniond(pre.gamma().inverse() * pg.gamma())) -
                  so3::Log(Eigen::Quaterniond(pre.gamma().inverse() * mg.gamma()))) /
                 (2 * h);
  }
  EXPECT_LT((pre.dAlphaDba() - Jaa).norm(), 1e-6 * std::max(1.0, Jaa.norm()));
  EXPECT_LT((pre.dBetaDba() - Jba).norm(), 1e-6 * std::max(1.0, Jba.norm()));
  EXPECT_LT((pre.dAlphaDbg() - Jag).norm(), 1e-4 * std::max(1.0, Jag.norm()));
  EXPECT_LT((pre.dBetaDbg() - Jbg).norm(), 1e-4 * std::max(1.0, Jbg.norm()));
  EXPECT_LT((pre.dGammaDbg() - Jgg).norm(), 1e-5 * std::max(1.0, Jgg.norm()));

  // First-order correction vs exact re-integration for a realistic bias change.
  const Eigen::Vector3d dba(0.03, -0.02, 0.01), dbg(0.002, 0.001, -0.003);
  ImuPreintegration re = pre;
  re.repropagate(ba0 + dba, bg0 + dbg);
  EXPECT_LT((pre.correctedAlpha(ba0 + dba, bg0 + dbg) - re.alpha()).norm(), 1e-4);
  EXPECT_LT((pre.correctedBeta(ba0 + dba, bg0 + dbg) - re.beta()).norm(), 2e-4);
  EXPECT_LT(
      so3::Log(Eigen::Quaterniond(pre.correctedGamma(bg0 + dbg).inverse() * re.gamma())).norm(),
      1e-6);
  // And the correction is a real improvement over ignoring the bias change.
  EXPECT_GT((pre.alpha() - re.alpha()).norm(),
            10 * (pre.correctedAlpha(ba0 + dba, bg0 + dbg) - re.alpha()).norm());
}

TEST(ImuPreintegration, CovarianceMatchesMonteCarlo) {
  // Noisy constant-rate samples; the linear covariance must match the sample covariance of the
  // delta errors [alpha, theta, beta] over 1000 runs (fixed seed). Noise 10x EuRoC to make the
  // errors dominate round-off; still in the linear regime.
  ImuNoise noise = test::eurocNoise();
  noise.acc_noise_density *= 10;
  noise.gyro_noise_density *= 10;
  const double rate = 200.0, dt = 1.0 / rate;
  const int steps = 200;
  test::SimTrajectory traj;
  std::vector<Eigen::Vector3d> acc(steps), gyro(steps);
  for (int k = 0; k < steps; ++k) {
    acc[k] = traj.accB(k * dt);
    gyro[k] = traj.omegaB(k * dt);
  }
  ImuPreintegration nominal(kZero, kZero, noise);
  for (int k = 0; k < steps; ++k) nominal.integrate(dt, acc[k], gyro[k]);

  std::mt19937 rng(42);
  std::normal_distribution<double> n01(0.0, 1.0);
  const int runs = 1000;
  Eigen::Matrix<double, 9, 9> S = Eigen::Matrix<double, 9, 9>::Zero();
  double nees = 0;
  const Eigen::Matrix<double, 9, 9> info = nominal.covariance().inverse();
  for (int r = 0; r < runs; ++r) {
    ImuPreintegration p(kZero, kZero, noise);
    for (int k = 0; k < steps; ++k) {
      const Eigen::Vector3d na(n01(rng), n01(rng), n01(rng)), ng(n01(rng), n01(rng), n01(rng));
      p.integrate(dt, acc[k] + noise.acc_noise_density / std::sqrt(dt) * na,
                  gyro[k] + noise.gyro_noise_density / std::sqrt(dt) * ng);
    }
    Eigen::Matrix<double, 9, 1> e;
    e << p.alpha() - nominal.alpha(),
        so3::Log(Eigen::Quaterniond(nominal.gamma().inverse() * p.gamma())),
        p.beta() - nominal.beta();
    S += e * e.transpose();
    nees += e.dot(info * e);
  }
  S /= runs;
  for (int i = 0; i < 9; ++i) {
    const double ratio = std::sqrt(S(i, i) / nominal.covariance()(i, i));
    EXPECT_GT(ratio, 0.9) << "axis " << i;
    EXPECT_LT(ratio, 1.1) << "axis " << i;
  }
  // Mean NEES of a 9-dof Gaussian is 9; 1000 runs put the 99% interval at about 9 +- 0.35.
  nees /= runs;
  EXPECT_GT(nees, 8.5);
  EXPECT_LT(nees, 9.5);
}

TEST(ImuPreintegration, IntegrateSamplesSplitsExactlyAtArbitraryTimes) {
  test::SimTrajectory traj;
  const auto sim = test::simulateImu(traj, 200.0, 2.0, test::eurocNoise(), kZero, kZero, 3, true);
  const int64_t t0 = 123456789, tm = 777777777, t1 = 1543210987;  // not on sample times
  const auto whole =
      ImuPreintegration::fromSamples(sim.samples, t0, t1, kZero, kZero, test::eurocNoise());
  const auto a =
      ImuPreintegration::fromSamples(sim.samples, t0, tm, kZero, kZero, test::eurocNoise());
  const auto b =
      ImuPreintegration::fromSamples(sim.samples, tm, t1, kZero, kZero, test::eurocNoise());
  EXPECT_NEAR(whole.deltaTime(), 1e-9 * (t1 - t0), 1e-12);
  EXPECT_NEAR(a.deltaTime() + b.deltaTime(), whole.deltaTime(), 1e-12);
  // Composition of deltas: alpha = a.alpha + a.beta dt_b + a.gamma b.alpha, etc. Exact except
  // that the split point adds one interpolated sample (midpoint rule on linear data is exact for
  // the measurement, not for the rotated force): tolerance from the 200 Hz discretisation.
  const Eigen::Vector3d alpha = a.alpha() + a.beta() * b.deltaTime() + a.gamma() * b.alpha();
  const Eigen::Vector3d beta = a.beta() + a.gamma() * b.beta();
  const Eigen::Quaterniond gamma = a.gamma() * b.gamma();
  EXPECT_LT((alpha - whole.alpha()).norm(), 1e-5);
  EXPECT_LT((beta - whole.beta()).norm(), 1e-5);
  EXPECT_LT(so3::Log(Eigen::Quaterniond(gamma.inverse() * whole.gamma())).norm(), 1e-6);
}

TEST(ImuPreintegration, RejectsBadInput) {
  ImuPreintegration p(kZero, kZero, test::eurocNoise());
  EXPECT_THROW(p.integrate(0.0, kZero, kZero), std::invalid_argument);
  EXPECT_THROW(p.integrate(-0.01, kZero, kZero), std::invalid_argument);
  EXPECT_THROW(p.integrate(0.01, Eigen::Vector3d(NAN, 0, 0), kZero), std::invalid_argument);
  std::vector<ImuSample> s(3);
  s[0].t = 0;
  s[1].t = 10;
  s[2].t = 20;
  EXPECT_THROW(p.integrateSamples(s, 5, 25), std::invalid_argument);
  EXPECT_THROW(p.integrateSamples(s, 15, 15), std::invalid_argument);
  EXPECT_THROW(p.integrateSamples({}, 0, 10), std::invalid_argument);
  ImuNoise bad = test::eurocNoise();
  bad.acc_noise_density = -1;
  EXPECT_THROW(ImuPreintegration(kZero, kZero, bad), std::invalid_argument);
  EXPECT_EQ(p.numSteps(), 0u);
}

}  // namespace
}  // namespace superodom
