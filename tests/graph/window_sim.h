// Test helper: a simulated keyframe scenario (noisy 200 Hz IMU with bias random walk, nodes every
// 0.1 s, noisy relative poses between consecutive nodes) and a driver that runs a
// SlidingWindowGraph over it the way the runtime does.
#pragma once

#include <memory>
#include <random>
#include <vector>

#include "core/graph/sliding_window.h"
#include "core/imu/so3.h"
#include "tests/imu/imu_sim.h"

namespace superodom::test {

struct RelMeas {
  Eigen::Vector3d t;
  Eigen::Quaterniond q;
};

struct Scenario {
  SimTrajectory traj;
  ImuNoise noise;
  SimImu imu;
  std::vector<int64_t> node_t;
  std::vector<NavState> truth;  // at node times, with the true biases
  std::vector<RelMeas> rel;     // rel[k]: node k -> k+1
  Eigen::Matrix<double, 6, 6> rel_cov;
  Matrix15d prior_cov;
  NavState x0_est;  // truth at node 0 perturbed by a draw from prior_cov
};

inline Scenario makeScenario(int num_nodes, uint32_t seed, double sigma_p = 0.02,
                             double sigma_theta = 0.01) {
  Scenario s;
  s.noise = eurocNoise();
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  auto randn3 = [&]() { return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)); };
  const Eigen::Vector3d ba0 = 0.05 * randn3(), bg0 = 0.005 * randn3();
  const double duration = 0.1 * (num_nodes - 1) + 0.05;
  s.imu = simulateImu(s.traj, 200.0, duration, s.noise, ba0, bg0, seed + 1000, true);
  for (int k = 0; k < num_nodes; ++k) {
    const int64_t t = 100000000LL * k;
    const size_t idx = static_cast<size_t>(20 * k);  // 200 Hz samples, 0.1 s apart
    s.node_t.push_back(t);
    s.truth.push_back(s.traj.state(t, s.imu.true_ba[idx], s.imu.true_bg[idx]));
  }
  s.rel_cov.setZero();
  s.rel_cov.diagonal() << Eigen::Vector3d::Constant(sigma_p * sigma_p),
      Eigen::Vector3d::Constant(sigma_theta * sigma_theta);
  for (int k = 0; k + 1 < num_nodes; ++k) {
    const NavState& a = s.truth[k];
    const NavState& b = s.truth[k + 1];
    RelMeas m;
    m.t = a.q_WB.inverse() * (b.p_W - a.p_W) + sigma_p * randn3();
    m.q = (a.q_WB.inverse() * b.q_WB * so3::expQuat(Eigen::Vector3d(sigma_theta * randn3())))
              .normalized();
    s.rel.push_back(m);
  }
  s.prior_cov.setZero();
  s.prior_cov.diagonal() << Eigen::Vector3d::Constant(1e-4), Eigen::Vector3d::Constant(1e-4),
      Eigen::Vector3d::Constant(1e-4), Eigen::Vector3d::Constant(0.1 * 0.1),
      Eigen::Vector3d::Constant(0.01 * 0.01);
  // x0_est = truth [+] e, e ~ N(0, prior_cov) (diagonal).
  Eigen::Matrix<double, 15, 1> e;
  for (int i = 0; i < 15; ++i) e(i) = std::sqrt(s.prior_cov(i, i)) * n01(rng);
  s.x0_est = s.truth[0];
  s.x0_est.p_W += e.segment<3>(0);
  s.x0_est.q_WB = s.x0_est.q_WB * so3::expQuat(Eigen::Vector3d(e.segment<3>(3)));
  s.x0_est.v_W += e.segment<3>(6);
  s.x0_est.b_a += e.segment<3>(9);
  s.x0_est.b_g += e.segment<3>(12);
  return s;
}

// Runs the graph over the scenario: addNode (guess from the preintegration), relative pose,
// solve, marginalise beyond window_size (when marginalize). `on_step` sees the graph after each
// solve.
template <typename OnStep>
void runScenario(const Scenario& s, SlidingWindowGraph& g, bool marginalize, OnStep on_step) {
  g.initialize(s.x0_est, s.prior_cov);
  for (size_t k = 1; k < s.node_t.size(); ++k) {
    const NavState prev = g.newest();
    auto pre = std::make_shared<ImuPreintegration>(ImuPreintegration::fromSamples(
        s.imu.samples, s.node_t[k - 1], s.node_t[k], prev.b_a, prev.b_g, s.noise));
    NavState guess = pre->predict(prev, Eigen::Vector3d(0, 0, -g.options().gravity));
    guess.t = s.node_t[k];
    g.addNode(guess, pre);
    g.addRelativePose(s.node_t[k - 1], s.node_t[k], s.rel[k - 1].t, s.rel[k - 1].q, s.rel_cov,
                      RobustLoss::kNone, 1.0);
    const auto report = g.solve();
    if (marginalize && g.size() > g.options().window_size) g.marginalizeOldest();
    on_step(g, k, report);
  }
}

}  // namespace superodom::test
