// DynamicOctreeMap: k-NN and radius queries equal brute force over the stored points (random and
// scan-like planar data, fixed seeds), stored points equal the inserted ones to float precision,
// insertion leaves other voxels untouched, the density and distance bounds hold, and bad
// parameters throw.
#include "dynamic_octree_map.h"
#include "knn_selection.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <random>

namespace superodom {
namespace lidar {
namespace {

std::vector<Eigen::Vector3d> randomPoints(size_t n, double extent, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-extent, extent);
  std::vector<Eigen::Vector3d> pts(n);
  for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), 0.3 * u(rng));
  return pts;
}

std::vector<double> bruteForceSquared(const std::vector<Eigen::Vector3d>& pts,
                                      const Eigen::Vector3d& q, double r) {
  std::vector<double> d;
  for (const auto& p : pts)
    if ((p - q).squaredNorm() <= r * r) d.push_back((p - q).squaredNorm());
  std::sort(d.begin(), d.end());
  return d;
}

// Checks k-NN (both overloads) and radius queries against brute force over map.points(), the
// set the map actually stores (offsets are kept as floats, see dynamic_octree_map.h).
void expectQueriesEqualBruteForce(const DynamicOctreeMap& map,
                                  const std::vector<Eigen::Vector3d>& queries,
                                  const std::vector<double>& radii, const std::vector<int>& ks) {
  const auto stored = map.points();
  ASSERT_EQ(stored.size(), map.numPoints());
  std::vector<Neighbor> buffer;
  for (const auto& q : queries) {
    for (double r : radii) {
      const auto ref = bruteForceSquared(stored, q, r);
      const auto rad = map.radius(q, r);
      ASSERT_EQ(rad.size(), ref.size()) << "query " << q.transpose() << " r=" << r;
      for (size_t i = 0; i < ref.size(); ++i) ASSERT_EQ(rad[i].squared_distance, ref[i]);
      // The unordered variant returns the same set (same points, same exact distances).
      map.radiusUnordered(q, r, &buffer);
      ASSERT_EQ(buffer.size(), ref.size());
      std::vector<double> unordered;
      for (const auto& n : buffer) {
        ASSERT_EQ((n.point - q).squaredNorm(), n.squared_distance);
        unordered.push_back(n.squared_distance);
      }
      std::sort(unordered.begin(), unordered.end());
      ASSERT_EQ(unordered, ref);
      // The moments are of exactly that set (same count), about q; their sums equal the
      // brute-force ones up to summation order.
      PointMoments m;
      map.radiusMoments(q, r, &m);
      ASSERT_EQ(m.count, ref.size());
      ASSERT_EQ(m.origin, q);
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
      for (const auto& p : stored)
        if ((p - q).squaredNorm() <= r * r) {
          sum += p - q;
          outer += (p - q) * (p - q).transpose();
        }
      const double tol = 1e-12 * (1.0 + static_cast<double>(ref.size())) * (1.0 + r * r);
      ASSERT_LT((m.sum - sum).cwiseAbs().maxCoeff(), tol);
      ASSERT_LT((m.outer - outer).cwiseAbs().maxCoeff(), tol);
      for (int k : ks) {
        const auto nn = map.knn(q, k, r);
        map.knn(q, k, r, &buffer);
        ASSERT_EQ(nn.size(), std::min<size_t>(k, ref.size())) << "k=" << k << " r=" << r;
        ASSERT_EQ(buffer.size(), nn.size());
        for (size_t i = 0; i < nn.size(); ++i) {
          ASSERT_EQ(nn[i].squared_distance, ref[i]) << "k=" << k << " r=" << r << " i=" << i;
          ASSERT_EQ(buffer[i].squared_distance, ref[i]);
          ASSERT_EQ((nn[i].point - q).squaredNorm(), nn[i].squared_distance);
        }
      }
    }
  }
}

