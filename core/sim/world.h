// The simulated world: axis-aligned boxes, axis-aligned planes (finite rectangles) and vertical
// cylinders, each with a procedural surface texture, in the world frame W (z up) [m].
// Rays are cast through a bounding-volume hierarchy (median split, built once), so a VLP-16
// sweep (28,800 rays) or a 640x512 camera frame costs O(rays * log(primitives)).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace superodom::sim {

// Albedo as a function of surface coordinates (u, v) [m] on the hit surface.
struct Texture {
  enum class Kind { kConstant, kValueNoise, kChecker, kBrick };
  Kind kind = Kind::kConstant;
  double albedo = 0.6;    // mean reflectance in [0, 1]
  double contrast = 0.0;  // peak-to-peak albedo variation of the pattern
  double scale = 1.0;     // feature size [m]: noise cell, checker square, brick length
  uint64_t seed = 0;
  double evaluate(double u, double v) const;
};

struct Material {
  std::string name;
  Texture texture;
  double lidar_reflectivity = 0.5;  // in [0, 1], scaled to VLP-16 intensity 0..255
};

struct Aabb {
  Eigen::Vector3d min = Eigen::Vector3d::Constant(1e300);
  Eigen::Vector3d max = Eigen::Vector3d::Constant(-1e300);
  void extend(const Aabb& b) {
    min = min.cwiseMin(b.min);
    max = max.cwiseMax(b.max);
  }
  bool contains(const Eigen::Vector3d& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
};

struct Primitive {
  enum class Kind { kBox, kPlane, kCylinder };
  Kind kind = Kind::kBox;
  int material = 0;
  // kBox: the solid [min, max]. kPlane: a zero-thickness rectangle; min[axis] == max[axis].
  Aabb box;
  int plane_axis = 2;
  // kCylinder: vertical axis through (center.x, center.y) from z0 to z1, radius r.
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double radius = 0.0, z0 = 0.0, z1 = 0.0;
  Aabb bounds() const;
};

struct RayHit {
  double distance = 0.0;                                // along the unit direction [m]
  Eigen::Vector3d normal_W = Eigen::Vector3d::UnitZ();  // facing the ray origin
  double u = 0.0, v = 0.0;                              // surface coordinates [m]
  int primitive = -1;
  int material = -1;
};

class World {
 public:
  int addMaterial(Material m);
  // Adders validate their arguments and throw std::invalid_argument with the reason.
  int addBox(const Eigen::Vector3d& min, const Eigen::Vector3d& max, int material);
  int addPlane(int axis, double coordinate, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
               int material);  // lo/hi over the two other axes in (x,y,z) order
  int addCylinder(const Eigen::Vector2d& center_xy, double radius, double z0, double z1,
                  int material);
  // Must be called after the last add and before cast(); re-callable.
  void build();

  // Nearest hit with distance in (t_min, t_max) along the unit direction `dir`.
  bool cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min, double t_max,
            RayHit& hit) const;

  const std::vector<Primitive>& primitives() const { return prims_; }
  const std::vector<Material>& materials() const { return materials_; }
  const Material& material(int id) const { return materials_.at(id); }
  Aabb bounds() const { return nodes_.empty() ? Aabb{} : nodes_[0].box; }

 private:
  struct Node {
    Aabb box;
    int left = -1, right = -1;  // children (internal node)
    int first = 0, count = 0;   // range in order_ (leaf when count > 0)
  };
  int buildNode(int first, int count, int depth);
  bool intersect(const Primitive& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                 const Eigen::Vector3d& inv_d, double t_min, double t_max, RayHit& hit) const;
  std::vector<Material> materials_;
  std::vector<Primitive> prims_;
  std::vector<Aabb> prim_bounds_;
  std::vector<int> order_;
  std::vector<Node> nodes_;
  bool built_ = false;
};

}  // namespace superodom::sim
