// The paper's map claim (Super Odometry sec. IV-B-d): updating the dynamic octree with each scan
// and answering the scan's queries costs a fraction of rebuilding a KD-tree on the local map
// every scan and answering the same queries.
//
// One simulated 300-scan run (courtyard, walk, 30 s of VLP-16 sweeps at 10 Hz, seed 1), each
// sweep deskewed with the exact truth and downsampled as the pipeline does (0.3 m, <= 6000
// points), generated once and shared by both benchmarks. Per scan k, against the map of scans
// 0..k-1, the queries the LiDAR odometry makes (plugins/lidar/multi_metric_icp.cpp):
//   `passes` association passes (the ICP re-associates after every solve and once more for the
//   covariance); pass j looks at the scan moved by a pose error that shrinks as the ICP
//   converges (2 cm / 0.2 deg, then / 4 per pass, the last pass at the solution), and every
//   point asks for its 8 nearest map points within 1 m (icp.map_neighbors,
//   icp.max_correspondence_distance); every `radius_every`-th point of a pass also asks for
//   all map points within 1.5 m (icp.ring_arc_radius, the ring-arc re-fit; any order).
//   Args {passes, radius_every, points}; a pass queries at most `points` of the scan (even
//   stride). Query loads counted by instrumenting the map in the pipeline on simulated
//   courtyard sweeps:
//   {1, 0, 6000}: one pass at the truth, k-NN only (the load these benchmarks had before).
//   {4, 16, 6000}: the pipeline at commit c4bd9d8: 3 ICP iterations + the final association =
//   4 passes of ~5300 k = 8 queries and ~370 radius queries per pass (6000 / 16 = 375).
//   {2, 16, 1500}: the pipeline at e08e564 (at most 1500 registration points, re-association
//   only after large steps): ~2300 k = 8 and ~160 radius queries per scan.
//   {2, 16, 1200}: the pipeline since max_registration_points = 1200 (the same passes over at
//   most 1200 registration points).
//   A fourth arg `moments` says what a radius query delivers: 0 = the hits themselves (octree
//   radiusUnordered, FLANN radiusSearch), 1 = what the pipeline uses since 21ced47, the count,
//   sum and outer-product sum of the hits about the query (octree radiusMoments, accumulated in
//   the search; FLANN radiusSearch followed by the same sums over its hits). Both definitions
//   run for {2, 16, 1500}, so old and new figures stay comparable.
//   A fifth arg `sorted`: octree 1 = the pipeline's calls since this arg exists, one knnBatch
//   over the pass's queries and one radiusMomentsBatch over its radius queries (answered in the
//   map's spatial order, each k-NN warm-started by the previous query's neighbours), 0 = one
//   knn / radius call per query in scan order (the pipeline before). KD-tree 1 = the same
//   queries visited in the octree's spatial order (DynamicOctreeMap::spatialOrder, timed on both
//   sides), for a like-for-like comparison, 0 = scan order. The radius queries are the same
//   points in every variant (every radius_every-th of the pass in scan order).
// Then the update: scan k enters the map; voxels beyond map_radius = 150 m are dropped.
//   BM_OctreeMapUpdateQuery  DynamicOctreeMap (pipeline defaults): queries + insert + drop.
//   BM_KdTreeRebuildQuery    PCL KdTreeFLANN rebuilt on the same local map (the octree's points
//                            after the update, copied outside the timed section) + the same
//                            queries (nearestKSearch k = 8, hits beyond 1 m discarded;
//                            radiusSearch unsorted, plus the moments over its hits when
//                            moments = 1).
// The reported time is the thread CPU time of the timed sections summed over the 300 scans
// (manual time, robust to other processes on the machine); counters split it into queries and
// update and give the per-scan median; the neighbour counts must agree between the two.
// Run both side by side:
//   superodom_bench --benchmark_filter='OctreeMapUpdateQuery|KdTreeRebuild'
//   --benchmark_repetitions=3
#include "bench/bm_lidar_sim.h"
#include "dynamic_octree_map.h"