// The batch calls return exactly (same points, same bits, same order) what the single queries
// return, query by query, so they equal brute force too. The queries are shuffled first: the batch
// answers them in its own spatial order and must write every result back to its own query.
void expectBatchesEqualSingleQueries(const DynamicOctreeMap& map,
                                     std::vector<Eigen::Vector3d> queries,
                                     const std::vector<double>& radii, const std::vector<int>& ks) {
  std::mt19937 rng(11);
  std::shuffle(queries.begin(), queries.end(), rng);
  queries.emplace_back(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0);  // no results
  queries.insert(queries.begin(), Eigen::Vector3d(0.0, std::numeric_limits<double>::infinity(), 0));
  std::vector<uint32_t> order;
  map.spatialOrder(queries, &order);
  std::vector<uint32_t> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  for (size_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i);  // a permutation
  KnnBatch batch;
  std::vector<Neighbor> single;
  std::vector<PointMoments> moments;
  PointMoments m;
  size_t full = 0;  // queries with k neighbours nearer than r (where the guessed bound acts)
  for (double r : radii) {
    for (int k : ks) {
      map.knnBatch(queries, k, r, &batch);
      ASSERT_EQ(batch.k, k);
      ASSERT_EQ(batch.count.size(), queries.size());
      for (size_t i = 0; i < queries.size(); ++i) {
        map.knn(queries[i], k, r, &single);
        ASSERT_EQ(batch.size(i), single.size()) << "query " << i << " k=" << k << " r=" << r;
        for (size_t j = 0; j < single.size(); ++j) {
          ASSERT_EQ(batch.begin(i)[j].point, single[j].point) << i << " " << j;
          ASSERT_EQ(batch.begin(i)[j].squared_distance, single[j].squared_distance);
        }
        full += single.size() == static_cast<size_t>(k);
      }
    }
    map.radiusMomentsBatch(queries, r, &moments);
    ASSERT_EQ(moments.size(), queries.size());
    for (size_t i = 0; i < queries.size(); ++i) {
      map.radiusMoments(queries[i], r, &m);
      ASSERT_EQ(moments[i].count, m.count) << "query " << i << " r=" << r;
      if (queries[i].allFinite()) {
        ASSERT_EQ(moments[i].origin, m.origin);
      }
      ASSERT_EQ(moments[i].sum, m.sum);
      ASSERT_EQ(moments[i].outer, m.outer);
    }
  }
  EXPECT_GT(full, queries.size());  // the data exercise the guessed bound
}

TEST(DynamicOctreeMap, KnnAndRadiusEqualBruteForce) {
  std::mt19937 rng(42);
  DynamicOctreeMapParams params;
  params.voxel_size = 1.5;
  params.min_point_spacing = 0.0;  // keep every point
  params.max_points_per_voxel = 1 << 20;
  params.leaf_capacity = 8;
  params.min_leaf_size = 0.05;
  DynamicOctreeMap map(params);
  const auto pts = randomPoints(20000, 10.0, rng);
  // Insert in several batches (a map grows scan by scan).
  for (size_t b = 0; b < 4; ++b)
    map.insert(std::vector<Eigen::Vector3d>(pts.begin() + b * 5000, pts.begin() + (b + 1) * 5000));
  ASSERT_EQ(map.numPoints(), pts.size());
  // Every inserted point is stored to float precision of its offset in the voxel.
  for (size_t i = 0; i < pts.size(); i += 7) {
    const auto nn = map.knn(pts[i], 1, 0.1);
    ASSERT_EQ(nn.size(), 1u);
    EXPECT_LT(std::sqrt(nn[0].squared_distance), 1e-6);
  }
  std::uniform_real_distribution<double> u(-11.0, 11.0);
  std::vector<Eigen::Vector3d> queries(300);
  for (auto& q : queries) q = Eigen::Vector3d(u(rng), u(rng), 0.3 * u(rng));
  // r = 2.5 spans more than 27 voxels: the large-sphere path.
  expectQueriesEqualBruteForce(map, queries, {0.3, 1.0, 2.5}, {1, 5, 20, 32, 40});
  expectBatchesEqualSingleQueries(map, queries, {0.3, 1.0, 2.5}, {1, 5, 20, 32, 40});
}

