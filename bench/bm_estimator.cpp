// Benchmarks of the estimator maths: IMU preintegration step, IMU-rate propagation step, one
// sliding-window solve with marginalisation.
#include <benchmark/benchmark.h>

#include <memory>

#include "core/graph/sliding_window.h"
#include "core/imu/imu_propagator.h"
#include "core/imu/preintegration.h"
#include "tests/imu/imu_sim.h"

namespace {

using superodom::ImuNoise;

// One preintegration step (mean, 9x9 covariance and the five bias Jacobians) at 200 Hz.
void BM_ImuPreintegration(benchmark::State& state) {
  superodom::ImuPreintegration pre(Eigen::Vector3d(0.01, -0.02, 0.03),
                                   Eigen::Vector3d(0.001, 0.002, -0.001), ImuNoise{});
  const Eigen::Vector3d acc(0.3, -0.2, 9.7), gyro(0.1, -0.3, 0.2);
  int n = 0;
  for (auto _ : state) {
    pre.integrate(0.005, acc, gyro);
    benchmark::DoNotOptimize(pre.covariance().data());
    if (++n == 1000) {  // bound the stored sample list; reset outside the measured region cost
      state.PauseTiming();
      pre = superodom::ImuPreintegration(pre.biasA(), pre.biasG(), ImuNoise{});
      n = 0;
      state.ResumeTiming();
    }
  }
}
BENCHMARK(BM_ImuPreintegration);

// One IMU-rate propagation step: strapdown mean + 15x15 error-state covariance.
void BM_ImuPropagation(benchmark::State& state) {
  superodom::ImuPropagator prop(ImuNoise{}, 9.81);
  superodom::NavState x;
  prop.reset(x, superodom::Matrix15d::Identity() * 1e-4);
  const Eigen::Vector3d acc(0.3, -0.2, 9.7), gyro(0.1, -0.3, 0.2);
  int64_t t = 0;
  for (auto _ : state) {
    t += 5000000;
    prop.propagate(t, acc, gyro);
    benchmark::DoNotOptimize(prop.covariance().data());
  }
}
BENCHMARK(BM_ImuPropagation);

// One solve of a full 10-node window (IMU factors + relative poses + marginalisation prior)
// followed by marginalising the oldest node, at 0.1 s keyframes on a simulated trajectory with
// EuRoC-grade IMU noise. Adding the next node (preintegration of 20 samples) is excluded.
void BM_WindowSolve(benchmark::State& state) {
  using namespace superodom;
  test::SimTrajectory traj;
  ImuNoise noise;
  const int total_nodes = 400;
  const auto sim = test::simulateImu(traj, 200.0, 0.1 * total_nodes + 0.1, noise,
                                     Eigen::Vector3d(0.02, -0.01, 0.03),
                                     Eigen::Vector3d(0.002, 0.001, -0.001), 77, true);
  WindowOptions wo;
  wo.window_size = 10;
  Matrix15d P0 = Matrix15d::Identity() * 1e-4;
  Eigen::Matrix<double, 6, 6> rel_cov = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
  auto make_graph = [&]() { return std::make_unique<SlidingWindowGraph>(wo); };
  std::unique_ptr<SlidingWindowGraph> g;
  int k = 0;
  auto add_node = [&]() {
    const int64_t t0 = 100000000LL * (k - 1), t1 = 100000000LL * k;
    const NavState prev = g->newest();
    auto pre = std::make_shared<ImuPreintegration>(
        ImuPreintegration::fromSamples(sim.samples, t0, t1, prev.b_a, prev.b_g, noise));
    NavState guess = pre->predict(prev, Eigen::Vector3d(0, 0, -wo.gravity));
    guess.t = t1;
    g->addNode(guess, pre);
    const NavState a = traj.state(t0), b = traj.state(t1);
    g->addRelativePose(t0, t1, a.q_WB.inverse() * (b.p_W - a.p_W), a.q_WB.inverse() * b.q_WB,
                       rel_cov, RobustLoss::kNone, 1.0);
  };
  auto restart = [&]() {
    g = make_graph();
    g->initialize(traj.state(0), P0);
    for (k = 1; k <= 9; ++k) add_node();
    g->solve();
  };
  restart();
  for (auto _ : state) {
    state.PauseTiming();
    if (k >= total_nodes) restart();
    add_node();
    ++k;
    state.ResumeTiming();
    const auto report = g->solve();
    g->marginalizeOldest();
    benchmark::DoNotOptimize(report.final_cost);
  }
}
BENCHMARK(BM_WindowSolve)->Unit(benchmark::kMillisecond);

}  // namespace
