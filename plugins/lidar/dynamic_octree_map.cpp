#include "dynamic_octree_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace superodom {
namespace lidar {

namespace {

// Squared distance from q to the axis-aligned cube (center, half) [m^2]; 0 inside.
double boxSquaredDistance(const Eigen::Vector3d& q, const Eigen::Vector3d& center, double half) {
  const Eigen::Vector3d d = ((q - center).cwiseAbs().array() - half).max(0.0).matrix();
  return d.squaredNorm();
}

int octantOf(const Eigen::Vector3d& p, const Eigen::Vector3d& center) {
  return (p.x() >= center.x() ? 1 : 0) | (p.y() >= center.y() ? 2 : 0) |
         (p.z() >= center.z() ? 4 : 0);
}

Eigen::Vector3d octantCenter(const Eigen::Vector3d& center, double half, int octant) {
  const double q = 0.5 * half;
  return center +
         Eigen::Vector3d((octant & 1) ? q : -q, (octant & 2) ? q : -q, (octant & 4) ? q : -q);
}

// Bounded max-heap of the k best candidates, kept as a sorted small vector (k is small).
struct KnnCollector {
  size_t k;
  double bound2;  // current squared search radius
  std::vector<Neighbor> best;
  double bound() const { return bound2; }
  void accept(const Eigen::Vector3d& p, double d2) {
    if (d2 > bound2) return;
    auto it = std::upper_bound(best.begin(), best.end(), d2,
                               [](double v, const Neighbor& n) { return v < n.squared_distance; });
    best.insert(it, Neighbor{p, d2});
    if (best.size() > k) best.pop_back();
    if (best.size() == k) bound2 = best.back().squared_distance;
  }
};

struct RadiusCollector {
  double bound2;
  std::vector<Neighbor> found;
  double bound() const { return bound2; }
  void accept(const Eigen::Vector3d& p, double d2) {
    if (d2 <= bound2) found.push_back(Neighbor{p, d2});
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
  for (const auto& p : points) {
    if (!p.allFinite() || p.cwiseAbs().maxCoeff() > limit) continue;
    const Key key = keyOf(p);
    auto it = voxels_.find(key);
    if (it == voxels_.end()) {
      Voxel v;
      Node root;
      root.center = voxelCenter(key);
      root.half_size = 0.5 * params_.voxel_size;
      std::fill(root.children, root.children + 8, -1);
      root.leaf = true;
      v.nodes.push_back(std::move(root));
      it = voxels_.emplace(key, std::move(v)).first;
    }
    if (insertIntoVoxel(it->second, p)) ++stored;
  }
  num_points_ += stored;
  return stored;
}

bool DynamicOctreeMap::hasPointWithin(const Voxel& v, const Eigen::Vector3d& p, double r2) const {
  AnyCollector any{r2};
  searchVoxel(v, p, any);
  return any.found;
}

bool DynamicOctreeMap::insertIntoVoxel(Voxel& v, const Eigen::Vector3d& p) {
  if (static_cast<int>(v.points.size()) >= params_.max_points_per_voxel) return false;
  const double spacing2 = params_.min_point_spacing * params_.min_point_spacing;
  if (spacing2 > 0.0 && hasPointWithin(v, p, spacing2)) return false;
  int32_t n = 0;
  while (!v.nodes[n].leaf) {
    const int o = octantOf(p, v.nodes[n].center);
    int32_t child = v.nodes[n].children[o];
    if (child < 0) {
      Node c;
      c.center = octantCenter(v.nodes[n].center, v.nodes[n].half_size, o);
      c.half_size = 0.5 * v.nodes[n].half_size;
      std::fill(c.children, c.children + 8, -1);
      c.leaf = true;
      child = static_cast<int32_t>(v.nodes.size());
      v.nodes[n].children[o] = child;
      v.nodes.push_back(std::move(c));
    }
    n = child;
  }
  v.points.push_back(p);
  v.nodes[n].idx.push_back(static_cast<uint32_t>(v.points.size() - 1));
  if (static_cast<int>(v.nodes[n].idx.size()) > params_.leaf_capacity &&
      v.nodes[n].half_size >= params_.min_leaf_size)
    splitLeaf(v, n);
  return true;
}

void DynamicOctreeMap::splitLeaf(Voxel& v, int32_t node) {
  std::vector<uint32_t> idx;
  idx.swap(v.nodes[node].idx);
  v.nodes[node].leaf = false;
  for (uint32_t i : idx) {
    const int o = octantOf(v.points[i], v.nodes[node].center);
    int32_t child = v.nodes[node].children[o];
    if (child < 0) {
      Node c;
      c.center = octantCenter(v.nodes[node].center, v.nodes[node].half_size, o);
      c.half_size = 0.5 * v.nodes[node].half_size;
      std::fill(c.children, c.children + 8, -1);
      c.leaf = true;
      child = static_cast<int32_t>(v.nodes.size());
      v.nodes[node].children[o] = child;
      v.nodes.push_back(std::move(c));  // may reallocate: index, never hold references
    }
    v.nodes[child].idx.push_back(i);
  }
}

template <class Visitor>
void DynamicOctreeMap::searchVoxel(const Voxel& v, const Eigen::Vector3d& q, Visitor& visit) const {
  // Depth-first, nearest octant first, pruning nodes whose box lies beyond the current bound.
  int32_t stack[8 * 32];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = v.nodes[stack[--top]];
    if (boxSquaredDistance(q, n.center, n.half_size) > visit.bound()) continue;
    if (n.leaf) {
      for (uint32_t i : n.idx) visit.accept(v.points[i], (v.points[i] - q).squaredNorm());
      continue;
    }
    const int first = octantOf(q, n.center);
    // Push the nearest octant last so that it is popped first.
    for (int o = 7; o >= 0; --o) {
      const int c = o ^ first;  // o = 0 gives `first`
      if (n.children[c] >= 0) stack[top++] = n.children[c];
    }
  }
}

template <class Visitor>
void DynamicOctreeMap::searchSphere(const Eigen::Vector3d& q, double r, Visitor& visit) const {
  const Key lo = keyOf(q - Eigen::Vector3d::Constant(r));
  const Key hi = keyOf(q + Eigen::Vector3d::Constant(r));
  // Visit voxels in order of their distance to q so that a k-NN bound shrinks early.
  std::vector<std::pair<double, const Voxel*>> order;
  const double half = 0.5 * params_.voxel_size;
  for (int32_t x = lo.x; x <= hi.x; ++x)
    for (int32_t y = lo.y; y <= hi.y; ++y)
      for (int32_t z = lo.z; z <= hi.z; ++z) {
        const Key k{x, y, z};
        auto it = voxels_.find(k);
        if (it == voxels_.end()) continue;
        const double d2 = boxSquaredDistance(q, voxelCenter(k), half);
        if (d2 <= r * r) order.emplace_back(d2, &it->second);
      }
  std::sort(order.begin(), order.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [d2, voxel] : order) {
    if (d2 > visit.bound()) break;
    searchVoxel(*voxel, q, visit);
  }
}

std::vector<Neighbor> DynamicOctreeMap::knn(const Eigen::Vector3d& q, int k,
                                            double max_radius) const {
  if (k <= 0 || !(max_radius > 0.0) || !q.allFinite()) return {};
  KnnCollector c{static_cast<size_t>(k), max_radius * max_radius, {}};
  c.best.reserve(k + 1);
  searchSphere(q, max_radius, c);
  return c.best;
}

std::vector<Neighbor> DynamicOctreeMap::radius(const Eigen::Vector3d& q, double r) const {
  if (!(r > 0.0) || !q.allFinite()) return {};
  RadiusCollector c{r * r, {}};
  searchSphere(q, r, c);
  std::sort(c.found.begin(), c.found.end(), [](const Neighbor& a, const Neighbor& b) {
    return a.squared_distance < b.squared_distance;
  });
  return c.found;
}

size_t DynamicOctreeMap::removeFarVoxels(const Eigen::Vector3d& center, double max_distance) {
  size_t removed = 0;
  const double m2 = max_distance * max_distance;
  for (auto it = voxels_.begin(); it != voxels_.end();) {
    if ((voxelCenter(it->first) - center).squaredNorm() > m2) {
      num_points_ -= it->second.points.size();
      it = voxels_.erase(it);
      ++removed;
    } else {
      ++it;
    }
  }
  return removed;
}

std::vector<Eigen::Vector3d> DynamicOctreeMap::points() const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(num_points_);
  for (const auto& kv : voxels_)
    out.insert(out.end(), kv.second.points.begin(), kv.second.points.end());
  return out;
}

void DynamicOctreeMap::clear() {
  voxels_.clear();
  num_points_ = 0;
}

}  // namespace lidar
}  // namespace superodom