// Scan-like data: points on the floor and walls of a room, some on exact grid lines (ties), with
// the density bound active and the default voxel/leaf parameters of the LiDAR pipeline.
TEST(DynamicOctreeMap, ScanLikeSurfacesEqualBruteForce) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-12.0, 12.0), h(0.0, 3.0);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 30000; ++i) {
    switch (i % 4) {
      case 0:
        pts.emplace_back(u(rng), u(rng), noise(rng));
        break;  // floor
      case 1:
        pts.emplace_back(12.0 + noise(rng), u(rng), h(rng));
        break;  // wall x
      case 2:
        pts.emplace_back(u(rng), -12.0 + noise(rng), h(rng));
        break;  // wall y
      default:
        pts.emplace_back(0.1 * (i % 97), 0.1 * (i % 89), 0.0);
        break;  // grid ties
    }
  }
  DynamicOctreeMap map;  // pipeline defaults: voxel 2 m, spacing 0.1 m, leaf 16
  for (size_t b = 0; b < pts.size(); b += 6000)
    map.insert(std::vector<Eigen::Vector3d>(pts.begin() + b,
                                            pts.begin() + std::min(pts.size(), b + 6000)));
  EXPECT_LT(map.numPoints(), pts.size());  // the density bound dropped some
  std::vector<Eigen::Vector3d> queries;
  for (int i = 0; i < 200; ++i)
    queries.push_back(pts[(i * 131) % pts.size()] +
                      Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  queries.emplace_back(0.0, 0.0, 0.0);  // exactly on voxel corners
  queries.emplace_back(2.0, -2.0, 0.0);
  expectQueriesEqualBruteForce(map, queries, {0.2, 1.0}, {1, 8, 10});
  // Batches: the same queries plus dense ones (consecutive queries a few cm apart, the warm
  // start's usual case, including the tied grid points).
  for (int i = 0; i < 400; ++i)
    queries.push_back(pts[(i * 37) % pts.size()] + Eigen::Vector3d(0.01 * (i % 5), 0.0, 0.0));
  expectBatchesEqualSingleQueries(map, queries, {0.2, 1.0, 1.5}, {1, 8, 10});
}

// A k-NN batch guesses each query's bound from the previous query's k-th distance: a sparse
// query right after a dense one (same quarter-voxel cell, so answered next) must be searched
// again with the full radius and still equal the single query.
TEST(DynamicOctreeMap, KnnBatchEqualsSingleQueriesWhenTheGuessFails) {
  DynamicOctreeMapParams params;
  params.min_point_spacing = 0.0;
  DynamicOctreeMap map(params);  // voxel 2 m: cells of 0.5 m
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j) pts.emplace_back(0.05 + 0.005 * i, 0.05 + 0.005 * j, 0.05);
  map.insert(pts);
  const std::vector<Eigen::Vector3d> queries = {{0.07, 0.07, 0.05}, {0.45, 0.45, 0.45}};
  std::vector<uint32_t> order;
  map.spatialOrder(queries, &order);
  ASSERT_EQ(order, std::vector<uint32_t>({0, 1}));  // the dense query is answered first
  const auto dense = map.knn(queries[0], 8, 1.0), sparse = map.knn(queries[1], 8, 1.0);
  ASSERT_EQ(dense.size(), 8u);
  ASSERT_EQ(sparse.size(), 8u);
  ASSERT_GT(sparse.back().squared_distance, 4.0 * dense.back().squared_distance);  // guess fails
  KnnBatch batch;
  map.knnBatch(queries, 8, 1.0, &batch);
  for (size_t i = 0; i < 2; ++i) {
    const auto& single = i == 0 ? dense : sparse;
    ASSERT_EQ(batch.size(i), single.size());
    for (size_t j = 0; j < single.size(); ++j) {
      EXPECT_EQ(batch.begin(i)[j].point, single[j].point);
      EXPECT_EQ(batch.begin(i)[j].squared_distance, single[j].squared_distance);
    }
  }
}

