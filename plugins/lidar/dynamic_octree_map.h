// Dynamic octree map (Super Odometry sec. IV-B-d, after Behley & Stachniss 2015, "Efficient
// Radius Neighbor Search in Three-dimensional Point Clouds").
//
// The map is a hash table of cubic voxels keyed by their integer XYZ index. Every voxel owns a
// small octree over its own points, so inserting a scan only touches the voxels the scan falls
// into (no global tree rebuild, the cost the paper measures against a KD-tree). Queries visit
// the voxels overlapping the query sphere, nearest first, and prune octree nodes by their box
// distance, children nearest first.
//
// Layout (why it is fast): a query's cost is cache misses, not arithmetic. An octree node is 8
// bytes (first child of a block of 8 siblings, or the leaf's bucket); node boxes are recomputed
// while descending instead of stored. A leaf's points sit contiguously in one bucket as float
// offsets from the voxel centre (12 bytes, exact to ~1e-7 m in a voxel of a few metres, and
// independent of how far the voxel is from the origin); returned points are
// voxel_centre + offset in double, the same values points() returns, so query results are
// bit-equal to a brute-force search over points().
//
// Memory is bounded three ways: a point closer than `min_point_spacing` to a stored point of the
// same voxel is not added, at most `max_points_per_voxel` are kept per voxel, and
// removeFarVoxels() drops whole voxels beyond a radius from the sensor.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <unordered_map>
#include <vector>

namespace superodom {
namespace lidar {

struct DynamicOctreeMapParams {
  double voxel_size = 2.0;          // edge of one hash voxel [m]
  double min_point_spacing = 0.1;   // density bound: min distance between stored points [m]
  int max_points_per_voxel = 4000;  // hard cap per voxel
  int leaf_capacity = 16;           // an octree leaf splits beyond this many points
  double min_leaf_size = 0.2;       // ... unless its half edge is below this [m]
};

struct Neighbor {
  Eigen::Vector3d point;  // map frame [m]
  double squared_distance;
};

class DynamicOctreeMap {
 public:
  explicit DynamicOctreeMap(const DynamicOctreeMapParams& params = {});

  // Inserts points (map frame [m]); returns how many were stored (the others fell under the
  // density bound). Non-finite points are skipped. Touches only the voxels the points fall in.
  size_t insert(const std::vector<Eigen::Vector3d>& points);

  // The k nearest stored points within max_radius of q, nearest first (fewer if not found).
  std::vector<Neighbor> knn(const Eigen::Vector3d& q, int k, double max_radius) const;
  // Same, into a caller-owned buffer (cleared first) so that a loop of queries allocates nothing.
  void knn(const Eigen::Vector3d& q, int k, double max_radius, std::vector<Neighbor>* out) const;
  // Every stored point within radius of q, nearest first.
  std::vector<Neighbor> radius(const Eigen::Vector3d& q, double radius) const;
  void radius(const Eigen::Vector3d& q, double radius, std::vector<Neighbor>* out) const;

  // Drops every voxel whose centre is farther than max_distance from center [m]; returns the
  // number of voxels removed.
  size_t removeFarVoxels(const Eigen::Vector3d& center, double max_distance);

  size_t numPoints() const { return num_points_; }
  size_t numVoxels() const { return voxels_.size(); }
  // Octree nodes over all voxels (memory accounting: 8 bytes each).
  size_t numNodes() const;
  // Heap bytes held by the map's own containers (capacities, not sizes; excludes allocator
  // overhead), for memory-boundedness checks.
  size_t memoryBytes() const;
  bool empty() const { return num_points_ == 0; }
  std::vector<Eigen::Vector3d> points() const;
  void clear();
  const DynamicOctreeMapParams& params() const { return params_; }

 private:
  struct Key {
    int32_t x, y, z;
    bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
  };
  struct KeyHash {
    size_t operator()(const Key& k) const {
      // Large primes of Teschner et al. 2003 ("Optimized Spatial Hashing").
      return (static_cast<size_t>(static_cast<uint32_t>(k.x)) * 73856093u) ^
             (static_cast<size_t>(static_cast<uint32_t>(k.y)) * 19349669u) ^
             (static_cast<size_t>(static_cast<uint32_t>(k.z)) * 83492791u);
    }
  };
  // Inner node: first_child >= 0 indexes 8 consecutive siblings (octant o = x | y<<1 | z<<2).
  // Leaf: first_child < 0, bucket indexes Voxel::buckets (or -1 while empty).
  struct Node {
    int32_t first_child = -1;
    int32_t bucket = -1;
  };
  struct Voxel {
    Eigen::Vector3d center;
    std::vector<Node> nodes;                            // nodes[0]: the root (the voxel cube)
    std::vector<std::vector<Eigen::Vector3f>> buckets;  // leaf points, offsets from center [m]
    uint32_t num_points = 0;
  };

  Key keyOf(const Eigen::Vector3d& p) const;
  Eigen::Vector3d voxelCenter(const Key& k) const;
  bool insertIntoVoxel(Voxel& v, const Eigen::Vector3d& p);
  void splitLeaf(Voxel& v, int32_t node, const Eigen::Vector3f& center);
  template <class Visitor>
  void searchVoxel(const Voxel& v, const Eigen::Vector3d& q, Visitor& visit) const;
  template <class Visitor>
  void searchSphere(const Eigen::Vector3d& q, double r, Visitor& visit) const;

  DynamicOctreeMapParams params_;
  std::unordered_map<Key, Voxel, KeyHash> voxels_;
  size_t num_points_ = 0;
};

}  // namespace lidar
}  // namespace superodom