#include <benchmark/benchmark.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <vector>

namespace sl = superodom::lidar;
namespace sb = superodom::lidar::simbench;
namespace sim = superodom::sim;

namespace {

constexpr int kScans = 300;
constexpr int kNeighbors = 8;
constexpr double kMaxDistance = 1.0;    // [m]
constexpr double kRingArcRadius = 1.5;  // [m]
constexpr double kMapRadius = 150.0;    // [m]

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

// The query points of association pass j of scan k (map frame [m]): the scan rotated about the
// sensor and shifted by the pass's pose error (deterministic, changing from scan to scan).
void passQueries(const MapRun& run, int k, int pass, int passes, size_t max_points,
                 std::vector<sl::Vec3>* out) {
  const double e = pass == passes - 1 ? 0.0 : 0.02 / std::pow(4.0, pass);  // [m]
  const Eigen::AngleAxisd R(0.17 * e * std::sin(0.9 * k + pass),           // 0.2 deg at 2 cm
                            sl::Vec3(std::sin(1.1 * k), std::cos(0.7 * k), 1.0).normalized());
  const sl::Vec3 t(e * std::sin(1.3 * k + pass), e * std::cos(0.7 * k), 0.5 * e * std::sin(k));
  const sl::Vec3& c = run.sensor[k];
  out->clear();
  // At most max_points of the scan, by even stride (as the pipeline picks registration points).
  const std::vector<sl::Vec3>& scan = run.scans[k];
  const size_t n = std::min(scan.size(), max_points);
  for (size_t i = 0; i < n; ++i) {
    const sl::Vec3& p = scan[i * scan.size() / n];
    out->push_back(R * (p - c) + c + t);
  }
}

struct Totals {
  std::vector<double> per_scan;  // [s]
  double query = 0.0, update = 0.0;
  size_t knn_found = 0, radius_found = 0;
};

void report(benchmark::State& state, const Totals& t, size_t map_points) {
  const double total = t.query + t.update;
  state.SetIterationTime(total);
  state.counters["per_scan_median_ms"] = 1e3 * median(t.per_scan);
  state.counters["total_ms"] = 1e3 * total;
  state.counters["query_ms"] = 1e3 * t.query;
  state.counters["update_ms"] = 1e3 * t.update;
  state.counters["knn_found"] = static_cast<double>(t.knn_found);
  state.counters["radius_found"] = static_cast<double>(t.radius_found);
  state.counters["final_map_points"] = static_cast<double>(map_points);
}

// The query loads both map benchmarks run, so the two sides always compare the same work:
// {passes, radius_every, points} = the old 6000 k-NN queries, the pipeline's load at c4bd9d8,
// and its load after the per-scan speed work (e08e564).
void mapLoads(benchmark::internal::Benchmark* b) {
  b->ArgNames({"passes", "radius_every", "points", "moments", "sorted"})
      ->Args({1, 0, 6000, 0, 1})
      ->Args({4, 16, 6000, 0, 1})
      ->Args({2, 16, 1500, 0, 1})
      ->Args({2, 16, 1500, 1, 0})
      ->Args({2, 16, 1500, 1, 1})
      ->Args({2, 16, 1200, 1, 1})
      ->Iterations(1)
      ->UseManualTime()
      ->Unit(benchmark::kMillisecond);
}

void BM_OctreeMapUpdateQuery(benchmark::State& state) {
  const MapRun& run = mapRun();
  const int passes = static_cast<int>(state.range(0));
  const int radius_every = static_cast<int>(state.range(1));
  const size_t max_points = static_cast<size_t>(state.range(2));
  const bool moments = state.range(3) != 0;
  const bool batch = state.range(4) != 0;
  for (auto _ : state) {
    sl::DynamicOctreeMap map;
    sl::KnnBatch knn_batch;
    std::vector<sl::Vec3> radius_queries;
    std::vector<sl::PointMoments> batch_moments;
    sl::PointMoments m;
    double moment_trace = 0.0;  // consumed, so the sums cannot be optimised away
    std::vector<sl::Neighbor> nn;
    std::vector<sl::Vec3> queries;
    Totals t;
    for (int k = 0; k < kScans; ++k) {
      double scan_time = 0.0;
      for (int j = 0; k > 0 && j < passes; ++j) {
        passQueries(run, k, j, passes, max_points, &queries);  // untimed
        const double a = threadCpuSeconds();
        if (batch) {
          map.knnBatch(queries, kNeighbors, kMaxDistance, &knn_batch);
          for (const int n : knn_batch.count) t.knn_found += static_cast<size_t>(n);
          radius_queries.clear();
          for (size_t i = 0; radius_every > 0 && i < queries.size(); i += radius_every)
            radius_queries.push_back(queries[i]);
          if (moments) {
            map.radiusMomentsBatch(radius_queries, kRingArcRadius, &batch_moments);
            for (const auto& bm : batch_moments) {
              t.radius_found += bm.count;
              moment_trace += bm.outer.trace();
            }
          } else {
            for (const auto& q : radius_queries) {
              map.radiusUnordered(q, kRingArcRadius, &nn);
              t.radius_found += nn.size();
            }
          }
        }
        for (size_t i = 0; !batch && i < queries.size(); ++i) {
          map.knn(queries[i], kNeighbors, kMaxDistance, &nn);
          t.knn_found += nn.size();
          if (radius_every > 0 && i % radius_every == 0) {
            if (moments) {
              map.radiusMoments(queries[i], kRingArcRadius, &m);
              t.radius_found += m.count;
              moment_trace += m.outer.trace();
            } else {
              map.radiusUnordered(queries[i], kRingArcRadius, &nn);
              t.radius_found += nn.size();
            }
          }
        }
        const double dt = threadCpuSeconds() - a;
        t.query += dt;
        scan_time += dt;
      }
      const double a = threadCpuSeconds();
      map.insert(run.scans[k]);
      map.removeFarVoxels(run.sensor[k], kMapRadius);
      const double dt = threadCpuSeconds() - a;
      t.update += dt;
      t.per_scan.push_back(scan_time + dt);
    }
    report(state, t, map.numPoints());
    state.counters["moment_trace"] = moment_trace;
  }
}
BENCHMARK(BM_OctreeMapUpdateQuery)->Apply(mapLoads);

void BM_KdTreeRebuildQuery(benchmark::State& state) {
  const MapRun& run = mapRun();
  const int passes = static_cast<int>(state.range(0));
  const int radius_every = static_cast<int>(state.range(1));
  const size_t max_points = static_cast<size_t>(state.range(2));
  const bool moments = state.range(3) != 0;
  const bool sorted = state.range(4) != 0;
  for (auto _ : state) {
    sl::DynamicOctreeMap local_map;  // defines the local map's content (untimed)
    std::vector<uint32_t> order;
    double moment_trace = 0.0;
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
    pcl::KdTreeFLANN<pcl::PointXYZ> tree(/*sorted=*/false);  // the radius hits in any order
    std::vector<int> idx(kNeighbors);
    std::vector<float> d2(kNeighbors);
    std::vector<sl::Vec3> queries;
    Totals t;
    for (int k = 0; k < kScans; ++k) {
      double scan_time = 0.0;
      for (int j = 0; k > 0 && j < passes; ++j) {
        passQueries(run, k, j, passes, max_points, &queries);  // untimed
        const double a = threadCpuSeconds();
        order.resize(queries.size());
        if (sorted)
          local_map.spatialOrder(queries, &order);
        else
          for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<uint32_t>(i);
        for (const uint32_t i : order) {
          const pcl::PointXYZ p(static_cast<float>(queries[i].x()),
                                static_cast<float>(queries[i].y()),
                                static_cast<float>(queries[i].z()));
          const int n = tree.nearestKSearch(p, kNeighbors, idx, d2);
          for (int m = 0; m < n; ++m) t.knn_found += d2[m] <= kMaxDistance * kMaxDistance;
          if (radius_every > 0 && i % radius_every == 0) {
            const int n_hits = tree.radiusSearch(p, kRingArcRadius, idx, d2);
            t.radius_found += n_hits;
            if (moments) {
              // The same sums as DynamicOctreeMap::radiusMoments, about the query [m, m^2].
              sl::PointMoments m;
              m.origin = queries[i];
              for (int h = 0; h < n_hits; ++h) {
                const pcl::PointXYZ& c = (*cloud)[idx[h]];
                m.add(sl::Vec3(c.x, c.y, c.z));
              }
              m.mirror();
              moment_trace += m.outer.trace();
            }
          }
        }
        const double dt = threadCpuSeconds() - a;
        t.query += dt;
        scan_time += dt;
      }
      // The same local map as the octree holds after this scan's update, copied untimed.
      local_map.insert(run.scans[k]);
      local_map.removeFarVoxels(run.sensor[k], kMapRadius);
      const auto pts = local_map.points();
      cloud->resize(pts.size());
      for (size_t i = 0; i < pts.size(); ++i)
        (*cloud)[i] = pcl::PointXYZ(static_cast<float>(pts[i].x()), static_cast<float>(pts[i].y()),
                                    static_cast<float>(pts[i].z()));
      const double a = threadCpuSeconds();
      tree.setInputCloud(cloud);  // the full rebuild the octree avoids
      const double dt = threadCpuSeconds() - a;
      t.update += dt;
      t.per_scan.push_back(scan_time + dt);
    }
    report(state, t, cloud->size());
    state.counters["moment_trace"] = moment_trace;
  }
}
BENCHMARK(BM_KdTreeRebuildQuery)->Apply(mapLoads);

}  // namespace