TEST(DynamicOctreeMap, InsertTouchesOnlyTheVoxelsItFallsIn) {
  std::mt19937 rng(11);
  DynamicOctreeMap map;
  const auto a = randomPoints(5000, 5.0, rng);
  map.insert(a);
  const size_t voxels_a = map.numVoxels();
  std::vector<Eigen::Vector3d> queries(100);
  std::uniform_real_distribution<double> u(-5.0, 5.0);
  for (auto& q : queries) q = Eigen::Vector3d(u(rng), u(rng), 0.3 * u(rng));
  std::vector<std::vector<Neighbor>> before;
  for (const auto& q : queries) before.push_back(map.knn(q, 8, 1.0));
  // A second "scan" 100 m away: new voxels only, the old ones answer exactly as before.
  auto b = randomPoints(5000, 5.0, rng);
  for (auto& p : b) p.x() += 100.0;
  const size_t stored = map.insert(b);
  DynamicOctreeMap only_b;
  EXPECT_EQ(only_b.insert(b), stored);
  EXPECT_EQ(map.numVoxels(), voxels_a + only_b.numVoxels());
  for (size_t i = 0; i < queries.size(); ++i) {
    const auto nn = map.knn(queries[i], 8, 1.0);
    ASSERT_EQ(nn.size(), before[i].size());
    for (size_t j = 0; j < nn.size(); ++j) EXPECT_EQ(nn[j].point, before[i][j].point);
  }
  EXPECT_GT(map.memoryBytes(), only_b.memoryBytes());
  EXPECT_GT(map.numNodes(), map.numVoxels() - 1);
}

TEST(DynamicOctreeMap, DensityBoundKeepsPointsApartWithinAVoxel) {
  std::mt19937 rng(7);
  DynamicOctreeMapParams params;
  params.voxel_size = 2.0;
  params.min_point_spacing = 0.2;
  DynamicOctreeMap map(params);
  const auto pts = randomPoints(30000, 3.0, rng);
  const size_t stored = map.insert(pts);
  EXPECT_LT(stored, pts.size() / 2);
  EXPECT_EQ(stored, map.numPoints());
  // Re-inserting the same points adds nothing: every one is within spacing of a stored point.
  EXPECT_EQ(map.insert(pts), 0u);
  const auto kept = map.points();
  for (const auto& p : kept) {
    const auto nn = map.knn(p, 2, 1.0);
    ASSERT_GE(nn.size(), 1u);
    EXPECT_EQ(nn[0].squared_distance, 0.0);
    // A closer neighbour than the spacing can only be across a voxel border.
    if (nn.size() == 2 && nn[1].squared_distance < 0.04) {
      const Eigen::Vector3d a = (p / 2.0).array().floor(), b = (nn[1].point / 2.0).array().floor();
      EXPECT_NE(a, b);
    }
  }
}

