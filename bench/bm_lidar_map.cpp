// The paper's map claim (Super Odometry sec. IV-B-d): updating the dynamic octree with each scan
// and answering the scan's k-NN queries costs a fraction of rebuilding a KD-tree on the local
// map every scan and answering the same queries.
//
// One simulated 300-scan run (courtyard, walk, 30 s of VLP-16 sweeps at 10 Hz, seed 1), each
// sweep deskewed with the exact truth and downsampled as the pipeline does (0.3 m, <= 6000
// points), generated once and shared by both benchmarks. Per scan k, as in the LiDAR pipeline:
//   queries: every point of scan k asks for its 8 nearest map points within 1 m (the ICP's
//            icp.map_neighbors and icp.max_correspondence_distance), against the map of scans
//            0..k-1;
//   update:  scan k enters the map; voxels beyond map_radius = 150 m from the sensor are dropped.
//   BM_OctreeMapUpdateQuery  DynamicOctreeMap (pipeline defaults): queries + insert + drop.
//   BM_KdTreeRebuildQuery    PCL KdTreeFLANN rebuilt on the same local map (the octree's points
//                            after the update, copied outside the timed section) + the same
//                            queries (nearestKSearch k = 8, hits beyond 1 m discarded).
// The reported time is the thread CPU time of the timed sections summed over the 300 scans
// (manual time, robust to other processes on the machine); counters give the per-scan median.
// Run both side by side: superodom_bench --benchmark_filter='OctreeMapUpdateQuery|KdTreeRebuild'
#include "bench/bm_lidar_sim.h"
#include "dynamic_octree_map.h"

#include <benchmark/benchmark.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <ctime>
#include <vector>

namespace sl = superodom::lidar;
namespace sb = superodom::lidar::simbench;
namespace sim = superodom::sim;

namespace {

constexpr int kScans = 300;
constexpr int kNeighbors = 8;
constexpr double kMaxDistance = 1.0;  // [m]
constexpr double kMapRadius = 150.0;  // [m]

struct MapRun {
  std::vector<std::vector<sl::Vec3>> scans;  // map frame (= W) [m]
  std::vector<sl::Vec3> sensor;              // p_W of the LiDAR at each sweep [m]
};

const MapRun& mapRun() {
  static const MapRun run = [] {
    MapRun r;
    const sim::Scenario s = sim::makeScenario("courtyard");
    const double t0 = sim::kStaticStartS + 1.0;
    const sim::Trajectory traj = sim::makeScenarioTrajectory(s, "walk", t0 + 0.1 * kScans + 3.0);
    sim::LidarModel lidar(s.rig.lidar, 1);
    const sl::Pose T_B_L = sb::toPose(s.rig.lidar.T_B_L);
    for (int k = 0; k < kScans; ++k) {
      const double t = t0 + 0.1 * k;
      r.scans.push_back(sb::truthRegisteredScan(lidar.sweep(traj, s.world, t), traj, T_B_L));
      r.sensor.push_back((sb::truthPose(traj, t) * T_B_L).t);
    }
    return r;
  }();
  return run;
}

double threadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

void report(benchmark::State& state, const std::vector<double>& per_scan, size_t found,
            size_t map_points) {
  double total = 0.0;
  for (double t : per_scan) total += t;
  state.SetIterationTime(total);
  state.counters["per_scan_median_ms"] = 1e3 * median(per_scan);
  state.counters["total_ms"] = 1e3 * total;
  state.counters["neighbors_found"] = static_cast<double>(found);
  state.counters["final_map_points"] = static_cast<double>(map_points);
}

void BM_OctreeMapUpdateQuery(benchmark::State& state) {
  const MapRun& run = mapRun();
  for (auto _ : state) {
    sl::DynamicOctreeMap map;
    std::vector<sl::Neighbor> nn;
    std::vector<double> per_scan;
    size_t found = 0;
    for (int k = 0; k < kScans; ++k) {
      const double a = threadCpuSeconds();
      if (k > 0)
        for (const auto& q : run.scans[k]) {
          map.knn(q, kNeighbors, kMaxDistance, &nn);
          found += nn.size();
        }
      map.insert(run.scans[k]);
      map.removeFarVoxels(run.sensor[k], kMapRadius);
      per_scan.push_back(threadCpuSeconds() - a);
    }
    report(state, per_scan, found, map.numPoints());
  }
}
BENCHMARK(BM_OctreeMapUpdateQuery)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);

void BM_KdTreeRebuildQuery(benchmark::State& state) {
  const MapRun& run = mapRun();
  for (auto _ : state) {
    sl::DynamicOctreeMap local_map;  // defines the local map's content (untimed)
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
    pcl::KdTreeFLANN<pcl::PointXYZ> tree;
    std::vector<int> idx(kNeighbors);
    std::vector<float> d2(kNeighbors);
    std::vector<double> per_scan;
    size_t found = 0;
    for (int k = 0; k < kScans; ++k) {
      double timed = 0.0;
      double a = threadCpuSeconds();
      if (k > 0)
        for (const auto& q : run.scans[k]) {
          const pcl::PointXYZ p(static_cast<float>(q.x()), static_cast<float>(q.y()),
                                static_cast<float>(q.z()));
          const int n = tree.nearestKSearch(p, kNeighbors, idx, d2);
          for (int i = 0; i < n; ++i) found += d2[i] <= kMaxDistance * kMaxDistance;
        }
      timed += threadCpuSeconds() - a;
      // The same local map as the octree holds after this scan's update, copied untimed.
      local_map.insert(run.scans[k]);
      local_map.removeFarVoxels(run.sensor[k], kMapRadius);
      const auto pts = local_map.points();
      cloud->resize(pts.size());
      for (size_t i = 0; i < pts.size(); ++i)
        (*cloud)[i] = pcl::PointXYZ(static_cast<float>(pts[i].x()), static_cast<float>(pts[i].y()),
                                    static_cast<float>(pts[i].z()));
      a = threadCpuSeconds();
      tree.setInputCloud(cloud);  // the full rebuild the octree avoids
      timed += threadCpuSeconds() - a;
      per_scan.push_back(timed);
    }
    report(state, per_scan, found, cloud->size());
  }
}
BENCHMARK(BM_KdTreeRebuildQuery)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);

}  // namespace
