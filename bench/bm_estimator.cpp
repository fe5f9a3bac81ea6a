// Benchmarks of the estimator maths: IMU preintegration step, IMU-rate propagation step.
#include <benchmark/benchmark.h>

#include "core/imu/imu_propagator.h"
#include "core/imu/preintegration.h"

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

}  // namespace
