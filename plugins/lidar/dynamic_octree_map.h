// Dynamic octree map (Super Odometry sec. IV-B-d, after Behley & Stachniss 2015, "Efficient
// Radius Neighbor Search in Three-dimensional Point Clouds").
//
// The map is a hash table of cubic voxels keyed by their integer XYZ index. Every voxel owns a
// small octree over its own points, so inserting a scan only touches the voxels the scan falls
// into (no global tree rebuild, the cost the paper measures against a KD-tree). Queries visit
// the voxels overlapping the query sphere, nearest first, and prune octree nodes by their box
// distance, children nearest first.
//
// Layout (why it is fast): a query's cost is cache misses and branches, not arithmetic.
// - The hash table is open addressing (linear probing) over packed 64-bit keys, pointing into one
//   contiguous array of voxels: a lookup is one multiply and usually one cache line.
// - An octree node is 8 bytes (first child of a block of 8 siblings, or the leaf's first point
//   block); node boxes are recomputed while descending instead of stored.
// - A leaf's points sit in fixed blocks of 16 (structure of arrays, float offsets from the voxel
//   centre: 12 bytes a point, exact to ~1e-7 m in a voxel of a few metres and independent of the
//   distance from the origin). A block's 16 squared distances are computed at once in float
//   (vectorised), and only candidates that pass a conservative float bound get the exact double
//   distance. Returned points are voxel_centre + offset in double, the same values points()
//   returns, so query results are bit-equal to a brute-force search over points().
//
// Memory is bounded three ways: a point closer than `min_point_spacing` to a stored point of the
// same voxel is not added, at most `max_points_per_voxel` are kept per voxel, and
// removeFarVoxels() drops whole voxels beyond a radius from the sensor.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace superodom {
namespace lidar {

struct DynamicOctreeMapParams {
  double voxel_size = 2.0;          // edge of one hash voxel [m]
  double min_point_spacing = 0.1;   // density bound: min distance between stored points [m]
  int max_points_per_voxel = 4000;  // hard cap per voxel
  // Octree shape (does not change what is stored, only the query cost). With a 2 m voxel the
  // defaults give leaves of at most 0.5 m edge and 64 points: on the 300-scan simulated run
  // (bench/bm_lidar_map.cpp) k-NN was ~20% faster than with 16 points / 0.2 m, because scanning
  // a few more points in blocks is cheaper than visiting more nodes.
  int leaf_capacity = 64;      // an octree leaf splits beyond this many points
  double min_leaf_size = 0.4;  // ... unless its half edge is below this [m]
};

struct Neighbor {
  Eigen::Vector3d point;  // map frame [m]
  double squared_distance;
};

// First and second moments of a point set about a reference point o (map frame [m]):
// sum = sum_i (p_i - o), outer = sum_i (p_i - o)(p_i - o)^T. Offsets from a nearby o keep the
// one-pass covariance outer/n - (sum/n)(sum/n)^T accurate (no cancellation of large coordinates).
struct PointMoments {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  size_t count = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();    // [m]
  Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();  // [m^2]

  // Adds p; only the upper triangle of `outer` (6 of 9 products): call mirror() once after the
  // last add. The result has the same bits as the full outer product (d_i d_j == d_j d_i).
  void add(const Eigen::Vector3d& p) {
    const Eigen::Vector3d d = p - origin;
    ++count;
    sum += d;
    outer(0, 0) += d.x() * d.x();
    outer(0, 1) += d.x() * d.y();
    outer(0, 2) += d.x() * d.z();
    outer(1, 1) += d.y() * d.y();
    outer(1, 2) += d.y() * d.z();
    outer(2, 2) += d.z() * d.z();
  }
  void mirror() {
    outer(1, 0) = outer(0, 1);
    outer(2, 0) = outer(0, 2);
    outer(2, 1) = outer(1, 2);
  }
};

// Results of DynamicOctreeMap::knnBatch: the neighbours of query i, nearest first, are
// neighbors[i * k, i * k + count[i]), exactly what knn(queries[i], k, max_radius) returns.
struct KnnBatch {
  int k = 0;
  std::vector<Neighbor> neighbors;  // k slots per query
  std::vector<int> count;           // per query
  const Neighbor* begin(size_t i) const { return neighbors.data() + i * static_cast<size_t>(k); }
  size_t size(size_t i) const { return static_cast<size_t>(count[i]); }
};

class DynamicOctreeMap {
 public:
  explicit DynamicOctreeMap(const DynamicOctreeMapParams& params = {});

