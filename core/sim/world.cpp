#include "core/sim/world.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "core/sim/random.h"

namespace superodom::sim {
namespace {

// Hash of an integer lattice point to [0, 1).
double latticeValue(int64_t i, int64_t j, uint64_t seed) {
  const uint64_t h = hash64(seed ^ hash64(static_cast<uint64_t>(i) * 0x9E3779B97F4A7C15ull +
                                          static_cast<uint64_t>(j) * 0xC2B2AE3D27D4EB4Full));
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

double fade(double x) { return x * x * x * (x * (x * 6 - 15) + 10); }

// Value noise (lattice values, quintic interpolation), one octave, in [0, 1).
double valueNoise(double u, double v, uint64_t seed) {
  const double fu = std::floor(u), fv = std::floor(v);
  const auto i = static_cast<int64_t>(fu), j = static_cast<int64_t>(fv);
  const double su = fade(u - fu), sv = fade(v - fv);
  const double a = latticeValue(i, j, seed), b = latticeValue(i + 1, j, seed);
  const double c = latticeValue(i, j + 1, seed), d = latticeValue(i + 1, j + 1, seed);
  return (a + (b - a) * su) * (1 - sv) + (c + (d - c) * su) * sv;
}

}  // namespace

double Texture::evaluate(double u, double v) const {
  double pattern = 0.5;  // in [0, 1]; albedo = albedo + contrast * (pattern - 0.5)
  switch (kind) {
    case Kind::kConstant:
      return std::clamp(albedo, 0.0, 1.0);
    case Kind::kValueNoise: {
      // Three octaves (fractal sum) give blobs at `scale` with finer detail for corners.
      double sum = 0.0, amp = 1.0, norm = 0.0, f = 1.0 / scale;
      for (int o = 0; o < 3; ++o) {
        sum += amp * valueNoise(u * f, v * f, seed + 7919u * o);
        norm += amp;
        amp *= 0.5;
        f *= 2.3;
      }
      pattern = sum / norm;
      // Stretch the fractal sum (which concentrates near 0.5) back towards [0, 1].
      pattern = std::clamp(0.5 + 1.8 * (pattern - 0.5), 0.0, 1.0);
      break;
    }
    case Kind::kChecker: {
      const auto i = static_cast<int64_t>(std::floor(u / scale));
      const auto j = static_cast<int64_t>(std::floor(v / scale));
      pattern = 0.8 * static_cast<double>((i + j) & 1) + 0.2 * latticeValue(i, j, seed);
      break;
    }
    case Kind::kBrick: {
      const double h = scale / 3.0;  // brick height: a third of its length
      const double mortar = 0.012;   // [m]
      const auto row = static_cast<int64_t>(std::floor(v / h));
      const double uo = u + ((row & 1) ? 0.5 * scale : 0.0);
      const auto col = static_cast<int64_t>(std::floor(uo / scale));
      const double lu = uo - col * scale, lv = v - row * h;
      if (lu < mortar || lv < mortar) {
        pattern = 0.95;  // light mortar joints
      } else {
        pattern =
            0.1 + 0.5 * latticeValue(col, row, seed) + 0.15 * valueNoise(u * 20, v * 20, seed);
      }
      break;
    }
  }
  return std::clamp(albedo + contrast * (pattern - 0.5), 0.0, 1.0);
}

Aabb Primitive::bounds() const {
  if (kind == Kind::kCylinder) {
    Aabb b;
    b.min = Eigen::Vector3d(center.x() - radius, center.y() - radius, z0);
    b.max = Eigen::Vector3d(center.x() + radius, center.y() + radius, z1);
    return b;
  }
  return box;
}

int World::addMaterial(Material m) {
  materials_.push_back(std::move(m));
  return static_cast<int>(materials_.size()) - 1;
}

int World::addBox(const Eigen::Vector3d& min, const Eigen::Vector3d& max, int material) {
  if (!((max.array() > min.array()).all())) {
    throw std::invalid_argument("World::addBox: max must exceed min on every axis");
  }
  if (material < 0 || material >= static_cast<int>(materials_.size())) {
    throw std::invalid_argument("World::addBox: unknown material " + std::to_string(material));
  }
  Primitive p;
  p.kind = Primitive::Kind::kBox;
  p.material = material;
  p.box.min = min;
  p.box.max = max;
  prims_.push_back(p);
  built_ = false;
  return static_cast<int>(prims_.size()) - 1;
}

int World::addPlane(int axis, double coordinate, const Eigen::Vector2d& lo,
                    const Eigen::Vector2d& hi, int material) {
  if (axis < 0 || axis > 2) throw std::invalid_argument("World::addPlane: axis must be 0..2");
  if (!((hi.array() > lo.array()).all())) {
    throw std::invalid_argument("World::addPlane: hi must exceed lo on both in-plane axes");
  }
  if (material < 0 || material >= static_cast<int>(materials_.size())) {
    throw std::invalid_argument("World::addPlane: unknown material " + std::to_string(material));
  }
  Primitive p;
  p.kind = Primitive::Kind::kPlane;
  p.material = material;
  p.plane_axis = axis;
  int k = 0;
  for (int a = 0; a < 3; ++a) {
    if (a == axis) {
      p.box.min[a] = p.box.max[a] = coordinate;
    } else {
      p.box.min[a] = lo[k];
      p.box.max[a] = hi[k];
      ++k;
    }
  }
  prims_.push_back(p);
  built_ = false;
  return static_cast<int>(prims_.size()) - 1;
}

int World::addCylinder(const Eigen::Vector2d& center_xy, double radius, double z0, double z1,
                       int material) {
  if (!(radius > 0.0) || !(z1 > z0)) {
    throw std::invalid_argument("World::addCylinder: need radius > 0 and z1 > z0");
  }
  if (material < 0 || material >= static_cast<int>(materials_.size())) {
    throw std::invalid_argument("World::addCylinder: unknown material " + std::to_string(material));
  }
  Primitive p;
  p.kind = Primitive::Kind::kCylinder;
  p.material = material;
  p.center = center_xy;
  p.radius = radius;
  p.z0 = z0;
  p.z1 = z1;
  prims_.push_back(p);
  built_ = false;
  return static_cast<int>(prims_.size()) - 1;
}

void World::build() {
  prim_bounds_.clear();
  order_.clear();
  nodes_.clear();
  for (size_t i = 0; i < prims_.size(); ++i) {
    prim_bounds_.push_back(prims_[i].bounds());
    order_.push_back(static_cast<int>(i));
  }
  if (!prims_.empty()) buildNode(0, static_cast<int>(prims_.size()), 0);
  built_ = true;
}

int World::buildNode(int first, int count, int depth) {
  Node node;
  for (int i = first; i < first + count; ++i) node.box.extend(prim_bounds_[order_[i]]);
  const int id = static_cast<int>(nodes_.size());
  nodes_.push_back(node);
  if (count <= 2 || depth > 40) {
    nodes_[id].first = first;
    nodes_[id].count = count;
    return id;
  }
  // Median split of the centroids along the longest extent of the centroid bounds.
  Aabb cb;
  for (int i = first; i < first + count; ++i) {
    const Aabb& b = prim_bounds_[order_[i]];
    Aabb c;
    c.min = c.max = 0.5 * (b.min + b.max);
    cb.extend(c);
  }
  int axis = 0;
  (cb.max - cb.min).maxCoeff(&axis);
  const int mid = first + count / 2;
  std::nth_element(order_.begin() + first, order_.begin() + mid, order_.begin() + first + count,
                   [&](int a, int b) {
                     const double ca = prim_bounds_[a].min[axis] + prim_bounds_[a].max[axis];
                     const double cbv = prim_bounds_[b].min[axis] + prim_bounds_[b].max[axis];
                     return ca < cbv || (ca == cbv && a < b);
                   });
  const int left = buildNode(first, mid - first, depth + 1);
  const int right = buildNode(mid, first + count - mid, depth + 1);
  nodes_[id].left = left;
  nodes_[id].right = right;
  return id;
}

namespace {

// Slab test; returns the entry distance or +inf when the ray misses [t_min, t_max].
inline double slab(const Aabb& b, const Eigen::Vector3d& o, const Eigen::Vector3d& inv_d,
                   double t_min, double t_max) {
  double t0 = t_min, t1 = t_max;
  for (int a = 0; a < 3; ++a) {
    double n = (b.min[a] - o[a]) * inv_d[a];
    double f = (b.max[a] - o[a]) * inv_d[a];
    if (n > f) std::swap(n, f);
    t0 = n > t0 ? n : t0;
    t1 = f < t1 ? f : t1;
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0;
}

}  // namespace

bool World::intersect(const Primitive& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                      const Eigen::Vector3d& inv_d, double t_min, double t_max, RayHit& hit) const {
  if (p.kind == Primitive::Kind::kBox) {
    double t_near = -1e300, t_far = 1e300;
    int axis_near = 0, axis_far = 0;
    for (int a = 0; a < 3; ++a) {
      double n = (p.box.min[a] - o[a]) * inv_d[a];
      double f = (p.box.max[a] - o[a]) * inv_d[a];
      if (n > f) std::swap(n, f);
      if (n > t_near) {
        t_near = n;
        axis_near = a;
      }
      if (f < t_far) {
        t_far = f;
        axis_far = a;
      }
    }
    if (t_near > t_far) return false;
    double t;
    int axis;
    if (t_near > t_min) {
      t = t_near;
      axis = axis_near;
    } else if (t_far > t_min) {  // origin inside the solid: the inner face
      t = t_far;
      axis = axis_far;
    } else {
      return false;
    }
    if (t >= t_max) return false;
    hit.distance = t;
    hit.normal_W = Eigen::Vector3d::Zero();
    hit.normal_W[axis] = d[axis] > 0 ? -1.0 : 1.0;
    const Eigen::Vector3d x = o + t * d;
    const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
    hit.u = x[ua];
    hit.v = x[va];
    return true;
  }
  if (p.kind == Primitive::Kind::kPlane) {
    const int a = p.plane_axis;
    if (d[a] == 0.0) return false;
    const double t = (p.box.min[a] - o[a]) / d[a];
    if (!(t > t_min && t < t_max)) return false;
    const Eigen::Vector3d x = o + t * d;
    for (int k = 0; k < 3; ++k) {
      if (k != a && (x[k] < p.box.min[k] || x[k] > p.box.max[k])) return false;
    }
    hit.distance = t;
    hit.normal_W = Eigen::Vector3d::Zero();
    hit.normal_W[a] = d[a] > 0 ? -1.0 : 1.0;
    const int ua = a == 0 ? 1 : 0, va = a == 2 ? 1 : 2;
    hit.u = x[ua];
    hit.v = x[va];
    return true;
  }
  // Vertical cylinder: side |(o + t d - c)_xy| = r, then the two caps.
  bool found = false;
  double best = t_max;
  const double ox = o.x() - p.center.x(), oy = o.y() - p.center.y();
  const double qa = d.x() * d.x() + d.y() * d.y();
  if (qa > 1e-18) {
    const double qb = 2.0 * (d.x() * ox + d.y() * oy);
    const double qc = ox * ox + oy * oy - p.radius * p.radius;
    const double disc = qb * qb - 4 * qa * qc;
    if (disc >= 0.0) {
      const double sq = std::sqrt(disc);
      for (double t : {(-qb - sq) / (2 * qa), (-qb + sq) / (2 * qa)}) {
        if (t > t_min && t < best) {
          const double z = o.z() + t * d.z();
          if (z >= p.z0 && z <= p.z1) {
            best = t;
            found = true;
            const double hx = ox + t * d.x(), hy = oy + t * d.y();
            hit.normal_W = Eigen::Vector3d(hx, hy, 0.0) / p.radius;
            hit.u = std::atan2(hy, hx) * p.radius;
            hit.v = z;
            break;
          }
        }
      }
    }
  }
  if (d.z() != 0.0) {
    for (double zc : {p.z0, p.z1}) {
      const double t = (zc - o.z()) / d.z();
      if (t > t_min && t < best) {
        const double hx = ox + t * d.x(), hy = oy + t * d.y();
        if (hx * hx + hy * hy <= p.radius * p.radius) {
          best = t;
          found = true;
          hit.normal_W = Eigen::Vector3d::UnitZ();
          hit.u = o.x() + t * d.x();
          hit.v = o.y() + t * d.y();
        }
      }
    }
  }
  if (!found) return false;
  if (hit.normal_W.dot(d) > 0) hit.normal_W = -hit.normal_W;
  hit.distance = best;
  return true;
}

bool World::cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                 double t_max, RayHit& hit) const {
  if (!built_) throw std::logic_error("World::cast: call build() after adding primitives");
  if (nodes_.empty()) return false;
  Eigen::Vector3d inv_d;
  for (int a = 0; a < 3; ++a) {
    // A tiny stand-in for 0 keeps the slab arithmetic finite (no 0 * inf = NaN).
    const double da = std::abs(dir[a]) < 1e-30 ? (dir[a] < 0 ? -1e-30 : 1e-30) : dir[a];
    inv_d[a] = 1.0 / da;
  }
  double best = t_max;
  bool found = false;
  int stack[128];
  int sp = 0;
  stack[sp++] = 0;
  RayHit h;
  while (sp > 0) {
    const Node& n = nodes_[stack[--sp]];
    if (slab(n.box, origin, inv_d, t_min, best) == std::numeric_limits<double>::infinity()) {
      continue;
    }
    if (n.count > 0) {
      for (int i = n.first; i < n.first + n.count; ++i) {
        const Primitive& p = prims_[order_[i]];
        if (intersect(p, origin, dir, inv_d, t_min, best, h)) {
          best = h.distance;
          h.primitive = order_[i];
          h.material = p.material;
          hit = h;
          found = true;
        }
      }
      continue;
    }
    // Visit the nearer child first so `best` shrinks early.
    const double tl = slab(nodes_[n.left].box, origin, inv_d, t_min, best);
    const double tr = slab(nodes_[n.right].box, origin, inv_d, t_min, best);
    const bool left_first = tl <= tr;
    const int first = left_first ? n.left : n.right, second = left_first ? n.right : n.left;
    const double tf = left_first ? tl : tr, ts = left_first ? tr : tl;
    if (ts != std::numeric_limits<double>::infinity() && sp < 127) stack[sp++] = second;
    if (tf != std::numeric_limits<double>::infinity() && sp < 127) stack[sp++] = first;
  }
  return found;
}

}  // namespace superodom::sim