namespace {

// One association pass's k-NN on the map grown over the first 150 scans of the same run: the
// 1500 even-stride points of each of scans 150..159 at their first-pass pose error, per iteration
// (15000 queries, k = 8 within 1 m). batch 1 = knnBatch per scan (the pipeline), 0 = knn per
// query in scan order. Isolates the query cost from the update and the 300-scan totals.
void BM_OctreeKnnPass(benchmark::State& state) {
  const MapRun& run = mapRun();
  static const sl::DynamicOctreeMap map = [&run] {
    sl::DynamicOctreeMap m;
    for (int k = 0; k < 150; ++k) {
      m.insert(run.scans[k]);
      m.removeFarVoxels(run.sensor[k], kMapRadius);
    }
    return m;
  }();
  std::vector<std::vector<sl::Vec3>> passes(10);
  for (int k = 0; k < 10; ++k) passQueries(run, 150 + k, 0, 2, 1500, &passes[k]);
  const bool batch = state.range(0) != 0;
  sl::KnnBatch out;
  std::vector<sl::Neighbor> nn;
  size_t found = 0;
  for (auto _ : state) {
    found = 0;
    for (const auto& queries : passes) {
      if (batch) {
        map.knnBatch(queries, kNeighbors, kMaxDistance, &out);
        for (const int n : out.count) found += static_cast<size_t>(n);
      } else {
        for (const auto& q : queries) {
          map.knn(q, kNeighbors, kMaxDistance, &nn);
          found += nn.size();
        }
      }
    }
    benchmark::DoNotOptimize(found);
  }
  state.counters["found"] = static_cast<double>(found);
  state.SetItemsProcessed(state.iterations() * 15000);
}
BENCHMARK(BM_OctreeKnnPass)->ArgName("batch")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
