#include "lidar_params.h"

#include <superodom/json_params.hpp>

#include <array>

#include <limits>
#include <set>
#include <stdexcept>

namespace superodom {
namespace lidar {

namespace {

namespace jp = superodom::json_params;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Wrappers keeping each line short: optional keys with the struct's default.
void number(jp::Reader& r, const char* key, double& out, jp::Range range) {
  out = r.get<double>(key, out, range);
}
template <class Int>
void integer(jp::Reader& r, const char* key, Int& out, double lo, double hi) {
  out = r.get<Int>(key, out, jp::Range{lo, hi});
}
void boolean(jp::Reader& r, const char* key, bool& out) { out = r.get<bool>(key, out); }
void vec3(jp::Reader& r, const char* key, Vec3& out) {
  const auto a = r.get<std::array<double, 3>>(key, {out.x(), out.y(), out.z()});
  out = Vec3(a[0], a[1], a[2]);
}
const jp::Range kPositive = jp::Range::greaterThan(0.0);
const jp::Range kNonNegative = jp::Range::atLeast(0.0);

}  // namespace

LidarParams parseLidarParams(const std::string& json_text) {
  const nlohmann::json j = jp::parse(json_text.empty() ? std::string("{}") : json_text, "params");
  LidarParams p;
  jp::Reader r(j, "params");
  p.sensor = r.get<std::string>("sensor", p.sensor);
  number(r, "min_range", p.min_range, kNonNegative);
  number(r, "max_range", p.max_range, kPositive);
  vec3(r, "body_box_min", p.body_box_min);
  vec3(r, "body_box_max", p.body_box_max);
  number(r, "voxel_size", p.voxel_size, kPositive);
  integer(r, "max_points", p.max_points, 100, 1e7);
  integer(r, "max_registration_points", p.max_registration_points, 100, 1e7);
  boolean(r, "deskew", p.deskew);
  number(r, "deskew_sample_interval", p.deskew_sample_interval, jp::Range{1e-4, 1.0});
  number(r, "map_radius", p.map_radius, kPositive);
  number(r, "residual_correlation", p.residual_correlation, jp::Range::atLeast(1.0));
  number(r, "bias_sigma_translation", p.bias_sigma_translation, kNonNegative);
  number(r, "bias_sigma_rotation", p.bias_sigma_rotation, kNonNegative);
  number(r, "prior_min_sigma_translation", p.prior_min_sigma_translation, kPositive);
  number(r, "prior_min_sigma_rotation", p.prior_min_sigma_rotation, kPositive);
  number(r, "prior_default_sigma_translation", p.prior_default_sigma_translation, kPositive);
  number(r, "prior_default_sigma_rotation", p.prior_default_sigma_rotation, kPositive);
  p.map_output_pcd = r.get<std::string>("map_output_pcd", p.map_output_pcd);
  number(r, "local_map_period_s", p.local_map_period_s, kNonNegative);
  number(r, "map_degenerate_variance", p.map_degenerate_variance, kPositive);
  {
    const std::string f = r.get<std::string>("factor", "relative_pose");
    if (f == "relative_pose")
      p.factor = LidarFactor::kRelativePose;
    else if (f == "map_pose")
      p.factor = LidarFactor::kMapPose;
    else
      throw jp::ParamError("params/factor",
                           "must be \"relative_pose\" or \"map_pose\", not \"" + f + "\"");
  }
  {
    const std::string m = r.get<std::string>("motion_prior", "host");
    if (m == "host")
      p.motion_prior = MotionPriorSource::kHost;
    else if (m == "engine")
      p.motion_prior = MotionPriorSource::kEngine;
    else
      throw jp::ParamError("params/motion_prior",
                           "must be \"host\" or \"engine\", not \"" + m + "\"");
  }
  number(r, "recovery_search_factor", p.recovery_search_factor, jp::Range::atLeast(1.0));
  {
    jp::Reader m = r.object("motion");
    number(m, "imu_acc_sigma", p.motion.imu_acc_sigma, kPositive);
    number(m, "cv_acc_sigma", p.motion.cv_acc_sigma, kPositive);
    number(m, "cv_gyro_sigma", p.motion.cv_gyro_sigma, kPositive);
    number(m, "initial_velocity_sigma", p.motion.initial_velocity_sigma, kPositive);
    m.finish();
  }
  {
    jp::Reader f = r.object("features");
    integer(f, "k", p.features.k, 3, 100);
    number(f, "radius", p.features.radius, kPositive);
    integer(f, "min_neighbors", p.features.min_neighbors, 3, 100);
    f.finish();
  }
  {
    jp::Reader i = r.object("icp");
    integer(i, "max_iterations", p.icp.max_iterations, 1, 1000);
    integer(i, "max_solver_iterations", p.icp.max_solver_iterations, 1, 1000);
    number(i, "max_correspondence_distance", p.icp.max_correspondence_distance, kPositive);
    integer(i, "map_neighbors", p.icp.map_neighbors, 3, 100);
    number(i, "point_sigma", p.icp.point_sigma, kPositive);
    number(i, "robust_scale", p.icp.robust_scale, kPositive);
    number(i, "d_max", p.icp.d_max, kPositive);
    number(i, "sigma_3d_max", p.icp.sigma_3d_max, jp::Range{0.0, 1.0, true, false});
    number(i, "min_weight", p.icp.min_weight, jp::Range{0.0, 1.0});
    number(i, "convergence_translation", p.icp.convergence_translation, kPositive);
    number(i, "convergence_rotation", p.icp.convergence_rotation, kPositive);
    number(i, "reassociation_translation", p.icp.reassociation_translation, kNonNegative);
    number(i, "reassociation_rotation", p.icp.reassociation_rotation, kNonNegative);
    integer(i, "min_correspondences", p.icp.min_correspondences, 6, 1e6);
    number(i, "min_residual_sigma", p.icp.min_residual_sigma, kPositive);
    boolean(i, "use_point", p.icp.use_point);
    boolean(i, "use_line", p.icp.use_line);
    boolean(i, "use_plane", p.icp.use_plane);
    number(i, "ring_arc_sin", p.icp.ring_arc_sin, jp::Range{0.0, 1.0});
    number(i, "ring_arc_radius", p.icp.ring_arc_radius, kPositive);
    i.finish();
  }
  {
    jp::Reader m = r.object("map");
    number(m, "voxel_size", p.map.voxel_size, kPositive);
    number(m, "min_point_spacing", p.map.min_point_spacing, kNonNegative);
    integer(m, "max_points_per_voxel", p.map.max_points_per_voxel, 1, 1e8);
    integer(m, "leaf_capacity", p.map.leaf_capacity, 1, 1e5);
    number(m, "min_leaf_size", p.map.min_leaf_size, kPositive);
    m.finish();
  }
  {
    jp::Reader d = r.object("degeneracy");
    number(d, "min_eigenvalue", p.degeneracy.min_eigenvalue, kPositive);
    number(d, "degenerate_variance", p.degeneracy.degenerate_variance, kPositive);
    d.finish();
  }
  r.finish();
  if (p.min_range >= p.max_range)
    throw jp::ParamError("params/min_range", "must be below max_range (" +
                                                 std::to_string(p.min_range) +
                                                 " >= " + std::to_string(p.max_range) + ")");
  if (p.features.min_neighbors > p.features.k)
    throw jp::ParamError("params/features/min_neighbors", "must not exceed features/k");
  return p;
}

}  // namespace lidar
}  // namespace superodom