  // Inserts points (map frame [m]); returns how many were stored (the others fell under the
  // density bound). Non-finite points and points farther than ~1e6 voxel edges from the origin
  // (beyond the packed key range) are skipped. Touches only the voxels the points fall in.
  size_t insert(const std::vector<Eigen::Vector3d>& points);

  // The k nearest stored points within max_radius of q, nearest first (fewer if not found).
  std::vector<Neighbor> knn(const Eigen::Vector3d& q, int k, double max_radius) const;
  // Same, into a caller-owned buffer (cleared first) so that a loop of queries allocates nothing.
  void knn(const Eigen::Vector3d& q, int k, double max_radius, std::vector<Neighbor>* out) const;
  // Every stored point within radius of q, nearest first.
  std::vector<Neighbor> radius(const Eigen::Vector3d& q, double radius) const;
  void radius(const Eigen::Vector3d& q, double radius, std::vector<Neighbor>* out) const;
  // The same points as radius(), in no particular order (deterministic for a given map): for
  // callers that only need the set (e.g. its PCA), it saves the sort.
  void radiusUnordered(const Eigen::Vector3d& q, double radius, std::vector<Neighbor>* out) const;
  // The moments about q of the same points as radius() (origin = q), accumulated while searching:
  // for callers that only need the set's mean and covariance (the ring-arc plane re-fit of the
  // ICP), it saves writing out and re-reading hundreds of neighbours.
  void radiusMoments(const Eigen::Vector3d& q, double radius, PointMoments* out) const;

  // Batches of the queries above with the same results, query by query, as the single calls
  // (out[i] / out->begin(i) belong to queries[i]). A batch is answered in a spatially coherent
  // order (spatialOrder), which lets it (a) reuse the hash lookups of the voxels around the
  // previous query and (b) start each k-NN with a bound guessed from the previous query's k-th
  // distance, searching again with max_radius only when the guess holds fewer than k points
  // (so the result is exact; see knnBatch in the .cpp). Used by the ICP association and the PCA
  // features (one batch per pass).
  void knnBatch(const std::vector<Eigen::Vector3d>& queries, int k, double max_radius,
                KnnBatch* out) const;
  void radiusMomentsBatch(const std::vector<Eigen::Vector3d>& queries, double radius,
                          std::vector<PointMoments>* out) const;
  // The permutation in which the batch calls answer `queries`: sorted by the Morton code of
  // their cell of a quarter voxel edge (neighbouring queries share voxels and leaves); ties and
  // non-finite queries keep their input order (non-finite ones last).
  void spatialOrder(const std::vector<Eigen::Vector3d>& queries,
                    std::vector<uint32_t>* order) const;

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

  // Points per leaf block (the unit of the vectorised distance computation).
  static constexpr int kBlockPoints = 16;