// The density test decides exactly like the definition: a point is stored iff its voxel holds
// fewer than max_points_per_voxel points and none within min_point_spacing (exact distance to
// the stored, float-offset points). Checked against that rule applied point by point, on
// surfaces near leaf and voxel faces (where the leaf-first shortcut has to fall back to the
// voxel search) and with points just inside and outside the spacing, for two leaf shapes.
TEST(DynamicOctreeMap, DensityBoundEqualsThePointByPointRule) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3.0, 3.0), jitter(-0.02, 0.02);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 6000; ++i) {
    // A floor, a wall at a voxel face (x = 2) and one at a leaf face (y = 0.5 in 2 m voxels).
    const int s = i % 3;
    const double a = u(rng), b = u(rng);
    if (s == 0) pts.emplace_back(a, b, jitter(rng));
    if (s == 1) pts.emplace_back(2.0 + jitter(rng), a, 0.5 * b);
    if (s == 2) pts.emplace_back(a, 0.5 + jitter(rng), 0.5 * b);
  }
  // Copies just inside and just outside the spacing of earlier points (not exactly at it: there
  // the last bit of the distance depends on the order of the three squares' sum).
  for (int i = 0; i < 300; ++i)
    pts.push_back(pts[i] + Eigen::Vector3d(i % 2 ? 0.0999 : 0.1001, 0.0, 0.0));
  for (const auto& [capacity, min_leaf] :
       std::vector<std::pair<int, double>>{{64, 0.4}, {8, 0.05}}) {
    DynamicOctreeMapParams params;
    params.voxel_size = 2.0;
    params.min_point_spacing = 0.1;
    params.max_points_per_voxel = 400;
    params.leaf_capacity = capacity;
    params.min_leaf_size = min_leaf;
    DynamicOctreeMap map(params);
    // Reference: per voxel, the stored points as the map represents them (centre + float
    // offset), tested by brute force.
    std::map<std::array<int64_t, 3>, std::vector<Eigen::Vector3d>> ref;
    size_t expected = 0;
    for (size_t start = 0; start < pts.size(); start += 1000) {
      const std::vector<Eigen::Vector3d> batch(pts.begin() + start,
                                               pts.begin() + std::min(pts.size(), start + 1000));
      for (const auto& p : batch) {
        const Eigen::Vector3d f = (p / 2.0).array().floor();
        auto& stored = ref[{static_cast<int64_t>(f.x()), static_cast<int64_t>(f.y()),
                            static_cast<int64_t>(f.z())}];
        if (static_cast<int>(stored.size()) >= params.max_points_per_voxel) continue;
        const Eigen::Vector3d center = (f + Eigen::Vector3d::Constant(0.5)) * 2.0;
        bool near = false;
        for (const auto& s : stored) near = near || (s - p).squaredNorm() <= 0.1 * 0.1;
        if (near) continue;
        stored.push_back(center + (p - center).cast<float>().cast<double>());
        ++expected;
      }
      map.insert(batch);
      ASSERT_EQ(map.numPoints(), expected) << "capacity " << capacity;
    }
    std::vector<std::array<double, 3>> got, want;
    for (const auto& p : map.points()) got.push_back({p.x(), p.y(), p.z()});
    for (const auto& [key, stored] : ref)
      for (const auto& p : stored) want.push_back({p.x(), p.y(), p.z()});
    std::sort(got.begin(), got.end());
    std::sort(want.begin(), want.end());
    // The same points (to the float offsets' rounding: the reference rounds its own offsets).
    ASSERT_EQ(got.size(), want.size());
    for (size_t i = 0; i < got.size(); ++i)
      for (int a = 0; a < 3; ++a)
        ASSERT_NEAR(got[i][a], want[i][a], 1e-6) << "capacity " << capacity;
  }
}

TEST(DynamicOctreeMap, MaxPointsPerVoxelAndFarVoxelRemoval) {
  std::mt19937 rng(3);
  DynamicOctreeMapParams params;
  params.voxel_size = 1.0;
  params.min_point_spacing = 0.0;
  params.max_points_per_voxel = 10;
  DynamicOctreeMap map(params);
  map.insert(randomPoints(50000, 20.0, rng));
  EXPECT_LE(map.numPoints(), map.numVoxels() * 10);
  const size_t before = map.numVoxels();
  const size_t removed = map.removeFarVoxels(Eigen::Vector3d::Zero(), 8.0);
  EXPECT_GT(removed, 0u);
  EXPECT_EQ(map.numVoxels(), before - removed);
  for (const auto& p : map.points()) EXPECT_LT(p.norm(), 8.0 + 1.0);
  size_t count = map.points().size();
  EXPECT_EQ(count, map.numPoints());
}

