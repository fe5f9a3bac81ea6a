// LiDAR odometry benchmarks (plugins/lidar):
//   BM_LidarScan  one 16-ring sweep of ~20k points through the whole pipeline (deskew, filters,
//                 downsampling, PCA features, multi-metric ICP with IMU prior, degeneracy,
//                 map insert) against a map built from the previous sweep.
//   BM_OctreeKnn  k = 8 nearest neighbours within 1 m in a DynamicOctreeMap of ~200k points.
//   BM_OctreeInsertScan  inserting one downsampled sweep into a grown map (touched voxels only).
#include "dynamic_octree_map.h"
#include "lidar_odometry.h"
#include "scan_preprocessing.h"
#include "tests/lidar/synthetic_world.h"

#include <benchmark/benchmark.h>

#include <random>

namespace sl = superodom::lidar;
namespace syn = superodom::lidar::synthetic;

namespace {

sl::ScanInput toScan(const syn::Sweep& s, int64_t t) {
  sl::ScanInput in;
  in.t = t;
  in.points.resize(s.offset.size());
  for (size_t i = 0; i < s.offset.size(); ++i)
    in.points[i] = sl::Vec3(s.xyz[3 * i], s.xyz[3 * i + 1], s.xyz[3 * i + 2]);
  in.time_offset = s.offset;
  return in;
}

bool predict(sod_time_ns t, sl::PredictedPose* out) {
  const double ts = static_cast<double>(t) / syn::kNsPerS;
  out->T_W_B = syn::predictedPose(ts);
  out->covariance = sl::Mat6::Identity() * (1e-4 + 0.01 * ts);
  out->covariance_valid = true;
  return true;
}

void BM_LidarScan(benchmark::State& state) {
  const int64_t t0 = 0, t1 = 100000000;
  const auto s0 = toScan(syn::makeSweep(t0, 0.288), t0);  // 1250 columns x 16 rings
  const auto s1 = toScan(syn::makeSweep(t1, 0.288), t1);
  sl::LidarOdometry warm(sl::LidarParams{}, syn::kT_B_L);
  warm.process(s0, predict);
  size_t factors = 0;
  for (auto _ : state) {
    state.PauseTiming();
    sl::LidarOdometry odom = warm;  // the state after the first sweep
    state.ResumeTiming();
    const sl::ScanOutput out = odom.process(s1, predict);
    factors += out.has_factor;
    benchmark::DoNotOptimize(out.T_B0_B1.t.data());
  }
  if (factors != static_cast<size_t>(state.iterations())) state.SkipWithError("no factor emitted");
  state.counters["points"] = static_cast<double>(s1.points.size());
}
BENCHMARK(BM_LidarScan)->Unit(benchmark::kMillisecond);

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
  const auto sweep = toScan(syn::makeSweep(0, 0.288), 0);
  const auto ds = sl::voxelDownsample(sweep.points, 0.3, 6000);
  sl::DynamicOctreeMap base;
  for (int k = 0; k < 10; ++k) {  // a map grown over ten sweeps along the trajectory
    const sl::Pose T = syn::truePose(0.1 * k) * syn::kT_B_L;
    std::vector<sl::Vec3> w(ds.size());
    for (size_t i = 0; i < ds.size(); ++i) w[i] = T * ds[i];
    base.insert(w);
  }
  const sl::Pose T = syn::truePose(1.05) * syn::kT_B_L;
  std::vector<sl::Vec3> w(ds.size());
  for (size_t i = 0; i < ds.size(); ++i) w[i] = T * ds[i];
  for (auto _ : state) {
    state.PauseTiming();
    sl::DynamicOctreeMap map = base;
    state.ResumeTiming();
    benchmark::DoNotOptimize(map.insert(w));
  }
  state.counters["points"] = static_cast<double>(ds.size());
}
BENCHMARK(BM_OctreeInsertScan)->Unit(benchmark::kMicrosecond);

}  // namespace