 private:
  struct Index {
    int32_t x, y, z;
  };
  // Inner node: first_child >= 0 indexes 8 consecutive siblings (octant o = x | y<<1 | z<<2).
  // Leaf: first_child < 0, block indexes the first of its chained Voxel::blocks (-1 while empty).
  struct Node {
    int32_t first_child = -1;
    int32_t block = -1;
  };
  // Up to kBlockPoints leaf points as offsets from the voxel centre [m], in groups of kLanes
  // (xyz[group][axis][lane]): a leaf of n points reads its count and ceil(n / 4) groups of
  // 48 bytes, contiguous, and every group is one 4-wide vector operation per axis. Unused slots
  // hold a far sentinel so that whole groups are scanned without a bounds test.
  static constexpr int kLanes = 4;
  struct Block {
    int32_t count = 0;
    int32_t next = -1;  // next block of the same leaf, or of the free list
    float xyz[kBlockPoints / kLanes][3][kLanes];
    float coord(int i, int axis) const { return xyz[i / kLanes][axis][i % kLanes]; }
    Eigen::Vector3f point(int i) const { return {coord(i, 0), coord(i, 1), coord(i, 2)}; }
  };
  struct Voxel {
    Eigen::Vector3d center;  // map frame [m]
    uint64_t key = 0;
    uint32_t num_points = 0;
    int32_t free_blocks = -1;  // head of the list of blocks released by leaf splits
    std::vector<Node> nodes;   // nodes[0]: the root (the voxel cube)
    std::vector<Block> blocks;
  };
  // Open-addressing slot: voxel < 0 marks an empty slot.
  struct Slot {
    uint64_t key;
    int32_t voxel;
  };

  bool indexOf(const Eigen::Vector3d& p, Index* idx) const;
  static uint64_t pack(const Index& i);
  Eigen::Vector3d voxelCenter(const Index& i) const;
  size_t slotOf(uint64_t key) const;
  int32_t findVoxel(uint64_t key) const;
  int32_t findOrAddVoxel(const Index& idx);
  void eraseVoxel(int32_t voxel);
  void rehash(size_t capacity);

  bool insertIntoVoxel(Voxel& v, const Eigen::Vector3d& p);
  // Requests every cache line of a block (it is about to be scanned).
  static void prefetchBlock(const Block& bl);
  // The float squared distances d2[0, 16) of a block's slots to the query offset (qx, qy, qz)
  // from the voxel centre, and the mask of the stored slots with d2 <= threshold.
  static uint32_t blockCandidates(const Block& bl, float qx, float qy, float qz, float threshold,
                                  float* d2);
  // True when a stored point of `leaf` lies within sqrt(bound2) of q (the exact test of the
  // searches, over that leaf's blocks only).
  bool leafHasPointWithin(const Voxel& v, int32_t leaf, const Eigen::Vector3d& q,
                          double bound2) const;
  int32_t newBlock(Voxel& v);
  void appendToLeaf(Voxel& v, int32_t node, float x, float y, float z);
  void splitLeaf(Voxel& v, int32_t node, const Eigen::Vector3f& center);
  // The one scan of a leaf's block chain (first block `block`) behind the float pre-filter:
  // visit(point, float d2) for every candidate, in block and slot order, the point reconstructed
  // as points() does; `threshold` is read at each block's start (a k-NN shrinks it). Stops and
  // returns true when visit does.
  template <class Visit>
  static bool scanLeaf(const Voxel& v, int32_t block, float qx, float qy, float qz,
                       const float& threshold, Visit&& visit);
  // searchVoxel's leaf scan for the radius moments (their bound never changes), summing into *out
  // in registers; whole: the leaf lies inside the ball, every point is taken without a test.
  static void scanLeafMoments(const Voxel& v, int32_t block, const Eigen::Vector3d& q, float qx,
                              float qy, float qz, float threshold, bool whole, PointMoments* out,
                              double bound2);
  template <class Collector>
  void searchVoxel(const Voxel& v, const Eigen::Vector3d& q, Collector& c) const;
  // The voxel lookups of one query; LookupCache (dynamic_octree_map.cpp) remembers those of the
  // 3x3x3 block around the previous query of a batch.
  struct DirectLookup;
  struct LookupCache;
  template <class Collector, class Lookup>
  void searchSphere(const Eigen::Vector3d& q, double r, Collector& c, Lookup& lookup) const;
  template <class Collector>
  void searchSphere(const Eigen::Vector3d& q, double r, Collector& c) const;

  DynamicOctreeMapParams params_;
  std::vector<Voxel> voxels_;
  std::vector<Slot> slots_;  // power-of-two size, load factor <= 1/2
  int hash_shift_ = 64;      // 64 - log2(slots_.size())
  size_t num_points_ = 0;
};

}  // namespace lidar
}  // namespace superodom