// Leaves that cannot split (half edge below min_leaf_size) chain several point blocks; leaves
// with a capacity beyond the split buffer, several block chains per split: both still answer
// like brute force.
TEST(DynamicOctreeMap, ChainedBlocksAndLargeLeavesEqualBruteForce) {
  std::mt19937 rng(17);
  for (const auto& [capacity, min_leaf] :
       std::vector<std::pair<int, double>>{{4, 2.0}, {100, 0.05}}) {
    DynamicOctreeMapParams params;
    params.voxel_size = 1.0;
    params.min_point_spacing = 0.0;
    params.max_points_per_voxel = 1 << 20;
    params.leaf_capacity = capacity;
    params.min_leaf_size = min_leaf;  // 2.0: the root (half edge 0.5) never splits
    DynamicOctreeMap map(params);
    const auto pts = randomPoints(6000, 2.0, rng);
    map.insert(pts);
    ASSERT_EQ(map.numPoints(), pts.size());
    if (min_leaf > 1.0) {
      EXPECT_EQ(map.numNodes(), map.numVoxels());  // one leaf per voxel
    }
    std::uniform_real_distribution<double> u(-2.2, 2.2);
    std::vector<Eigen::Vector3d> queries(60);
    for (auto& q : queries) q = Eigen::Vector3d(u(rng), u(rng), 0.3 * u(rng));
    expectQueriesEqualBruteForce(map, queries, {0.15, 0.6}, {1, 8});
  }
}

// Dropping voxels rearranges the hash table (backward-shift deletion, the last voxel moved into
// the hole): after many removals and re-insertions every query still equals brute force, and
// points() holds exactly the surviving voxels.
TEST(DynamicOctreeMap, QueriesStayExactAcrossRemovalsAndReinsertion) {
  std::mt19937 rng(23);
  DynamicOctreeMapParams params;
  params.voxel_size = 0.5;  // many voxels: long probe sequences in the table
  params.min_point_spacing = 0.02;
  DynamicOctreeMap map(params);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Vector3d sensor = Eigen::Vector3d::Zero();
  for (int step = 0; step < 12; ++step) {
    // A "scan" around a sensor walking along x; the map keeps 4 m around it.
    std::vector<Eigen::Vector3d> scan(3000);
    for (auto& p : scan) p = sensor + Eigen::Vector3d(4.0 * u(rng), 4.0 * u(rng), 0.5 * u(rng));
    map.insert(scan);
    map.removeFarVoxels(sensor, 4.0);
    for (const auto& p : map.points()) EXPECT_LE((p - sensor).norm(), 4.0 + 0.5);
    sensor.x() += 0.7;
  }
  EXPECT_EQ(map.points().size(), map.numPoints());
  std::vector<Eigen::Vector3d> queries(80);
  for (auto& q : queries) q = sensor + Eigen::Vector3d(4.0 * u(rng), 4.0 * u(rng), 0.5 * u(rng));
  expectQueriesEqualBruteForce(map, queries, {0.3, 1.2}, {1, 8});
  // A copy answers alike; clear() empties and the map is reusable.
  const DynamicOctreeMap copy = map;
  expectQueriesEqualBruteForce(copy, {queries[0], queries[1]}, {1.0}, {5});
  map.clear();
  EXPECT_TRUE(map.empty());
  EXPECT_EQ(map.numVoxels(), 0u);
  EXPECT_TRUE(map.knn(queries[0], 3, 10.0).empty());
  map.insert({Eigen::Vector3d(1.0, 2.0, 3.0)});
  EXPECT_EQ(map.knn(Eigen::Vector3d(1.0, 2.0, 3.1), 3, 1.0).size(), 1u);
}

