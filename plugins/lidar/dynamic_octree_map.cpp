#include "dynamic_octree_map.h"
#include "knn_selection.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace superodom {
namespace lidar {

namespace {

// Packed keys hold 21 bits per axis: |index| <= kIndexLimit keeps index +- 1 (a query's
// neighbouring voxels) inside the range.
constexpr int32_t kIndexLimit = (1 << 20) - 2;
constexpr int32_t kIndexBias = 1 << 20;
// Coordinate of an unused block slot [m]: its squared float distance (~3e30) never passes a bound.
constexpr float kFarSentinel = 1e15f;
// Fibonacci hashing multiplier (2^64 / golden ratio).
constexpr uint64_t kHashMultiplier = 0x9E3779B97F4A7C15ull;

inline double square(double x) { return x * x; }

// Boxes are grown by this many voxel edges wherever a test must be conservative: a stored float
// offset may sit ~1e-7 voxel edges outside its node's box.
constexpr double kBoxMargin = 1e-5;

// A query as the in-voxel float tests see it: the offset from the voxel centre (double, and
// rounded to float), and eps, a bound on the float error of a distance [m] (query rounding
// ~6e-8 |q - centre|, offsets exact, the subtraction and squares a few ulps), so that the float
// tests never reject a point or box the exact double test would keep.
struct VoxelQuery {
  Eigen::Vector3d qr;
  float qx, qy, qz;
  double eps;
  VoxelQuery(const Eigen::Vector3d& q, const Eigen::Vector3d& center, double voxel_size)
      : qr(q - center),
        qx(static_cast<float>(qr.x())),
        qy(static_cast<float>(qr.y())),
        qz(static_cast<float>(qr.z())),
        eps(1e-6 * (qr.cwiseAbs().maxCoeff() + voxel_size)) {}
};

// Float threshold that is conservative for the exact double bound b on squared distances: a
// stored point with exact distance <= sqrt(b) has its float distance (offsets from the voxel
// centre, query rounded to float) within eps of it [m], so it passes "float d2 <= threshold".
// (sqrt(b) + eps)^2 <= b + 2 eps r + eps^2 for any r >= sqrt(b): no square root per update.
inline float floatThreshold(double b, double eps, double r) {
  if (b < 0.0) return -1.0f;
  return static_cast<float>((b + eps * (2.0 * r + eps)) * (1.0 + 1e-6));
}

inline int octantOf(const Eigen::Vector3f& p, const Eigen::Vector3f& center) {
  return (p.x() >= center.x() ? 1 : 0) | (p.y() >= center.y() ? 2 : 0) |
         (p.z() >= center.z() ? 4 : 0);
}

// Centre of octant o of the cube (center, half); the child's half edge is half / 2.
inline Eigen::Vector3f octantCenter(const Eigen::Vector3f& center, float half, int octant) {
  const float q = 0.5f * half;
  return center +
         Eigen::Vector3f((octant & 1) ? q : -q, (octant & 2) ? q : -q, (octant & 4) ? q : -q);
}

// Squared distance from q to the axis-aligned cube (center, half) [m^2]; 0 inside.
inline double boxSquaredDistance(const Eigen::Vector3d& q, const Eigen::Vector3d& center,
                                 double half) {
  double d2 = 0.0;
  for (int a = 0; a < 3; ++a) {
    const double d = std::abs(q[a] - center[a]) - half;
    if (d > 0.0) d2 += d * d;
  }
  return d2;
}

// The collectors share one interface: `bound2` is the current squared search radius [m^2]
// (a search prunes everything farther; it may only shrink), accept() sees every stored point
// within the (float-conservative) bound with its exact squared distance.

// The k best candidates, sorted by distance in a small vector (k is small: 1..20). Once k are
// held, bound2 is the k-th distance, which prunes every box farther than that.
struct KnnCollector {
  size_t k;
  double bound2;
  std::vector<Neighbor>* best;
  void accept(const Eigen::Vector3d& p, double d2) {
    if (d2 > bound2) return;
    std::vector<Neighbor>& b = *best;
    if (b.size() == k) b.pop_back();
    size_t i = b.size();
    b.push_back(Neighbor{p, d2});
    // Insertion sort step; ties keep insertion order (deterministic).
    while (i > 0 && b[i - 1].squared_distance > d2) {
      b[i] = b[i - 1];
      --i;
    }
    b[i] = Neighbor{p, d2};
    if (b.size() == k) bound2 = b.back().squared_distance;
  }
};

using detail::SmallKnnCollector;

// Runs f with the selection for k <= SmallKnnCollector::kMaxK, the branch-free one where it
// serves (k <= 8 with SSE2): the single and the batch k-NN make the same choice.
template <class F>
void withSmallKnnSelection(int k, double bound2, F&& f) {
#if defined(__SSE2__)
  if (k <= detail::Knn8Collector::kCap) {
    detail::Knn8Collector c(k, bound2);
    f(c);
    return;
  }
#endif
  SmallKnnCollector c(k, bound2);
  f(c);
}

struct RadiusCollector {
  double bound2;
  std::vector<Neighbor>* found;
  void accept(const Eigen::Vector3d& p, double d2) {
    if (d2 <= bound2) found->push_back(Neighbor{p, d2});
  }
};

// Accumulates the moments about the query point of every point within the bound.
// Its bound never changes: searchVoxel scans its leaves with the sums in registers and takes a
// leaf inside the ball whole (scanLeafMoments).
struct MomentCollector {
  double bound2;
  PointMoments* m;
  void accept(const Eigen::Vector3d& p, double d2) {
    if (d2 <= bound2) m->add(p);
  }
};

// Stops at the first point within the bound (density check): the bound drops below zero.
struct AnyCollector {
  double bound2;
  bool found = false;
  void accept(const Eigen::Vector3d&, double d2) {
    if (d2 <= bound2) {
      found = true;
      bound2 = -1.0;
    }
  }
};

}  // namespace

DynamicOctreeMap::DynamicOctreeMap(const DynamicOctreeMapParams& params) : params_(params) {
  if (!(params.voxel_size > 0.0) || !(params.min_point_spacing >= 0.0) ||
      params.max_points_per_voxel < 1 || params.leaf_capacity < 1 ||
      !(params.min_leaf_size > 0.0) ||
      params.voxel_size / params.min_leaf_size > 1e6)  // bounds the octree depth (search stack)
    throw std::invalid_argument(
        "DynamicOctreeMap: voxel_size and min_leaf_size must be > 0, min_point_spacing >= 0, "
        "max_points_per_voxel and leaf_capacity >= 1, voxel_size/min_leaf_size <= 1e6 (got "
        "voxel_size=" +
        std::to_string(params.voxel_size) +
        ", min_leaf_size=" + std::to_string(params.min_leaf_size) + ")");
  rehash(16);
}

// ---------------------------------------------------------------------------------------------
// Hash table of voxels.

bool DynamicOctreeMap::indexOf(const Eigen::Vector3d& p, Index* idx) const {
  if (!p.allFinite()) return false;
  const Eigen::Vector3d s = (p / params_.voxel_size).array().floor();
  if (s.cwiseAbs().maxCoeff() > kIndexLimit) return false;
  *idx =
      Index{static_cast<int32_t>(s.x()), static_cast<int32_t>(s.y()), static_cast<int32_t>(s.z())};
  return true;
}

uint64_t DynamicOctreeMap::pack(const Index& i) {
  return (static_cast<uint64_t>(i.x + kIndexBias) << 42) |
         (static_cast<uint64_t>(i.y + kIndexBias) << 21) | static_cast<uint64_t>(i.z + kIndexBias);
}

Eigen::Vector3d DynamicOctreeMap::voxelCenter(const Index& i) const {
  return (Eigen::Vector3d(i.x, i.y, i.z) + Eigen::Vector3d::Constant(0.5)) * params_.voxel_size;
}

size_t DynamicOctreeMap::slotOf(uint64_t key) const {
  return static_cast<size_t>((key * kHashMultiplier) >> hash_shift_);
}

int32_t DynamicOctreeMap::findVoxel(uint64_t key) const {
  const size_t mask = slots_.size() - 1;
  for (size_t i = slotOf(key);; i = (i + 1) & mask) {
    const Slot& s = slots_[i];
    if (s.voxel < 0) return -1;
    if (s.key == key) return s.voxel;
  }
}

void DynamicOctreeMap::rehash(size_t capacity) {
  int bits = 0;
  while ((size_t{1} << bits) < capacity) ++bits;
  slots_.assign(size_t{1} << bits, Slot{0, -1});
  hash_shift_ = 64 - bits;
  const size_t mask = slots_.size() - 1;
  for (size_t v = 0; v < voxels_.size(); ++v) {
    size_t i = slotOf(voxels_[v].key);
    while (slots_[i].voxel >= 0) i = (i + 1) & mask;
    slots_[i] = Slot{voxels_[v].key, static_cast<int32_t>(v)};
  }
}

int32_t DynamicOctreeMap::findOrAddVoxel(const Index& idx) {
  const uint64_t key = pack(idx);
  const int32_t found = findVoxel(key);
  if (found >= 0) return found;
  if (2 * (voxels_.size() + 1) > slots_.size()) rehash(2 * slots_.size());
  const size_t mask = slots_.size() - 1;
  size_t i = slotOf(key);
  while (slots_[i].voxel >= 0) i = (i + 1) & mask;
  const int32_t v = static_cast<int32_t>(voxels_.size());
  slots_[i] = Slot{key, v};
  voxels_.emplace_back();
  Voxel& voxel = voxels_.back();
  voxel.center = voxelCenter(idx);
  voxel.key = key;
  voxel.nodes.emplace_back();  // the root leaf, empty
  return v;
}

void DynamicOctreeMap::eraseVoxel(int32_t voxel) {
  const size_t mask = slots_.size() - 1;
  size_t i = slotOf(voxels_[voxel].key);
  while (slots_[i].voxel != voxel) i = (i + 1) & mask;
  // Backward-shift deletion (linear probing without tombstones): an entry after the hole moves
  // into it unless its home slot lies cyclically in (hole, entry].
  for (size_t j = (i + 1) & mask; slots_[j].voxel >= 0; j = (j + 1) & mask) {
    const size_t home = slotOf(slots_[j].key);
    const bool stays = i <= j ? (i < home && home <= j) : (i < home || home <= j);
    if (!stays) {
      slots_[i] = slots_[j];
      i = j;
    }
  }
  slots_[i].voxel = -1;
  // Keep the voxel array dense: the last voxel moves into the freed index.
  const int32_t last = static_cast<int32_t>(voxels_.size()) - 1;
  if (voxel != last) {
    voxels_[voxel] = std::move(voxels_[last]);
    size_t s = slotOf(voxels_[voxel].key);
    while (slots_[s].voxel != last) s = (s + 1) & mask;
    slots_[s].voxel = voxel;
  }
  voxels_.pop_back();
}

// ---------------------------------------------------------------------------------------------
// Insertion.

size_t DynamicOctreeMap::insert(const std::vector<Eigen::Vector3d>& points) {
  // Pass 1: the voxel of every point, in input order (so voxels are created in the same order
  // as point-by-point insertion). Consecutive scan points often share a voxel: the last one is
  // remembered (by index: adding a voxel may move the voxel array).
  thread_local std::vector<int32_t> voxel_of, order, start;
  voxel_of.assign(points.size(), -1);
  uint64_t last_key = 0;
  int32_t last = -1;
  for (size_t i = 0; i < points.size(); ++i) {
    Index idx;
    if (!indexOf(points[i], &idx)) continue;
    const uint64_t key = pack(idx);
    if (last < 0 || key != last_key) {
      last = findOrAddVoxel(idx);
      last_key = key;
    }
    voxel_of[i] = last;
  }
  // Pass 2: the points grouped by voxel (a stable counting sort, so each voxel receives its
  // points in input order and the map is the same as with point-by-point insertion). A sweep
  // arrives in firing order, which jumps between voxels at every point; grouped, a voxel's
  // nodes and leaf blocks are fetched from memory once instead of once per point (the density
  // test made the insertion bound by those cache misses).
  start.assign(voxels_.size() + 1, 0);
  for (const int32_t v : voxel_of)
    if (v >= 0) ++start[v + 1];
  for (size_t v = 0; v < voxels_.size(); ++v) start[v + 1] += start[v];
  order.resize(static_cast<size_t>(start[voxels_.size()]));
  for (size_t i = 0; i < points.size(); ++i)
    if (voxel_of[i] >= 0) order[start[voxel_of[i]]++] = static_cast<int32_t>(i);
  size_t stored = 0;
  for (const int32_t i : order)
    if (insertIntoVoxel(voxels_[voxel_of[i]], points[i])) ++stored;
  num_points_ += stored;
  return stored;
}

int32_t DynamicOctreeMap::newBlock(Voxel& v) {
  int32_t b = v.free_blocks;
  if (b >= 0) {
    v.free_blocks = v.blocks[b].next;
  } else {
    b = static_cast<int32_t>(v.blocks.size());
    v.blocks.emplace_back();
  }
  Block& bl = v.blocks[b];
  std::fill(&bl.xyz[0][0][0], &bl.xyz[0][0][0] + 3 * kBlockPoints, kFarSentinel);
  bl.count = 0;
  bl.next = -1;
  return b;
}

void DynamicOctreeMap::appendToLeaf(Voxel& v, int32_t node, float x, float y, float z) {
  int32_t b = v.nodes[node].block;
  if (b < 0 || v.blocks[b].count == kBlockPoints) {
    // The head block of a leaf is the one with room; full blocks follow it.
    const int32_t fresh = newBlock(v);
    v.blocks[fresh].next = b;
    v.nodes[node].block = fresh;
    b = fresh;
  }
  Block& bl = v.blocks[b];
  float(&group)[3][kLanes] = bl.xyz[bl.count / kLanes];
  const int lane = bl.count % kLanes;
  group[0][lane] = x;
  group[1][lane] = y;
  group[2][lane] = z;
  ++bl.count;
}

[[gnu::always_inline]] inline void DynamicOctreeMap::prefetchBlock(const Block& bl) {
  const char* head = reinterpret_cast<const char*>(&bl);
  for (size_t line = 0; line < sizeof(Block); line += 64) __builtin_prefetch(head + line);
}

// Inlined into every search loop (an out-of-line call per block cost the k-NN a few per cent).
[[gnu::always_inline]] inline uint32_t DynamicOctreeMap::blockCandidates(const Block& bl, float qx,
                                                                         float qy, float qz,
                                                                         float threshold,
                                                                         float* d2) {
  // Whole groups of kLanes slots at once (unused slots hold the far sentinel). d2 is
  // ((dx dx + dy dy) + dz dz) in float, the same operations in the same order on both paths.
  const int groups = (bl.count + kLanes - 1) / kLanes;
  uint32_t mask = 0;
#if defined(__SSE2__)
  // One 4-wide compare and movemask per group: the scalar mask loop below was ~20 % of the
  // map's instructions (callgrind, 300-scan map benchmark).
  static_assert(kLanes == 4, "one SSE register per group");
  const __m128 vx = _mm_set1_ps(qx), vy = _mm_set1_ps(qy), vz = _mm_set1_ps(qz);
  const __m128 vt = _mm_set1_ps(threshold);
  for (int g = 0; g < groups; ++g) {
    const __m128 dx = _mm_sub_ps(_mm_loadu_ps(bl.xyz[g][0]), vx);
    const __m128 dy = _mm_sub_ps(_mm_loadu_ps(bl.xyz[g][1]), vy);
    const __m128 dz = _mm_sub_ps(_mm_loadu_ps(bl.xyz[g][2]), vz);
    const __m128 d =
        _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
    _mm_storeu_ps(d2 + g * kLanes, d);
    mask |= static_cast<uint32_t>(_mm_movemask_ps(_mm_cmple_ps(d, vt))) << (g * kLanes);
  }
#else
  for (int g = 0; g < groups; ++g)
    for (int l = 0; l < kLanes; ++l) {
      const float dx = bl.xyz[g][0][l] - qx, dy = bl.xyz[g][1][l] - qy, dz = bl.xyz[g][2][l] - qz;
      d2[g * kLanes + l] = dx * dx + dy * dy + dz * dz;
    }
  for (int i = 0; i < groups * kLanes; ++i) mask |= static_cast<uint32_t>(d2[i] <= threshold) << i;
#endif
  return mask & ((1u << bl.count) - 1u);
}

template <class Visit>
[[gnu::always_inline]] inline bool DynamicOctreeMap::scanLeaf(const Voxel& v, int32_t block,
                                                              float qx, float qy, float qz,
                                                              const float& threshold,
                                                              Visit&& visit) {
  for (int32_t b = block; b >= 0;) {
    const Block& bl = v.blocks[b];
    // The chain's next block is known once this one's header is in: request it now, so its miss
    // overlaps this block's scan instead of following it.
    if (bl.next >= 0) prefetchBlock(v.blocks[bl.next]);
    float d2[kBlockPoints];
    // The candidates as a bit mask (no branch per point), visited in slot order; each point
    // reconstructed exactly as points() does, so distances match a brute-force search.
    for (uint32_t mask = blockCandidates(bl, qx, qy, qz, threshold, d2); mask != 0;) {
      const int i = __builtin_ctz(mask);
      mask &= mask - 1;
      if (visit(Eigen::Vector3d(v.center + bl.point(i).cast<double>()), d2[i])) return true;
    }
    b = bl.next;
  }
  return false;
}

bool DynamicOctreeMap::leafHasPointWithin(const Voxel& v, int32_t leaf, const Eigen::Vector3d& q,
                                          double bound2) const {
  // The exact test of searchVoxel (double distance of the reconstructed point), behind the same
  // conservative float pre-filter, over the leaf's blocks only.
  const VoxelQuery vq(q, v.center, params_.voxel_size);
  const float threshold = floatThreshold(bound2, vq.eps, std::sqrt(bound2));
  return scanLeaf(v, v.nodes[leaf].block, vq.qx, vq.qy, vq.qz, threshold,
                  [&](const Eigen::Vector3d& p, float) { return (p - q).squaredNorm() <= bound2; });
}

bool DynamicOctreeMap::insertIntoVoxel(Voxel& v, const Eigen::Vector3d& p) {
  if (static_cast<int>(v.num_points) >= params_.max_points_per_voxel) return false;
  const Eigen::Vector3f off = (p - v.center).cast<float>();
  // Descend to the leaf holding `off`; node boxes are implied by the path from the root.
  Eigen::Vector3f c = Eigen::Vector3f::Zero();
  float half = static_cast<float>(0.5 * params_.voxel_size);
  int32_t n = 0;
  while (v.nodes[n].first_child >= 0) {
    const int o = octantOf(off, c);
    c = octantCenter(c, half, o);
    half *= 0.5f;
    n = v.nodes[n].first_child + o;
  }
  // Density bound: no stored point of the voxel within min_point_spacing. Leaf membership is
  // decided by the same float comparisons that led here, so a stored point of another leaf lies
  // beyond one of this leaf's inner faces (a face on the voxel's boundary has no leaf behind it:
  // the bound is per voxel). When the spacing ball clears every inner face by a margin
  // (kBoxMargin voxel edges, as in searchVoxel, which covers the float offset's rounding), this
  // leaf's blocks are all that can hold such a point and are scanned alone; else the voxel search
  // runs as before. The same answer either way, so the same map.
  const double spacing = params_.min_point_spacing;
  const double spacing2 = spacing * spacing;
  if (spacing2 > 0.0) {
    const double margin = kBoxMargin * params_.voxel_size;
    const double reach = spacing + margin;
    const double voxel_half = 0.5 * params_.voxel_size - margin;
    bool ball_in_leaf = true;
    for (int a = 0; a < 3 && ball_in_leaf; ++a) {
      const double lo = double(c[a]) - half, hi = double(c[a]) + half;  // the leaf's faces
      ball_in_leaf =
          (lo <= -voxel_half || off[a] - reach > lo) && (hi >= voxel_half || off[a] + reach < hi);
    }
    if (ball_in_leaf) {
      if (v.nodes[n].block >= 0 && leafHasPointWithin(v, n, p, spacing2)) return false;
    } else {
      AnyCollector any{spacing2};
      searchVoxel(v, p, any);
      if (any.found) return false;
    }
  }
  appendToLeaf(v, n, off.x(), off.y(), off.z());
  ++v.num_points;
  if (half >= params_.min_leaf_size) {
    int leaf_points = 0;
    for (int32_t b = v.nodes[n].block; b >= 0; b = v.blocks[b].next)
      leaf_points += v.blocks[b].count;
    if (leaf_points > params_.leaf_capacity) splitLeaf(v, n, c);
  }
  return true;
}

void DynamicOctreeMap::splitLeaf(Voxel& v, int32_t node, const Eigen::Vector3f& center) {
  // Take the leaf's points out and release its blocks (the children reuse them).
  std::array<Eigen::Vector3f, 128> local;
  std::vector<Eigen::Vector3f> spill;  // only for leaf_capacity > 127
  int m = 0;
  for (int32_t b = v.nodes[node].block; b >= 0;) {
    Block& bl = v.blocks[b];
    for (int i = 0; i < bl.count; ++i) {
      const Eigen::Vector3f p = bl.point(i);
      if (m < static_cast<int>(local.size()))
        local[m++] = p;
      else
        spill.push_back(p);
    }
    const int32_t next = bl.next;
    bl.count = 0;
    bl.next = v.free_blocks;
    v.free_blocks = b;
    b = next;
  }
  const int32_t first = static_cast<int32_t>(v.nodes.size());
  v.nodes.resize(v.nodes.size() + 8);  // may reallocate: indices only, never references
  v.nodes[node].first_child = first;
  v.nodes[node].block = -1;
  auto place = [&](const Eigen::Vector3f& p) {
    appendToLeaf(v, first + octantOf(p, center), p.x(), p.y(), p.z());
  };
  for (int i = 0; i < m; ++i) place(local[i]);
  for (const auto& p : spill) place(p);
}

// ---------------------------------------------------------------------------------------------
// Search.

void DynamicOctreeMap::scanLeafMoments(const Voxel& v, int32_t block, const Eigen::Vector3d& q,
                                       float qx, float qy, float qz, float threshold, bool whole,
                                       PointMoments* out, double bound2) {
  // The same tests, additions and order as the generic leaf scan with MomentCollector::accept,
  // but the running sums live in locals for the leaf: through the collector's pointer every
  // point's additions were a load-add-store chain on memory.
  PointMoments m = *out;
  if (whole) {
    for (int32_t b = block; b >= 0;) {
      const Block& bl = v.blocks[b];
      if (bl.next >= 0) prefetchBlock(v.blocks[bl.next]);
      for (int i = 0; i < bl.count; ++i) m.add(v.center + bl.point(i).cast<double>());
      b = bl.next;
    }
  } else {
    scanLeaf(v, block, qx, qy, qz, threshold, [&](const Eigen::Vector3d& p, float) {
      if ((p - q).squaredNorm() <= bound2) m.add(p);
      return false;
    });
  }
  *out = m;
}

template <class Collector>
void DynamicOctreeMap::searchVoxel(const Voxel& v, const Eigen::Vector3d& q, Collector& c) const {
  // Everything inside the voxel runs in float, relative to the voxel centre (VoxelQuery);
  // accepted candidates get the exact double distance.
  const VoxelQuery vq(q, v.center, params_.voxel_size);
  const float qx = vq.qx, qy = vq.qy, qz = vq.qz;
  const double eps = vq.eps;
  double bound_seen = c.bound2;
  const double r = bound_seen > 0.0 ? std::sqrt(bound_seen) : 0.0;  // the bound only shrinks
  float threshold = floatThreshold(bound_seen, eps, r);
  auto refresh = [&] {
    if (c.bound2 != bound_seen) {
      bound_seen = c.bound2;
      threshold = floatThreshold(bound_seen, eps, r);
    }
  };
  const float margin = static_cast<float>(kBoxMargin * params_.voxel_size);
  auto boxDistance = [&](float cx, float cy, float cz, float half) {
    const float h = half + margin;
    const float dx = std::max(std::abs(qx - cx) - h, 0.0f);
    const float dy = std::max(std::abs(qy - cy) - h, 0.0f);
    const float dz = std::max(std::abs(qz - cz) - h, 0.0f);
    return dx * dx + dy * dy + dz * dz;
  };
  // Squared distance [m^2] within which a leaf's farthest corner puts the whole leaf inside the
  // ball of a fixed-bound collector: (r - eps)^2 with a relative slack for its own rounding (the
  // exact test's double rounding is ~1e-16 of the coordinates, far below eps); -1: never.
  const double whole_leaf2 = r > eps ? square(r - eps) * (1.0 - 1e-9) : -1.0;
  // Depth-first, children nearest first, each pruned by its box distance against the current
  // bound (which a k-NN search shrinks as it goes). Depth <= log2(voxel/min_leaf) + 1 <= 21,
  // and every level leaves at most 7 siblings on the stack.
  struct Entry {
    int32_t node;
    float cx, cy, cz, half, d2;
  };
  std::array<Entry, 8 * 24> stack;
  int top = 0;
  const float root_half = static_cast<float>(0.5 * params_.voxel_size);
  const float root_d2 = boxDistance(0.0f, 0.0f, 0.0f, root_half);
  if (root_d2 > threshold) return;
  stack[top++] = Entry{0, 0.0f, 0.0f, 0.0f, root_half, root_d2};
  while (top > 0) {
    const Entry e = stack[--top];
    if (e.d2 > threshold) continue;  // the bound shrank since it was pushed
    const Node& n = v.nodes[e.node];
    if (n.first_child < 0) {
      if constexpr (std::is_same_v<Collector, MomentCollector>) {
        // A leaf whose box (grown by the float margin) lies inside the ball by more than eps:
        // every stored point passes the exact test, so all are taken without the distance tests,
        // in the same block and slot order (the moments come out bit-equal). About half the
        // points of a 1.5 m ring-arc query sit in such leaves.
        bool whole = false;
        if (whole_leaf2 >= 0.0) {
          const double h = double(e.half) + margin;
          const double fx = std::abs(vq.qr.x() - double(e.cx)) + h;
          const double fy = std::abs(vq.qr.y() - double(e.cy)) + h;
          const double fz = std::abs(vq.qr.z() - double(e.cz)) + h;
          whole = fx * fx + fy * fy + fz * fz <= whole_leaf2;
        }
        scanLeafMoments(v, n.block, q, qx, qy, qz, threshold, whole, c.m, c.bound2);
        continue;
      }
      const bool done =
          scanLeaf(v, n.block, qx, qy, qz, threshold, [&](const Eigen::Vector3d& p, float d2) {
            if (d2 > threshold) return false;  // the bound shrank since the block's mask was taken
            c.accept(p, (p - q).squaredNorm());
            refresh();
            return threshold < 0.0f;  // AnyCollector is done
          });
      if (done) return;
      continue;
    }
    // Children sorted by box distance, pushed farthest first so the nearest is searched first
    // (the k-NN bound then shrinks early and prunes the rest).
    const float h = 0.5f * e.half;
    // Per axis, the squared gap to the lower (index 0) and upper (1) child slab; a child's box
    // distance is the sum over its three slabs.
    const float hm = h + margin;
    auto gap2 = [hm](float qa, float ca) {
      const float d = std::max(std::abs(qa - ca) - hm, 0.0f);
      return d * d;
    };
    const float gx[2] = {gap2(qx, e.cx - h), gap2(qx, e.cx + h)};
    const float gy[2] = {gap2(qy, e.cy - h), gap2(qy, e.cy + h)};
    const float gz[2] = {gap2(qz, e.cz - h), gap2(qz, e.cz + h)};
    std::array<std::pair<float, int>, 8> order;
    int m = 0;
    for (int o = 0; o < 8; ++o) {
      const Node& child = v.nodes[n.first_child + o];
      if (child.first_child < 0 && child.block < 0) continue;  // empty octant
      const float d = gx[o & 1] + gy[(o >> 1) & 1] + gz[(o >> 2) & 1];
      if (d > threshold) continue;
      // A leaf's first block is the first memory it touches, a cache miss that dominates the
      // k-NN (perf: ~1/8 of its time on loading the block's count). Requesting the head blocks
      // of all the children about to be searched lets those misses overlap.
      if (child.first_child < 0) prefetchBlock(v.blocks[child.block]);
      int j = m++;
      while (j > 0 && order[j - 1].first < d) {  // descending
        order[j] = order[j - 1];
        --j;
      }
      order[j] = {d, o};
    }
    for (int i = 0; i < m; ++i) {
      const int o = order[i].second;
      stack[top++] = Entry{n.first_child + o,
                           e.cx + ((o & 1) ? h : -h),
                           e.cy + ((o & 2) ? h : -h),
                           e.cz + ((o & 4) ? h : -h),
                           h,
                           order[i].first};
    }
  }
}

// One hash probe per voxel (single queries).
struct DynamicOctreeMap::DirectLookup {
  const DynamicOctreeMap& map;
  int32_t operator()(uint64_t key) { return map.findVoxel(key); }
};

// The lookups of a batch: a query's candidate voxels lie in the 3x3x3 block around its own
// voxel (r <= voxel_size), and consecutive queries of a spatially sorted batch mostly share that
// block, so the results are kept in 27 slots indexed by the key's indices mod 3 (distinct within
// any 3x3x3 block). The map does not change during a batch.
struct DynamicOctreeMap::LookupCache {
  const DynamicOctreeMap& map;
  uint64_t key[27];
  int32_t voxel[27];
  explicit LookupCache(const DynamicOctreeMap& m) : map(m) {
    std::fill(key, key + 27, ~uint64_t{0});  // never a packed key (those use 63 bits)
  }
  int32_t operator()(uint64_t k) {
    constexpr uint64_t kMask = (uint64_t{1} << 21) - 1;
    const int s = static_cast<int>(((k >> 42) & kMask) % 3 * 9 + ((k >> 21) & kMask) % 3 * 3 +
                                   (k & kMask) % 3);
    if (key[s] != k) {
      key[s] = k;
      voxel[s] = map.findVoxel(k);
    }
    return voxel[s];
  }
};

template <class Collector>
void DynamicOctreeMap::searchSphere(const Eigen::Vector3d& q, double r, Collector& c) const {
  DirectLookup lookup{*this};
  searchSphere(q, r, c, lookup);
}

template <class Collector, class Lookup>
void DynamicOctreeMap::searchSphere(const Eigen::Vector3d& q, double r, Collector& c,
                                    Lookup& lookup) const {
  if (voxels_.empty()) return;
  // The margin covers the float offsets' rounding (see searchVoxel).
  const double vs = params_.voxel_size;
  const double margin = kBoxMargin * vs;
  const double half = 0.5 * vs + margin;
  const double r2 = r * r;
  // Index range of the sphere's bounding box, clamped to the key range (no integer overflow
  // for huge radii; voxels outside the range do not exist).
  std::array<int32_t, 3> lo, hi;
  for (int a = 0; a < 3; ++a) {
    const double l = std::max(std::floor((q[a] - r - margin) / vs), -double(kIndexLimit));
    const double h = std::min(std::floor((q[a] + r + margin) / vs), double(kIndexLimit));
    if (!(l <= h)) return;
    lo[a] = static_cast<int32_t>(l);
    hi[a] = static_cast<int32_t>(h);
  }
  const double span =
      double(hi[0] - lo[0] + 1) * double(hi[1] - lo[1] + 1) * double(hi[2] - lo[2] + 1);
  // Usual case (r <= voxel_size / 2: at most 27 voxels): sort the candidate indices by their
  // box distance (computed from the index alone) and look a voxel up only when it can still
  // hold a better point, so a k-NN query whose bound has shrunk inside the first voxel skips the
  // other lookups. Candidates stay on the stack.
  constexpr int kSmall = 27;
  // (The bounding box is a cube: with at most 27 indices no axis spans more than 3.)
  if (span <= kSmall && hi[0] - lo[0] < 3 && hi[1] - lo[1] < 3 && hi[2] - lo[2] < 3) {
    // Per axis: the squared gap from q to each index's slab (the box distance is their sum).
    std::array<std::array<double, 3>, 3> gap;
    for (int a = 0; a < 3; ++a)
      for (int32_t i = lo[a]; i <= hi[a]; ++i) {
        const double d = std::abs(q[a] - (i + 0.5) * vs) - half;
        gap[a][i - lo[a]] = d > 0.0 ? d * d : 0.0;
      }
    // Plain arrays, left uninitialised (an array of std::pair would be zeroed on every query).
    double cand_d2[kSmall];
    uint64_t cand_key[kSmall];
    int m = 0;
    // Only voxels within the collector's bound at entry can be searched (it only shrinks): a
    // k-NN of a batch starts with a guessed bound of a few decimetres, which leaves 1-2 of the
    // 8 voxels of a 1 m sphere. The kept candidates keep their order, so the search is the same.
    const double b0 = std::min(r2, c.bound2);
    for (int32_t x = lo[0]; x <= hi[0]; ++x) {
      if (gap[0][x - lo[0]] > b0) continue;
      for (int32_t y = lo[1]; y <= hi[1]; ++y) {
        const double gxy = gap[0][x - lo[0]] + gap[1][y - lo[1]];
        if (gxy > b0) continue;
        for (int32_t z = lo[2]; z <= hi[2]; ++z) {
          const double d2 = gxy + gap[2][z - lo[2]];
          if (d2 > b0) continue;
          int j = m++;
          while (j > 0 && cand_d2[j - 1] > d2) {
            cand_d2[j] = cand_d2[j - 1];
            cand_key[j] = cand_key[j - 1];
            --j;
          }
          cand_d2[j] = d2;
          cand_key[j] = pack(Index{x, y, z});
        }
      }
    }
    for (int i = 0; i < m; ++i) {
      if (cand_d2[i] > c.bound2) break;
      const int32_t v = lookup(cand_key[i]);
      if (v >= 0) searchVoxel(voxels_[v], q, c);
    }
    return;
  }
  // Large spheres: collect the occupied voxels (by lookup, or by scanning the voxel array when
  // the sphere's index range exceeds the number of voxels), nearest first.
  std::vector<std::pair<double, int32_t>> order;
  auto consider = [&](int32_t v) {
    const double d2 = boxSquaredDistance(q, voxels_[v].center, half);
    if (d2 <= r2) order.emplace_back(d2, v);
  };
  if (span <= 2.0 * static_cast<double>(voxels_.size())) {
    for (int32_t x = lo[0]; x <= hi[0]; ++x)
      for (int32_t y = lo[1]; y <= hi[1]; ++y)
        for (int32_t z = lo[2]; z <= hi[2]; ++z) {
          const int32_t v = findVoxel(pack(Index{x, y, z}));
          if (v >= 0) consider(v);
        }
  } else {
    for (size_t v = 0; v < voxels_.size(); ++v) consider(static_cast<int32_t>(v));
  }
  std::sort(order.begin(), order.end());
  for (const auto& [d2, v] : order) {
    if (d2 > c.bound2) break;
    searchVoxel(voxels_[v], q, c);
  }
}

void DynamicOctreeMap::knn(const Eigen::Vector3d& q, int k, double max_radius,
                           std::vector<Neighbor>* out) const {
  out->clear();
  if (k <= 0 || !(max_radius > 0.0) || !q.allFinite()) return;
  if (k <= SmallKnnCollector::kMaxK) {
    withSmallKnnSelection(k, max_radius * max_radius, [&](auto& c) {
      searchSphere(q, max_radius, c);
      out->reserve(static_cast<size_t>(k));
      c.write(out);
    });
    return;
  }
  out->reserve(static_cast<size_t>(k) + 1);
  KnnCollector c{static_cast<size_t>(k), max_radius * max_radius, out};
  searchSphere(q, max_radius, c);
}

std::vector<Neighbor> DynamicOctreeMap::knn(const Eigen::Vector3d& q, int k,
                                            double max_radius) const {
  std::vector<Neighbor> out;
  knn(q, k, max_radius, &out);
  return out;
}

void DynamicOctreeMap::radiusUnordered(const Eigen::Vector3d& q, double r,
                                       std::vector<Neighbor>* out) const {
  out->clear();
  if (!(r > 0.0) || !q.allFinite()) return;
  RadiusCollector c{r * r, out};
  searchSphere(q, r, c);
}

void DynamicOctreeMap::radiusMoments(const Eigen::Vector3d& q, double r, PointMoments* out) const {
  *out = PointMoments{};
  out->origin = q;
  if (!(r > 0.0) || !q.allFinite()) return;
  MomentCollector c{r * r, out};
  searchSphere(q, r, c);
  out->mirror();
}

void DynamicOctreeMap::radius(const Eigen::Vector3d& q, double r,
                              std::vector<Neighbor>* out) const {
  radiusUnordered(q, r, out);
  std::sort(out->begin(), out->end(), [](const Neighbor& a, const Neighbor& b) {
    return a.squared_distance < b.squared_distance;
  });
}

std::vector<Neighbor> DynamicOctreeMap::radius(const Eigen::Vector3d& q, double r) const {
  std::vector<Neighbor> out;
  radius(q, r, &out);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Batches.

namespace {

// Spreads the low 21 bits of x to every third bit (Morton interleaving).
inline uint64_t spreadBits3(uint64_t x) {
  x &= 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffull;
  x = (x | x << 16) & 0x1f0000ff0000ffull;
  x = (x | x << 8) & 0x100f00f00f00f00full;
  x = (x | x << 4) & 0x10c30c30c30c30c3ull;
  x = (x | x << 2) & 0x1249249249249249ull;
  return x;
}

}  // namespace

void DynamicOctreeMap::spatialOrder(const std::vector<Eigen::Vector3d>& queries,
                                    std::vector<uint32_t>* order) const {
  // Cells of a quarter voxel edge (about one octree leaf of the default shape). Only locality
  // matters here, so indices wrap modulo 2^21 (far-apart queries may interleave, never wrongly).
  const double inv_cell = 4.0 / params_.voxel_size;
  thread_local std::vector<std::pair<uint64_t, uint32_t>> coded;
  coded.resize(queries.size());
  for (size_t i = 0; i < queries.size(); ++i) {
    const Eigen::Vector3d& q = queries[i];
    uint64_t code = ~uint64_t{0};  // non-finite (or huge): last
    if (q.allFinite() && q.cwiseAbs().maxCoeff() * inv_cell < 1e15) {
      const auto cell = [&](double x) {
        return static_cast<uint64_t>(static_cast<int64_t>(std::floor(x * inv_cell)));
      };
      code =
          spreadBits3(cell(q.x())) | spreadBits3(cell(q.y())) << 1 | spreadBits3(cell(q.z())) << 2;
    }
    coded[i] = {code, static_cast<uint32_t>(i)};
  }
  std::sort(coded.begin(), coded.end());  // (code, index): ties in input order
  order->resize(queries.size());
  for (size_t i = 0; i < queries.size(); ++i) (*order)[i] = coded[i].second;
}

void DynamicOctreeMap::knnBatch(const std::vector<Eigen::Vector3d>& queries, int k,
                                double max_radius, KnnBatch* out) const {
  const size_t n = queries.size();
  out->k = std::max(k, 0);
  out->count.assign(n, 0);
  out->neighbors.resize(n * static_cast<size_t>(out->k));
  if (k <= 0 || !(max_radius > 0.0) || n == 0) return;
  if (k > SmallKnnCollector::kMaxK) {  // not used by the pipeline: one query at a time
    std::vector<Neighbor> found;
    for (size_t i = 0; i < n; ++i) {
      knn(queries[i], k, max_radius, &found);
      std::copy(found.begin(), found.end(), out->neighbors.begin() + i * k);
      out->count[i] = static_cast<int>(found.size());
    }
    return;
  }
  thread_local std::vector<uint32_t> order;
  spatialOrder(queries, &order);
  LookupCache lookup(*this);
  const double r2 = max_radius * max_radius;
  // Each search starts with the bound kGuessScale^2 times the previous query's k-th squared
  // distance (the neighbour in spatial order sees about the same point density) instead of
  // r^2, so it accepts ~20 candidates instead of ~40 and prunes boxes and voxels beyond the
  // guess (300-scan courtyard run, 1500-point passes). If the guess holds k points, they are the
  // k nearest: every point nearer than the k-th passes the same exact `d2 <= bound2` test, in the
  // same visit order (pruning only drops boxes farther than the bound), so the result equals
  // the single query's bit for bit. Else (~4 % of the queries at 1.5) the query is searched
  // again with r^2, exactly as knn() does.
  constexpr double kGuessScale = 1.5;
  withSmallKnnSelection(k, r2, [&](auto& c) {
    double prev_dk2 = -1.0;  // the previous query's k-th squared distance; -1: fewer than k
    for (const uint32_t i : order) {
      const Eigen::Vector3d& q = queries[i];
      if (!q.allFinite()) continue;
      c.reset(prev_dk2 >= 0.0 ? std::min(r2, kGuessScale * kGuessScale * prev_dk2) : r2);
      const bool guessed = c.bound2 < r2;
      searchSphere(q, max_radius, c, lookup);
      if (guessed && c.n < k) {
        c.reset(r2);
        searchSphere(q, max_radius, c, lookup);
      }
      c.write(out->neighbors.data() + static_cast<size_t>(i) * k);
      out->count[i] = c.n;
      prev_dk2 = c.n == k ? c.distance(k - 1) : -1.0;
    }
  });
}

void DynamicOctreeMap::radiusMomentsBatch(const std::vector<Eigen::Vector3d>& queries, double r,
                                          std::vector<PointMoments>* out) const {
  out->assign(queries.size(), PointMoments{});
  thread_local std::vector<uint32_t> order;
  spatialOrder(queries, &order);
  LookupCache lookup(*this);
  for (const uint32_t i : order) {
    PointMoments& m = (*out)[i];
    m.origin = queries[i];
    if (!(r > 0.0) || !queries[i].allFinite()) continue;
    MomentCollector c{r * r, &m};
    searchSphere(queries[i], r, c, lookup);
    m.mirror();
  }
}

// ---------------------------------------------------------------------------------------------
// Bookkeeping.

size_t DynamicOctreeMap::removeFarVoxels(const Eigen::Vector3d& center, double max_distance) {
  size_t removed = 0;
  const double m2 = max_distance * max_distance;
  // Backwards: eraseVoxel moves the last voxel (already visited) into the freed index.
  for (int32_t v = static_cast<int32_t>(voxels_.size()) - 1; v >= 0; --v) {
    if ((voxels_[v].center - center).squaredNorm() > m2) {
      num_points_ -= voxels_[v].num_points;
      eraseVoxel(v);
      ++removed;
    }
  }
  return removed;
}

size_t DynamicOctreeMap::numNodes() const {
  size_t n = 0;
  for (const auto& v : voxels_) n += v.nodes.size();
  return n;
}

size_t DynamicOctreeMap::memoryBytes() const {
  size_t bytes = slots_.capacity() * sizeof(Slot) + voxels_.capacity() * sizeof(Voxel);
  for (const auto& v : voxels_)
    bytes += v.nodes.capacity() * sizeof(Node) + v.blocks.capacity() * sizeof(Block);
  return bytes;
}

std::vector<Eigen::Vector3d> DynamicOctreeMap::points() const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(num_points_);
  for (const auto& v : voxels_)
    for (const auto& b : v.blocks)  // released blocks have count 0
      for (int i = 0; i < b.count; ++i) out.push_back(v.center + b.point(i).cast<double>());
  return out;
}

void DynamicOctreeMap::clear() {
  voxels_.clear();
  rehash(16);
  num_points_ = 0;
}

}  // namespace lidar
}  // namespace superodom
