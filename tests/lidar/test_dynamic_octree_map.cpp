// DynamicOctreeMap: k-NN and radius queries equal brute force on random data (fixed seed), the
// density and distance bounds hold, and bad parameters throw.
#include "dynamic_octree_map.h"

#include <gtest/gtest.h>

#include <algorithm>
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

TEST(DynamicOctreeMap, KnnAndRadiusEqualBruteForce) {
  std::mt19937 rng(42);
  DynamicOctreeMapParams params;
  params.voxel_size = 1.5;
  params.min_point_spacing = 0.0;  // keep every point so brute force sees the same set
  params.max_points_per_voxel = 1 << 20;
  params.leaf_capacity = 8;
  params.min_leaf_size = 0.05;
  DynamicOctreeMap map(params);
  const auto pts = randomPoints(20000, 10.0, rng);
  // Insert in several batches (a map grows scan by scan).
  for (size_t b = 0; b < 4; ++b)
    map.insert(std::vector<Eigen::Vector3d>(pts.begin() + b * 5000, pts.begin() + (b + 1) * 5000));
  ASSERT_EQ(map.numPoints(), pts.size());

  std::uniform_real_distribution<double> u(-11.0, 11.0);
  for (int t = 0; t < 300; ++t) {
    const Eigen::Vector3d q(u(rng), u(rng), 0.3 * u(rng));
    for (double r : {0.3, 1.0, 2.5}) {
      const auto ref = bruteForceSquared(pts, q, r);
      const auto rad = map.radius(q, r);
      ASSERT_EQ(rad.size(), ref.size()) << "query " << q.transpose() << " r=" << r;
      for (size_t i = 0; i < ref.size(); ++i) EXPECT_DOUBLE_EQ(rad[i].squared_distance, ref[i]);
      for (int k : {1, 5, 20}) {
        const auto nn = map.knn(q, k, r);
        ASSERT_EQ(nn.size(), std::min<size_t>(k, ref.size()));
        for (size_t i = 0; i < nn.size(); ++i) {
          EXPECT_DOUBLE_EQ(nn[i].squared_distance, ref[i]);
          EXPECT_DOUBLE_EQ((nn[i].point - q).squaredNorm(), nn[i].squared_distance);
        }
      }
    }
  }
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

TEST(DynamicOctreeMap, RejectsBadInputAndParams) {
  DynamicOctreeMapParams bad;
  bad.voxel_size = 0.0;
  EXPECT_THROW(DynamicOctreeMap{bad}, std::invalid_argument);
  DynamicOctreeMap map;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(map.insert({Eigen::Vector3d(nan, 0, 0), Eigen::Vector3d(1e300, 0, 0)}), 0u);
  EXPECT_TRUE(map.knn(Eigen::Vector3d::Zero(), 5, 1.0).empty());
  EXPECT_TRUE(map.knn(Eigen::Vector3d(nan, 0, 0), 5, 1.0).empty());
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