// Radius moments of dense voxels far from the origin (offsets from the query must not lose the
// small covariances to the large coordinates), in shallow and deep trees, with spheres that
// swallow whole voxels and spheres whose surface cuts leaves: the count equals brute force
// exactly, the sums to rounding, and the batch equals the single query bit for bit.
TEST(DynamicOctreeMap, RadiusMomentsFarFromTheOriginEqualBruteForce) {
  std::mt19937 rng(23);
  const Eigen::Vector3d far(1234.5, -2345.25, 60.0);  // [m]
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  std::vector<Eigen::Vector3d> pts(40000);
  for (auto& p : pts) p = far + Eigen::Vector3d(u(rng), u(rng), 0.5 * u(rng));
  for (const auto& [capacity, min_leaf] :
       std::vector<std::pair<int, double>>{{64, 0.4}, {8, 0.05}}) {
    DynamicOctreeMapParams params;
    params.min_point_spacing = 0.0;
    params.max_points_per_voxel = 1 << 20;
    params.leaf_capacity = capacity;
    params.min_leaf_size = min_leaf;
    DynamicOctreeMap map(params);
    map.insert(std::vector<Eigen::Vector3d>(pts.begin(), pts.begin() + 15000));
    map.insert(std::vector<Eigen::Vector3d>(pts.begin() + 15000, pts.end()));
    const auto stored = map.points();
    std::vector<Eigen::Vector3d> queries;
    for (int i = 0; i < 60; ++i) queries.push_back(far + Eigen::Vector3d(u(rng), u(rng), 0.0));
    queries.push_back(far.array().floor());   // on voxel corners
    for (const double r : {0.3, 1.5, 2.9}) {  // 2.9 m: every voxel of the 3x3x3 block can fit
      std::vector<PointMoments> batch;
      map.radiusMomentsBatch(queries, r, &batch);
      for (size_t i = 0; i < queries.size(); ++i) {
        const Eigen::Vector3d& q = queries[i];
        size_t count = 0;
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
        for (const auto& p : stored)
          if ((p - q).squaredNorm() <= r * r) {
            ++count;
            sum += p - q;
            outer += (p - q) * (p - q).transpose();
          }
        PointMoments m;
        map.radiusMoments(q, r, &m);
        ASSERT_EQ(m.count, count) << "query " << i << " r=" << r << " capacity " << capacity;
        const double tol = 1e-12 * (1.0 + static_cast<double>(count)) * (1.0 + r * r);
        EXPECT_LT((m.sum - sum).cwiseAbs().maxCoeff(), tol);
        EXPECT_LT((m.outer - outer).cwiseAbs().maxCoeff(), tol);
        EXPECT_EQ(m.outer, m.outer.transpose());
        // The batch takes the same nodes: bit-equal to the single query.
        EXPECT_EQ(batch[i].count, m.count);
        EXPECT_EQ(batch[i].sum, m.sum);
        EXPECT_EQ(batch[i].outer, m.outer);
      }
    }
  }
}

// The moments of a radius query are accumulated while searching, and leaves inside the ball are
// taken whole without the distance test: the result must be bit-equal to PointMoments::add over
// the same query's radiusUnordered() hits in their (visit) order, including balls whose surface
// passes through stored points and leaves only just inside or outside it.
TEST(DynamicOctreeMap, RadiusMomentsEqualTheSumsOverTheHitsInVisitOrder) {
  std::mt19937 rng(29);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  DynamicOctreeMap map;  // the pipeline's shape: 2 m voxels, leaves down to 0.5 m
  std::vector<Eigen::Vector3d> pts(30000);
  for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), 0.4 * u(rng));
  // A grid on the leaf corners (multiples of 0.25 m) as well: exact distances to dyadic queries.
  for (int i = -8; i <= 8; ++i)
    for (int j = -8; j <= 8; ++j) pts.emplace_back(0.25 * i, 0.25 * j, 0.0);
  map.insert(pts);
  std::vector<Eigen::Vector3d> queries;
  for (int i = 0; i < 40; ++i) queries.emplace_back(u(rng), u(rng), 0.2 * u(rng));
  for (int i = -4; i <= 4; ++i)
    queries.emplace_back(0.25 * i, 0.5, 0.0);  // grid points on the sphere
  std::vector<Neighbor> hits;
  for (const double r : {0.5, 1.0, 1.5, 2.5}) {
    std::vector<PointMoments> batch;
    map.radiusMomentsBatch(queries, r, &batch);
    size_t found = 0;
    for (size_t i = 0; i < queries.size(); ++i) {
      map.radiusUnordered(queries[i], r, &hits);
      PointMoments ref;
      ref.origin = queries[i];
      for (const auto& h : hits) ref.add(h.point);
      ref.mirror();
      PointMoments m;
      map.radiusMoments(queries[i], r, &m);
      ASSERT_EQ(m.count, ref.count) << "query " << i << " r=" << r;
      EXPECT_EQ(m.sum, ref.sum) << "query " << i << " r=" << r;
      EXPECT_EQ(m.outer, ref.outer) << "query " << i << " r=" << r;
      EXPECT_EQ(batch[i].outer, ref.outer);
      found += m.count;
    }
    EXPECT_GT(found, 0u);  // the balls hold points
  }
}

