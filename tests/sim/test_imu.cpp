// IMU model: gravity at rest, noise statistics, and exact dead reckoning of the trajectory.
#include <gtest/gtest.h>

#include "core/sim/scenario.h"
#include "core/sim/sensors.h"

using namespace superodom::sim;

TEST(Imu, AtRestReadsGravityInBody) {
  const double roll = 0.2, pitch = -0.3, yaw = 1.0;
  const Trajectory traj = makeStaticTrajectory(Eigen::Vector3d(1, 2, 3), yaw, pitch, roll, 2.0);
  ImuModel imu(ImuParams::noiseFree(), 7);
  const Eigen::Matrix3d R = traj.evaluate(0).R_W_B;
  const Eigen::Vector3d expected = R.transpose() * Eigen::Vector3d(0, 0, 9.81);
  for (int k = 0; k < 400; ++k) {
    const auto m = imu.sample(traj, k);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(m.imu.acc[a], expected[a], 1e-12);
      EXPECT_NEAR(m.imu.gyro[a], 0.0, 1e-12);
    }
  }
  EXPECT_NEAR(expected.norm(), 9.81, 1e-12);
}

TEST(Imu, NoiseMatchesDensityTimesSqrtRate) {
  const Trajectory traj = makeStaticTrajectory(Eigen::Vector3d::Zero(), 0, 0, 0, 30.0);
  ImuParams p;
  p.gyro_random_walk = p.acc_random_walk = 0.0;  // isolate the white noise
  ImuModel imu(p, 3);
  const int n = 8000;
  Eigen::Vector3d sg = Eigen::Vector3d::Zero(), sg2 = sg, sa = sg, sa2 = sg;
  ImuTruth truth;
  for (int k = 0; k < n; ++k) {
    const auto m = imu.sample(traj, k, &truth);
    for (int a = 0; a < 3; ++a) {
      const double g = m.imu.gyro[a] - truth.b_g[a];
      const double acc = m.imu.acc[a] - truth.b_a[a] - (a == 2 ? 9.81 : 0.0);
      sg[a] += g;
      sg2[a] += g * g;
      sa[a] += acc;
      sa2[a] += acc * acc;
    }
  }
  const double exp_g = p.gyro_noise_density * std::sqrt(p.rate_hz);
  const double exp_a = p.acc_noise_density * std::sqrt(p.rate_hz);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(std::sqrt(sg2[a] / n - std::pow(sg[a] / n, 2)), exp_g, 0.05 * exp_g);
    EXPECT_NEAR(std::sqrt(sa2[a] / n - std::pow(sa[a] / n, 2)), exp_a, 0.05 * exp_a);
    EXPECT_LT(std::abs(truth.b_g[a]), 5 * p.gyro_bias_sigma);
  }
  EXPECT_GT(truth.b_g.norm(), 0.0);  // biases are drawn from the seed
}

TEST(Imu, DifferentSeedsGiveDifferentBiases) {
  const Trajectory traj = makeStaticTrajectory(Eigen::Vector3d::Zero(), 0, 0, 0, 1.0);
  ImuModel a(ImuParams{}, 1), b(ImuParams{}, 2), c(ImuParams{}, 1);
  ImuTruth ta, tb, tc;
  a.sample(traj, 0, &ta);
  b.sample(traj, 0, &tb);
  c.sample(traj, 0, &tc);
  EXPECT_GT((ta.b_g - tb.b_g).norm(), 1e-6);
  EXPECT_EQ(ta.b_g, tc.b_g);
  EXPECT_EQ(ta.b_a, tc.b_a);
}

// Integrating the noise-free IMU (trapezoidal in v and p, midpoint rate in R) from the true
// state reproduces the true trajectory: the IMU is consistent with the ground truth.
TEST(Imu, NoiseFreeDeadReckoningReproducesTrajectory) {
  for (const std::string name : {"corridor", "dust"}) {
    const Scenario s = makeScenario(name);
    const Trajectory traj = makeScenarioTrajectory(s, s.default_motion, 20.0);
    ImuModel imu(ImuParams::noiseFree(), 1);
    const double rate = 400.0, dt = 1.0 / rate;
    const int k0 = static_cast<int>(6.0 * rate), k1 = k0 + static_cast<int>(2.0 * rate);
    std::vector<superodom::Measurement> ms;
    for (int k = 0; k <= k1; ++k) {
      auto m = imu.sample(traj, k);
      if (k >= k0) ms.push_back(m);
    }
    const TrajectoryState s0 = traj.evaluate(k0 * dt);
    Eigen::Matrix3d R = s0.R_W_B;
    Eigen::Vector3d v = s0.v_W, p = s0.p_W;
    const Eigen::Vector3d g(0, 0, -9.81);
    for (size_t i = 0; i + 1 < ms.size(); ++i) {
      const Eigen::Vector3d w0(ms[i].imu.gyro), w1(ms[i + 1].imu.gyro);
      const Eigen::Vector3d f0(ms[i].imu.acc), f1(ms[i + 1].imu.acc);
      const Eigen::Vector3d wm = 0.5 * (w0 + w1);
      const Eigen::Matrix3d R1 =
          R * Eigen::AngleAxisd(wm.norm() * dt, wm.normalized()).toRotationMatrix();
      const Eigen::Vector3d a0 = R * f0 + g, a1 = R1 * f1 + g;
      const Eigen::Vector3d v1 = v + 0.5 * (a0 + a1) * dt;
      p += 0.5 * (v + v1) * dt + (a0 - a1) * dt * dt / 12.0;
      v = v1;
      R = R1;
    }
    const TrajectoryState s1 = traj.evaluate(k1 * dt);
    EXPECT_LT((p - s1.p_W).norm(), 1e-3) << name;
    EXPECT_LT((v - s1.v_W).norm(), 1e-3) << name;
    EXPECT_LT(Eigen::AngleAxisd(R.transpose() * s1.R_W_B).angle(), 1e-4) << name;
    EXPECT_GT((s1.p_W - s0.p_W).norm(), 1.5) << name;  // it did move
  }
}
