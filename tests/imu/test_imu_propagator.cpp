#include "core/imu/imu_propagator.h"

#include <gtest/gtest.h>

#include <random>

#include "core/imu/preintegration.h"
#include "core/imu/so3.h"
#include "tests/imu/imu_sim.h"

namespace superodom {
namespace {

TEST(ImuPropagator, FollowsSimulatedTrajectoryAndAgreesWithPreintegration) {
  test::SimTrajectory traj;
  const Eigen::Vector3d ba(0.05, -0.1, 0.08), bg(0.01, -0.02, 0.015);
  const auto sim = test::simulateImu(traj, 200.0, 2.0, test::eurocNoise(), ba, bg, 5, false);
  ImuPropagator prop(test::eurocNoise(), traj.gravity);
  prop.reset(traj.state(0, ba, bg), Matrix15d::Identity() * 1e-6);
  for (const auto& s : sim.samples) prop.propagate(s.t, s.acc, s.gyro);
  const int64_t t1 = sim.samples.back().t;
  const NavState truth = traj.state(t1, ba, bg);
  EXPECT_LT((prop.state().p_W - truth.p_W).norm(), 1e-3);
  EXPECT_LT((prop.state().v_W - truth.v_W).norm(), 1e-3);
  EXPECT_LT(so3::Log(Eigen::Quaterniond(truth.q_WB.inverse() * prop.state().q_WB)).norm(), 1e-5);
  // Same midpoint/trapezoid scheme as the preintegration: the two agree to round-off.
  const auto pre = ImuPreintegration::fromSamples(sim.samples, 0, t1, ba, bg, test::eurocNoise());
  const NavState x = pre.predict(traj.state(0, ba, bg), traj.gW());
  EXPECT_LT((prop.state().p_W - x.p_W).norm(), 1e-9);
  EXPECT_LT((prop.state().v_W - x.v_W).norm(), 1e-9);
}

TEST(ImuPropagator, CovarianceMatchesMonteCarlo) {
  // 400 noisy runs (fixed seed) over 1 s at 200 Hz with bias random walk; the error of
  // [p, theta, v] relative to the true trajectory must match the propagated covariance.
  ImuNoise noise = test::eurocNoise();
  noise.acc_noise_density *= 10;
  noise.gyro_noise_density *= 10;
  noise.acc_random_walk *= 10;
  noise.gyro_random_walk *= 10;
  test::SimTrajectory traj;
  Matrix15d P0 = Matrix15d::Zero();
  P0.diagonal() << 1e-4, 1e-4, 1e-4, 1e-5, 1e-5, 1e-5, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-6,
      1e-6, 1e-6;
  const Eigen::LLT<Matrix15d> L0(P0);
  std::mt19937 rng(7);
  std::normal_distribution<double> n01(0, 1);
  const int runs = 400;
  Eigen::Matrix<double, 15, 15> S = Matrix15d::Zero();
  Matrix15d P_pred = Matrix15d::Zero();
  for (int r = 0; r < runs; ++r) {
    Eigen::Matrix<double, 15, 1> z;
    for (int i = 0; i < 15; ++i) z(i) = n01(rng);
    const Eigen::Matrix<double, 15, 1> e0 = L0.matrixL() * z;
    // True initial state = estimate (truth at 0, zero bias) minus the sampled error.
    const NavState est0 = traj.state(0);
    const Eigen::Vector3d ba_true = -e0.segment<3>(9), bg_true = -e0.segment<3>(12);
    NavState true0 = est0;
    true0.p_W -= e0.segment<3>(0);
    true0.q_WB = est0.q_WB * so3::expQuat(Eigen::Vector3d(-e0.segment<3>(3)));
    true0.v_W -= e0.segment<3>(6);
    // Integrate the truth with ideal IMU readings from a second propagator with zero noise.
    const auto sim = test::simulateImu(traj, 200.0, 1.0, noise, ba_true, bg_true, 1000 + r, true);
    const auto clean =
        test::simulateImu(traj, 200.0, 1.0, noise, ba_true, bg_true, 1000 + r, false);
    ImuPropagator truth_prop(noise, traj.gravity), est(noise, traj.gravity);
    NavState t0 = true0;
    t0.b_a = ba_true;
    t0.b_g = bg_true;
    truth_prop.reset(t0, Matrix15d::Zero());
    est.reset(est0, P0);
    for (size_t k = 0; k < sim.samples.size(); ++k) {
      // The truth integrates ideal readings with its own (walking) bias.
      NavState tp = truth_prop.state();
      tp.b_a = sim.true_ba[k];
      tp.b_g = sim.true_bg[k];
      truth_prop.reset(tp, Matrix15d::Zero());
      truth_prop.propagate(clean.samples[k].t, clean.samples[k].acc - ba_true + sim.true_ba[k],
                           clean.samples[k].gyro - bg_true + sim.true_bg[k]);
      est.propagate(sim.samples[k].t, sim.samples[k].acc, sim.samples[k].gyro);
    }
    const NavState& xe = est.state();
    const NavState& xt = truth_prop.state();
    Eigen::Matrix<double, 15, 1> e;
    e << xe.p_W - xt.p_W, so3::Log(Eigen::Quaterniond(xt.q_WB.inverse() * xe.q_WB)),
        xe.v_W - xt.v_W, xe.b_a - sim.true_ba.back(), xe.b_g - sim.true_bg.back();
    S += e * e.transpose();
    P_pred = est.covariance();
  }
  S /= runs;
  for (int i = 0; i < 15; ++i) {
    const double ratio = std::sqrt(S(i, i) / P_pred(i, i));
    EXPECT_GT(ratio, 0.8) << "axis " << i;
    EXPECT_LT(ratio, 1.25) << "axis " << i;
  }
}

TEST(ImuPropagator, PredictAtInterpolatesAndExtrapolates) {
  test::SimTrajectory traj;
  const auto sim = test::simulateImu(traj, 200.0, 0.5, test::eurocNoise(), Eigen::Vector3d::Zero(),
                                     Eigen::Vector3d::Zero(), 9, false);
  ImuPropagator prop(test::eurocNoise(), traj.gravity);
  prop.reset(traj.state(0), Matrix15d::Identity() * 1e-6);
  for (const auto& s : sim.samples) prop.propagate(s.t, s.acc, s.gyro);
  const int64_t tn = prop.state().t;
  for (int64_t dt : {-2500000LL, 0LL, 2500000LL, 10000000LL}) {
    const NavState x = prop.predictAt(tn + dt);
    const NavState truth = traj.state(tn + dt);
    EXPECT_EQ(x.t, tn + dt);
    EXPECT_LT((x.p_W - truth.p_W).norm(), 1e-4) << dt;
    EXPECT_LT(so3::Log(Eigen::Quaterniond(truth.q_WB.inverse() * x.q_WB)).norm(), 1e-4) << dt;
  }
  EXPECT_THROW(prop.predictAt(tn - 20000000), std::out_of_range);
  EXPECT_THROW(prop.propagate(tn - 1, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()),
               std::invalid_argument);
  EXPECT_THROW(prop.propagate(tn + 1, Eigen::Vector3d(NAN, 0, 0), Eigen::Vector3d::Zero()),
               std::invalid_argument);
}

}  // namespace
}  // namespace superodom
