#include "dynamic_octree_map.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace superodom {
namespace lidar {

namespace {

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

inline int octantOf(const Eigen::Vector3f& p, const Eigen::Vector3f& center) {
  return (p.x() >= center.x() ? 1 : 0) | (p.y() >= center.y() ? 2 : 0) |
         (p.z() >= center.z() ? 4 : 0);
}

// Centre of octant o of the cube (center, half); the child's half edge is half / 2.
template <class V, class S>
inline V octantCenter(const V& center, S half, int octant) {
  const S q = S(0.5) * half;
  return center + V((octant & 1) ? q : -q, (octant & 2) ? q : -q, (octant & 4) ? q : -q);
}

// The k best candidates, sorted by distance in a small vector (k is small: 1..20). Once k are
// held, bound() is the k-th distance, which prunes every box farther than that.
struct KnnCollector {
  size_t k;
  double bound2;  // current squared search radius
  std::vector<Neighbor>* best;
  double bound() const { return bound2; }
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

struct RadiusCollector {
  double bound2;
  std::vector<Neighbor>* found;
  double bound() const { return bound2; }
  void accept(const Eigen::Vector3d& p, double d2) {
    if (d2 <= bound2) found->push_back(Neighbor{p, d2});
  }
};

// Stops at the first point within the bound (density check).
struct AnyCollector {
  double bound2;
  bool found = false;
  double bound() const { return found ? -1.0 : bound2; }
  void accept(const Eigen::Vector3d&, double d2) { found = found || d2 <= bound2; }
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
}

DynamicOctreeMap::Key DynamicOctreeMap::keyOf(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d s = p / params_.voxel_size;
  return Key{static_cast<int32_t>(std::floor(s.x())), static_cast<int32_t>(std::floor(s.y())),
             static_cast<int32_t>(std::floor(s.z()))};
}

Eigen::Vector3d DynamicOctreeMap::voxelCenter(const Key& k) const {
  return (Eigen::Vector3d(k.x, k.y, k.z) + Eigen::Vector3d::Constant(0.5)) * params_.voxel_size;
}

size_t DynamicOctreeMap::insert(const std::vector<Eigen::Vector3d>& points) {
  size_t stored = 0;
  // Voxel coordinates beyond int32 would alias; such points are as invalid as NaNs here.
  const double limit = 1e9 * params_.voxel_size;
  // Consecutive scan points mostly fall in the same voxel: remember the last one (the map's
  // node-based hash table keeps element addresses stable across inserts).
  Key last_key{0, 0, 0};
  Voxel* last = nullptr;
  for (const auto& p : points) {
    if (!p.allFinite() || p.cwiseAbs().maxCoeff() > limit) continue;
    const Key key = keyOf(p);
    if (!last || !(key == last_key)) {
      auto it = voxels_.find(key);
      if (it == voxels_.end()) {
        Voxel v;
        v.center = voxelCenter(key);
        v.nodes.emplace_back();  // the root leaf, empty
        it = voxels_.emplace(key, std::move(v)).first;
      }
      last = &it->second;
      last_key = key;
    }
    if (insertIntoVoxel(*last, p)) ++stored;
  }
  num_points_ += stored;
  return stored;
}

bool DynamicOctreeMap::insertIntoVoxel(Voxel& v, const Eigen::Vector3d& p) {
  if (static_cast<int>(v.num_points) >= params_.max_points_per_voxel) return false;
  const double spacing2 = params_.min_point_spacing * params_.min_point_spacing;
  if (spacing2 > 0.0) {
    AnyCollector any{spacing2};
    searchVoxel(v, p, any);
    if (any.found) return false;
  }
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
  if (v.nodes[n].bucket < 0) {
    v.nodes[n].bucket = static_cast<int32_t>(v.buckets.size());
    v.buckets.emplace_back();
  }
  std::vector<Eigen::Vector3f>& bucket = v.buckets[v.nodes[n].bucket];
  bucket.push_back(off);
  ++v.num_points;
  if (static_cast<int>(bucket.size()) > params_.leaf_capacity && half >= params_.min_leaf_size)
    splitLeaf(v, n, c);
  return true;
}

void DynamicOctreeMap::splitLeaf(Voxel& v, int32_t node, const Eigen::Vector3f& center) {
  const int32_t first = static_cast<int32_t>(v.nodes.size());
  const int32_t old_bucket = v.nodes[node].bucket;
  v.nodes.resize(v.nodes.size() + 8);  // may reallocate: indices only, never references
  v.nodes[node].first_child = first;
  v.nodes[node].bucket = -1;
  std::vector<Eigen::Vector3f> pts;
  pts.swap(v.buckets[old_bucket]);
  // The parent's bucket slot is reused by the first non-empty child (no holes in buckets).
  bool reused = false;
  for (const auto& off : pts) {
    Node& child = v.nodes[first + octantOf(off, center)];
    if (child.bucket < 0) {
      if (!reused) {
        child.bucket = old_bucket;
        reused = true;
      } else {
        child.bucket = static_cast<int32_t>(v.buckets.size());
        v.buckets.emplace_back();
      }
    }
    v.buckets[child.bucket].push_back(off);
  }
}

template <class Visitor>
void DynamicOctreeMap::searchVoxel(const Voxel& v, const Eigen::Vector3d& q, Visitor& visit) const {
  // Depth-first, children nearest first, each pruned by its box distance against the current
  // bound (which a k-NN search shrinks as it goes). Depth <= log2(voxel/min_leaf) + 1 <= 21.
  struct Entry {
    int32_t node;
    double half;
    Eigen::Vector3d center;  // relative to the voxel centre [m]
  };
  std::array<Entry, 8 * 24> stack;
  int top = 0;
  // Offsets are floats: a stored point may sit up to ~1e-7 voxel edges outside its node's
  // box, so boxes are grown by a margin that keeps the pruning conservative (exact results).
  const double margin = 1e-5 * params_.voxel_size;
  const Eigen::Vector3d qr = q - v.center;
  stack[top++] = Entry{0, 0.5 * params_.voxel_size, Eigen::Vector3d::Zero()};
  while (top > 0) {
    const Entry e = stack[--top];
    if (boxSquaredDistance(qr, e.center, e.half + margin) > visit.bound()) continue;
    const Node& n = v.nodes[e.node];
    if (n.first_child < 0) {
      if (n.bucket < 0) continue;
      for (const auto& off : v.buckets[n.bucket]) {
        // Reconstructed exactly as points() does, so distances match a brute-force search.
        const Eigen::Vector3d p = v.center + off.cast<double>();
        visit.accept(p, (p - q).squaredNorm());
      }
      continue;
    }
    // Nearest octant first (pushed last): o ^ first visits the octant holding q, then its face
    // neighbours, then the rest, a cheap stand-in for sorting by box distance.
    const double h = 0.5 * e.half;
    const int first = (qr.x() >= e.center.x() ? 1 : 0) | (qr.y() >= e.center.y() ? 2 : 0) |
                      (qr.z() >= e.center.z() ? 4 : 0);
    for (int i = 7; i >= 0; --i) {
      const int o = i ^ first;
      const Node& c = v.nodes[n.first_child + o];
      if (c.first_child < 0 && c.bucket < 0) continue;  // empty octant
      const Eigen::Vector3d cc = octantCenter(e.center, e.half, o);
      if (boxSquaredDistance(qr, cc, h + margin) > visit.bound()) continue;
      stack[top++] = Entry{n.first_child + o, h, cc};
    }
  }
}

template <class Visitor>
void DynamicOctreeMap::searchSphere(const Eigen::Vector3d& q, double r, Visitor& visit) const {
  // The margin covers the float offsets' rounding (see searchVoxel).
  const double margin = 1e-5 * params_.voxel_size;
  const double half = 0.5 * params_.voxel_size + margin;
  const double r2 = r * r;
  const Key lo = keyOf(q - Eigen::Vector3d::Constant(r + margin));
  const Key hi = keyOf(q + Eigen::Vector3d::Constant(r + margin));
  const int64_t span =
      static_cast<int64_t>(hi.x - lo.x + 1) * (hi.y - lo.y + 1) * (hi.z - lo.z + 1);
  // Usual case (r <= voxel_size / 2: at most 8 voxels): sort the candidate keys by their box
  // distance (computed from the key alone) and look a voxel up only when it can still hold a
  // better point, so a k-NN query whose bound has shrunk inside the first voxel skips the
  // other lookups. Keys stay on the stack.
  constexpr int64_t kSmall = 27;
  if (span <= kSmall) {
    std::array<std::pair<double, Key>, kSmall> cand;
    int m = 0;
    for (int32_t x = lo.x; x <= hi.x; ++x)
      for (int32_t y = lo.y; y <= hi.y; ++y)
        for (int32_t z = lo.z; z <= hi.z; ++z) {
          const Key k{x, y, z};
          const double d2 = boxSquaredDistance(q, voxelCenter(k), half);
          if (d2 <= r2) cand[m++] = {d2, k};
        }
    std::sort(cand.begin(), cand.begin() + m,
              [](const auto& a, const auto& b) { return a.first < b.first; });
    for (int i = 0; i < m; ++i) {
      if (cand[i].first > visit.bound()) break;
      const auto it = voxels_.find(cand[i].second);
      if (it != voxels_.end()) searchVoxel(it->second, q, visit);
    }
    return;
  }
  // Large spheres: collect the occupied voxels (by lookup, or by scanning the table when the
  // sphere's key range exceeds the number of voxels), nearest first.
  std::vector<std::pair<double, const Voxel*>> order;
  auto consider = [&](const Voxel& v) {
    const double d2 = boxSquaredDistance(q, v.center, half);
    if (d2 <= r2) order.emplace_back(d2, &v);
  };
  if (static_cast<double>(span) <= 2.0 * static_cast<double>(voxels_.size())) {
    for (int32_t x = lo.x; x <= hi.x; ++x)
      for (int32_t y = lo.y; y <= hi.y; ++y)
        for (int32_t z = lo.z; z <= hi.z; ++z) {
          const auto it = voxels_.find(Key{x, y, z});
          if (it != voxels_.end()) consider(it->second);
        }
  } else {
    for (const auto& kv : voxels_) consider(kv.second);
  }
  std::sort(order.begin(), order.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [d2, voxel] : order) {
    if (d2 > visit.bound()) break;
    searchVoxel(*voxel, q, visit);
  }
}

void DynamicOctreeMap::knn(const Eigen::Vector3d& q, int k, double max_radius,
                           std::vector<Neighbor>* out) const {
  out->clear();
  if (k <= 0 || !(max_radius > 0.0) || !q.allFinite()) return;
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

void DynamicOctreeMap::radius(const Eigen::Vector3d& q, double r,
                              std::vector<Neighbor>* out) const {
  out->clear();
  if (!(r > 0.0) || !q.allFinite()) return;
  RadiusCollector c{r * r, out};
  searchSphere(q, r, c);
  std::stable_sort(out->begin(), out->end(), [](const Neighbor& a, const Neighbor& b) {
    return a.squared_distance < b.squared_distance;
  });
}

std::vector<Neighbor> DynamicOctreeMap::radius(const Eigen::Vector3d& q, double r) const {
  std::vector<Neighbor> out;
  radius(q, r, &out);
  return out;
}

size_t DynamicOctreeMap::removeFarVoxels(const Eigen::Vector3d& center, double max_distance) {
  size_t removed = 0;
  const double m2 = max_distance * max_distance;
  for (auto it = voxels_.begin(); it != voxels_.end();) {
    if ((it->second.center - center).squaredNorm() > m2) {
      num_points_ -= it->second.num_points;
      it = voxels_.erase(it);
      ++removed;
    } else {
      ++it;
    }
  }
  return removed;
}

size_t DynamicOctreeMap::numNodes() const {
  size_t n = 0;
  for (const auto& kv : voxels_) n += kv.second.nodes.size();
  return n;
}

size_t DynamicOctreeMap::memoryBytes() const {
  // Hash table: one bucket pointer per slot plus one node (key, voxel, next pointer, hash) per
  // voxel; each voxel: its nodes, its bucket headers and the bucket contents.
  size_t bytes = voxels_.bucket_count() * sizeof(void*);
  for (const auto& kv : voxels_) {
    const Voxel& v = kv.second;
    bytes += sizeof(Key) + sizeof(Voxel) + 2 * sizeof(void*);
    bytes += v.nodes.capacity() * sizeof(Node);
    bytes += v.buckets.capacity() * sizeof(std::vector<Eigen::Vector3f>);
    for (const auto& b : v.buckets) bytes += b.capacity() * sizeof(Eigen::Vector3f);
  }
  return bytes;
}

std::vector<Eigen::Vector3d> DynamicOctreeMap::points() const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(num_points_);
  for (const auto& kv : voxels_)
    for (const auto& b : kv.second.buckets)
      for (const auto& off : b) out.push_back(kv.second.center + off.cast<double>());
  return out;
}

void DynamicOctreeMap::clear() {
  voxels_.clear();
  num_points_ = 0;
}

}  // namespace lidar
}  // namespace superodom