// Knn8Collector (k <= 8, branch-free) keeps exactly what SmallKnnCollector keeps, entry for entry
// and bound for bound, for offer sequences full of ties (distances from a few values) and
// resets, for every k it serves.
#if defined(__SSE2__)
TEST(KnnSelection, Knn8EqualsTheInsertionSortReferenceWithTies) {
  std::mt19937 rng(31);
  std::uniform_int_distribution<int> level(0, 6), coin(0, 40);
  for (int k = 1; k <= detail::Knn8Collector::kCap; ++k) {
    for (const double b0 : {std::numeric_limits<double>::infinity(), 2.5}) {
      detail::SmallKnnCollector ref(k, b0);
      detail::Knn8Collector sel(k, b0);
      int id = 0;
      for (int step = 0; step < 4000; ++step) {
        if (coin(rng) == 0) {  // a new query
          ref.reset(b0);
          sel.reset(b0);
        }
        const double d = 0.5 * level(rng);
        const Eigen::Vector3d p(id++, d, 0.0);  // x identifies the offer
        ref.accept(p, d);
        sel.accept(p, d);
        ASSERT_EQ(sel.n, ref.n) << "k=" << k << " step " << step;
        ASSERT_EQ(sel.bound2, ref.bound2) << "k=" << k << " step " << step;
        std::vector<Neighbor> a, b;
        ref.write(&a);
        sel.write(&b);
        for (int i = 0; i < ref.n; ++i) {
          ASSERT_EQ(b[i].squared_distance, a[i].squared_distance) << "k=" << k << " step " << step;
          ASSERT_EQ(b[i].point, a[i].point) << "k=" << k << " step " << step << " entry " << i;
        }
      }
    }
  }
}
#endif

TEST(DynamicOctreeMap, RejectsBadInputAndParams) {
  DynamicOctreeMapParams bad;
  bad.voxel_size = 0.0;
  EXPECT_THROW(DynamicOctreeMap{bad}, std::invalid_argument);
  DynamicOctreeMap map;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(map.insert({Eigen::Vector3d(nan, 0, 0), Eigen::Vector3d(1e300, 0, 0)}), 0u);
  EXPECT_TRUE(map.knn(Eigen::Vector3d::Zero(), 5, 1.0).empty());
  EXPECT_TRUE(map.knn(Eigen::Vector3d(nan, 0, 0), 5, 1.0).empty());
  KnnBatch batch;
  map.knnBatch({Eigen::Vector3d::Zero(), Eigen::Vector3d(nan, 0, 0)}, 5, 1.0, &batch);
  EXPECT_EQ(batch.count, std::vector<int>({0, 0}));
  map.knnBatch({Eigen::Vector3d::Zero()}, 0, 1.0, &batch);
  EXPECT_EQ(batch.count, std::vector<int>({0}));
  std::vector<PointMoments> moments;
  map.radiusMomentsBatch({Eigen::Vector3d::Zero()}, 1.0, &moments);
  ASSERT_EQ(moments.size(), 1u);
  EXPECT_EQ(moments[0].count, 0u);
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
