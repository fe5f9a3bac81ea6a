// Simulator cost: one VLP-16 sweep (28,800 rays, each from its own firing pose), one 640x512
// camera frame (327,680 rays + shading + noise), one IMU sample.
#include <benchmark/benchmark.h>

#include "core/sim/scenario.h"
#include "core/sim/sensors.h"

using namespace superodom::sim;

static void BM_SimLidarSweep(benchmark::State& state, const char* name, const char* model) {
  const Scenario s = makeScenario(name);
  const Trajectory traj = makeScenarioTrajectory(s, s.default_motion, 30.0);
  LidarModel lidar(lidarModel(model, s.rig.lidar), 1);
  double t = 5.0;
  size_t points = 0;
  for (auto _ : state) {
    const auto m = lidar.sweep(traj, s.world, t);
    points += m.cloud.size();
    t += 0.1;
    if (t > 25.0) t = 5.0;
  }
  state.counters["points/sweep"] = static_cast<double>(points) / state.iterations();
}
BENCHMARK_CAPTURE(BM_SimLidarSweep, courtyard, "courtyard", "vlp16")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimLidarSweep, corridor, "corridor", "vlp16")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimLidarSweep, stairwell, "stairwell", "vlp16")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimLidarSweep, corridor_hdl64, "corridor", "hdl64")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SimLidarSweep, corridor_os128, "corridor", "os128")
    ->Unit(benchmark::kMillisecond);

static void BM_SimCameraFrame(benchmark::State& state, const char* name) {
  const Scenario s = makeScenario(name);
  const Trajectory traj = makeScenarioTrajectory(s, s.default_motion, 30.0);
  CameraParams p = s.rig.camera;
  p.render_threads = static_cast<int>(state.range(0));
  CameraModel cam(p, 1);
  double t = 5.0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(cam.frame(traj, s.world, s.env, t));
    t += 0.05;
    if (t > 25.0) t = 5.0;
  }
}
BENCHMARK_CAPTURE(BM_SimCameraFrame, courtyard, "courtyard")
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_SimCameraFrame, dust, "dust")->Arg(1)->Unit(benchmark::kMillisecond);

static void BM_SimImuSample(benchmark::State& state) {
  const Scenario s = makeScenario("corridor");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 30.0);
  ImuModel imu(s.rig.imu, 1);
  int64_t k = 0;
  for (auto _ : state) benchmark::DoNotOptimize(imu.sample(traj, k++));
}
BENCHMARK(BM_SimImuSample);
