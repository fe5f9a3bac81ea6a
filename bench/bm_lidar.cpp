// LiDAR odometry benchmarks (plugins/lidar):
//   BM_LioScan    one simulated sweep (VLP-16, or the dense hdl64 / os128 models of core/sim;
//                 core/sim ray caster, ~20-28k points for the VLP-16, with per-point
//                 firing times) through the whole pipeline, deskew to factor: range filter, IMU
//                 deskew, downsampling, PCA features, multi-metric ICP with the IMU prior,
//                 degeneracy-aware covariance, map insert and far-voxel removal. The map is grown
//                 over the ten previous simulated sweeps by the same pipeline.
//   BM_OctreeKnn  k = 8 nearest neighbours within 1 m in a DynamicOctreeMap of ~200k points.
//   BM_OctreeInsertScan  inserting one downsampled sweep into a grown map (touched voxels only).
// The 300-scan map comparison (octree vs. KD-tree rebuild) is in bm_lidar_map.cpp.
#include "bench/bm_lidar_sim.h"
#include "dynamic_octree_map.h"
#include "lidar_odometry.h"
#include "scan_preprocessing.h"

#include <benchmark/benchmark.h>

#include <random>

namespace sl = superodom::lidar;
namespace sb = superodom::lidar::simbench;
namespace sim = superodom::sim;

namespace {

void BM_LioScan(benchmark::State& state, const char* scenario, const char* model) {
  const sim::Scenario s = sim::makeScenario(scenario);
  const sim::Trajectory traj = sim::makeScenarioTrajectory(s, s.default_motion, 20.0);
  sim::LidarModel lidar(sim::lidarModel(model, s.rig.lidar), 1);
  const sl::Pose T_B_L = sb::toPose(s.rig.lidar.T_B_L);
  const sl::PosePredictor predict = [&traj](sod_time_ns t, sl::PredictedPose* out) {
    return sb::predictFromTruth(traj, t, out);
  };
  // Ten sweeps (1 s of walking, ~1.2 m) build the map; the eleventh is the one measured.
  sl::LidarOdometry warm(sl::LidarParams{}, T_B_L);
  const double t_first = 8.0;
  for (int k = 0; k < 10; ++k) {
    const auto out =
        warm.process(sb::toScanInput(lidar.sweep(traj, s.world, t_first + 0.1 * k)), predict);
    if (k > 0 && !out.has_factor) {
      state.SkipWithError(("warm-up sweep without a factor: " + out.problem).c_str());
      return;
    }
  }
  const sl::ScanInput scan = sb::toScanInput(lidar.sweep(traj, s.world, t_first + 1.0));
  size_t factors = 0, corr = 0;
  for (auto _ : state) {
    state.PauseTiming();
    sl::LidarOdometry odom = warm;  // the state after the warm-up sweeps
    state.ResumeTiming();
    const sl::ScanOutput out = odom.process(scan, predict);
    factors += out.has_factor;
    corr = out.icp.num_correspondences[0] + out.icp.num_correspondences[1] +
           out.icp.num_correspondences[2];
    benchmark::DoNotOptimize(out.T_B0_B1.t.data());
  }
  if (factors != static_cast<size_t>(state.iterations())) state.SkipWithError("no factor emitted");
  state.counters["points"] = static_cast<double>(scan.points.size());
  state.counters["map_points"] = static_cast<double>(warm.map().numPoints());
  state.counters["correspondences"] = static_cast<double>(corr);
}
BENCHMARK_CAPTURE(BM_LioScan, courtyard, "courtyard", "vlp16")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_LioScan, corridor, "corridor", "vlp16")->Unit(benchmark::kMillisecond);
// The dense models of `simulate --lidar` (~130k and ~260k points per sweep indoors).
BENCHMARK_CAPTURE(BM_LioScan, corridor_hdl64, "corridor", "hdl64")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_LioScan, corridor_os128, "corridor", "os128")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_LioScan, courtyard_os128, "courtyard", "os128")->Unit(benchmark::kMillisecond);

void BM_OctreeKnn(benchmark::State& state) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-50.0, 50.0), uz(-2.0, 8.0);
  std::vector<sl::Vec3> pts(200000);
  for (auto& p : pts) p = sl::Vec3(u(rng), u(rng), uz(rng));
  sl::DynamicOctreeMapParams mp;
  mp.min_point_spacing = 0.0;
  sl::DynamicOctreeMap map(mp);
  map.insert(pts);
  std::vector<sl::Vec3> queries(4096);
  for (auto& q : queries) q = sl::Vec3(u(rng), u(rng), uz(rng));
  size_t i = 0, found = 0;
  for (auto _ : state) {
    const auto nn = map.knn(queries[i++ & 4095], 8, 1.0);
    found += nn.size();
    benchmark::DoNotOptimize(nn.data());
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["mean_found"] = static_cast<double>(found) / state.iterations();
}
BENCHMARK(BM_OctreeKnn);

void BM_OctreeInsertScan(benchmark::State& state) {
  const sim::Scenario s = sim::makeScenario("courtyard");
  const sim::Trajectory traj = sim::makeScenarioTrajectory(s, s.default_motion, 20.0);
  sim::LidarModel lidar(s.rig.lidar, 1);
  const sl::Pose T_B_L = sb::toPose(s.rig.lidar.T_B_L);
  sl::DynamicOctreeMap base;
  for (int k = 0; k < 10; ++k)  // a map grown over ten sweeps along the trajectory
    base.insert(sb::truthRegisteredScan(lidar.sweep(traj, s.world, 8.0 + 0.1 * k), traj, T_B_L));
  const auto w = sb::truthRegisteredScan(lidar.sweep(traj, s.world, 9.0), traj, T_B_L);
  for (auto _ : state) {
    state.PauseTiming();
    sl::DynamicOctreeMap map = base;
    state.ResumeTiming();
    benchmark::DoNotOptimize(map.insert(w));
  }
  state.counters["points"] = static_cast<double>(w.size());
  state.counters["map_points"] = static_cast<double>(base.numPoints());
}
BENCHMARK(BM_OctreeInsertScan)->Unit(benchmark::kMicrosecond);

}  // namespace
