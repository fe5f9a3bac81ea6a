// Throughput of the data sources and of trajectory evaluation (engineer "data").
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstring>
#include <random>

#include "core/eval/trajectory_eval.h"
#include "core/io/point_cloud_decode.h"
#include "core/io/source.h"

namespace {

using namespace superodom;

const std::string kData = std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data";

// Whole robot_localization test1.bag (16806 IMU/odometry/GNSS messages, bz2 chunks).
void BM_RosbagSourceHuskyBag(benchmark::State& state) {
  SourceConfig cfg;
  cfg.type = "rosbag";
  cfg.path = kData + "/robot_localization_husky_test1/test1.bag";
  cfg.topics = {
      {"/imu/data", "imu"}, {"/husky_velocity_controller/odom", "wheel"}, {"/fix", "gps"}};
  int64_t n = 0;
  for (auto _ : state) {
    auto src = makeSource(cfg, {});
    Measurement m;
    while (src->next(m)) ++n;
  }
  state.SetItemsProcessed(n);
}
BENCHMARK(BM_RosbagSourceHuskyBag)->Unit(benchmark::kMillisecond);

// EuRoC IMU stream only (29120 CSV rows).
void BM_EurocSourceImu(benchmark::State& state) {
  SourceConfig cfg;
  cfg.type = "euroc";
  cfg.path = kData + "/euroc_v1_01_micro_kimera";
  cfg.topics = {{"imu0", "imu"}};
  int64_t n = 0;
  for (auto _ : state) {
    auto src = makeSource(cfg, {});
    Measurement m;
    while (src->next(m)) ++n;
  }
  state.SetItemsProcessed(n);
}
BENCHMARK(BM_EurocSourceImu)->Unit(benchmark::kMillisecond);

// A VLP-16 sweep (28800 points) in the Velodyne PointCloud2 layout.
void BM_DecodePointCloud2Velodyne(benchmark::State& state) {
  const uint32_t n = 28800, step = 32;
  std::vector<uint8_t> bytes(static_cast<size_t>(n) * step);
  for (uint32_t i = 0; i < n; ++i) {
    const float v[3] = {std::cos(i * 0.001f) * 10, std::sin(i * 0.001f) * 10, 0.1f * (i % 16)};
    std::memcpy(bytes.data() + i * step, v, 12);
    const uint16_t ring = i % 16;
    std::memcpy(bytes.data() + i * step + 20, &ring, 2);
  }
  PointCloud2View view;
  view.width = n;
  view.height = 1;
  view.point_step = step;
  view.row_step = n * step;
  view.fields = {{"x", 0, 7, 1},          {"y", 4, 7, 1},     {"z", 8, 7, 1},
                 {"intensity", 16, 7, 1}, {"ring", 20, 4, 1}, {"time", 24, 7, 1}};
  view.data = bytes.data();
  view.data_size = bytes.size();
  PointCloudData out;
  std::string why;
  for (auto _ : state) {
    benchmark::DoNotOptimize(decodePointCloud2(view, out, why));
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_DecodePointCloud2Velodyne)->Unit(benchmark::kMicrosecond);

// Association + Umeyama SE(3) + ATE + RPE on N poses (the core of `superodom eval`).
void BM_EvalPipeline(benchmark::State& state) {
  const auto n = static_cast<size_t>(state.range(0));
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::vector<StampedPose> gt(n), est(n);
  for (size_t i = 0; i < n; ++i) {
    const double s = 0.01 * static_cast<double>(i);
    gt[i].t = static_cast<sod_time_ns>(i) * 50000000LL;
    gt[i].p = {10 * std::sin(s), 5 * std::sin(2 * s), 0.3 * s};
    gt[i].q = Eigen::AngleAxisd(s, Eigen::Vector3d::UnitZ());
    est[i] = gt[i];
    est[i].t += 1000000;
    est[i].p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  }
  for (auto _ : state) {
    const auto pairs = associateByTime(est, gt, 0.01);
    std::vector<Eigen::Vector3d> pe, pg;
    std::vector<StampedPose> e, g;
    for (const auto& [i, j] : pairs) {
      pe.push_back(est[i].p);
      pg.push_back(gt[j].p);
      e.push_back(est[i]);
      g.push_back(gt[j]);
    }
    const auto aligned = applyAlignment(alignUmeyama(pe, pg, false), e);
    benchmark::DoNotOptimize(computeAte(aligned, g).translation.rmse);
    benchmark::DoNotOptimize(computeRpe(aligned, g, RpeOptions{}).translation.rmse);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n));
}
BENCHMARK(BM_EvalPipeline)->Arg(3000)->Arg(30000)->Unit(benchmark::kMillisecond);

}  // namespace
