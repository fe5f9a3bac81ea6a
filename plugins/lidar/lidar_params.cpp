#include "lidar_params.h"

#include <nlohmann/json.hpp>

#include <limits>
#include <set>
#include <stdexcept>

namespace superodom {
namespace lidar {

namespace {

using nlohmann::json;

// A small validating reader: "<path>: <problem>" messages, unknown keys are errors.
class Reader {
 public:
  Reader(const json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) fail(path_, "expected an object, got " + std::string(j_.type_name()));
  }

  void number(const char* key, double& out, double lo, double hi, bool lo_open = false) {
    used_.insert(key);
    if (!j_.contains(key)) return;
    const json& v = j_.at(key);
    if (!v.is_number()) fail(at(key), "expected a number, got " + std::string(v.type_name()));
    const double d = v.get<double>();
    if (!(lo_open ? d > lo : d >= lo) || !(d <= hi))
      fail(at(key), "expected a value in " + std::string(lo_open ? "(" : "[") + std::to_string(lo) +
                        ", " + std::to_string(hi) + "], got " + v.dump());
    out = d;
  }
  template <class Int>
  void integer(const char* key, Int& out, long long lo, long long hi) {
    used_.insert(key);
    if (!j_.contains(key)) return;
    const json& v = j_.at(key);
    if (!v.is_number_integer() && !v.is_number_unsigned())
      fail(at(key), "expected an integer, got " + v.dump());
    const long long i = v.get<long long>();
    if (i < lo || i > hi)
      fail(at(key), "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                        "], got " + v.dump());
    out = static_cast<Int>(i);
  }
  void boolean(const char* key, bool& out) {
    used_.insert(key);
    if (!j_.contains(key)) return;
    if (!j_.at(key).is_boolean()) fail(at(key), "expected a boolean, got " + j_.at(key).dump());
    out = j_.at(key).get<bool>();
  }
  void string(const char* key, std::string& out) {
    used_.insert(key);
    if (!j_.contains(key)) return;
    if (!j_.at(key).is_string()) fail(at(key), "expected a string, got " + j_.at(key).dump());
    out = j_.at(key).get<std::string>();
  }
  void vec3(const char* key, Vec3& out) {
    used_.insert(key);
    if (!j_.contains(key)) return;
    const json& v = j_.at(key);
    if (!v.is_array() || v.size() != 3)
      fail(at(key), "expected an array of 3 numbers, got " + v.dump());
    for (int i = 0; i < 3; ++i) {
      if (!v[i].is_number()) fail(at(key) + "/" + std::to_string(i), "expected a number");
      out(i) = v[i].get<double>();
    }
  }
  Reader object(const char* key) {
    used_.insert(key);
    static const json kEmpty = json::object();
    return Reader(j_.contains(key) ? j_.at(key) : kEmpty, at(key));
  }
  void finish() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!used_.count(it.key()) && it.key().rfind("//", 0) != 0) fail(at(it.key()), "unknown key");
  }

 private:
  std::string at(const std::string& key) const { return path_ + "/" + key; }
  [[noreturn]] static void fail(const std::string& path, const std::string& problem) {
    throw std::invalid_argument(path + ": " + problem);
  }
  const json& j_;
  std::string path_;
  std::set<std::string> used_;
};

constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

LidarParams parseLidarParams(const std::string& json_text) {
  json j;
  try {
    j = json::parse(json_text.empty() ? std::string("{}") : json_text);
  } catch (const json::parse_error& e) {
    throw std::invalid_argument(std::string("params: malformed JSON: ") + e.what());
  }
  LidarParams p;
  Reader r(j, "params");
  r.string("sensor", p.sensor);
  r.number("min_range", p.min_range, 0.0, kInf);
  r.number("max_range", p.max_range, 0.0, kInf, true);
  r.vec3("body_box_min", p.body_box_min);
  r.vec3("body_box_max", p.body_box_max);
  r.number("voxel_size", p.voxel_size, 0.0, kInf, true);
  r.integer("max_points", p.max_points, 100, 10000000);
  r.boolean("deskew", p.deskew);
  r.number("deskew_sample_interval", p.deskew_sample_interval, 1e-4, 1.0);
  r.number("map_radius", p.map_radius, 0.0, kInf, true);
  r.number("prior_min_sigma_translation", p.prior_min_sigma_translation, 0.0, kInf, true);
  r.number("prior_min_sigma_rotation", p.prior_min_sigma_rotation, 0.0, kInf, true);
  r.number("prior_default_sigma_translation", p.prior_default_sigma_translation, 0.0, kInf, true);
  r.number("prior_default_sigma_rotation", p.prior_default_sigma_rotation, 0.0, kInf, true);
  r.string("map_output_pcd", p.map_output_pcd);
  {
    Reader f = r.object("features");
    f.integer("k", p.features.k, 3, 100);
    f.number("radius", p.features.radius, 0.0, kInf, true);
    f.integer("min_neighbors", p.features.min_neighbors, 3, 100);
    f.finish();
  }
  {
    Reader i = r.object("icp");
    i.integer("max_iterations", p.icp.max_iterations, 1, 1000);
    i.integer("max_solver_iterations", p.icp.max_solver_iterations, 1, 1000);
    i.number("max_correspondence_distance", p.icp.max_correspondence_distance, 0.0, kInf, true);
    i.integer("map_neighbors", p.icp.map_neighbors, 3, 100);
    i.number("point_sigma", p.icp.point_sigma, 0.0, kInf, true);
    i.number("robust_scale", p.icp.robust_scale, 0.0, kInf, true);
    i.number("d_max", p.icp.d_max, 0.0, kInf, true);
    i.number("sigma_3d_max", p.icp.sigma_3d_max, 0.0, 1.0, true);
    i.number("min_weight", p.icp.min_weight, 0.0, 1.0);
    i.number("convergence_translation", p.icp.convergence_translation, 0.0, kInf, true);
    i.number("convergence_rotation", p.icp.convergence_rotation, 0.0, kInf, true);
    i.integer("min_correspondences", p.icp.min_correspondences, 6, 1000000);
    i.number("min_residual_sigma", p.icp.min_residual_sigma, 0.0, kInf, true);
    i.boolean("use_point", p.icp.use_point);
    i.boolean("use_line", p.icp.use_line);
    i.boolean("use_plane", p.icp.use_plane);
    i.finish();
  }
  {
    Reader m = r.object("map");
    m.number("voxel_size", p.map.voxel_size, 0.0, kInf, true);
    m.number("min_point_spacing", p.map.min_point_spacing, 0.0, kInf);
    m.integer("max_points_per_voxel", p.map.max_points_per_voxel, 1, 100000000);
    m.integer("leaf_capacity", p.map.leaf_capacity, 1, 100000);
    m.number("min_leaf_size", p.map.min_leaf_size, 0.0, kInf, true);
    m.finish();
  }
  {
    Reader d = r.object("degeneracy");
    d.number("min_eigenvalue", p.degeneracy.min_eigenvalue, 0.0, kInf, true);
    d.number("degenerate_variance", p.degeneracy.degenerate_variance, 0.0, kInf, true);
    d.finish();
  }
  r.finish();
  if (p.min_range >= p.max_range)
    throw std::invalid_argument("params/min_range: must be below max_range (" +
                                std::to_string(p.min_range) + " >= " + std::to_string(p.max_range) +
                                ")");
  if (p.features.min_neighbors > p.features.k)
    throw std::invalid_argument("params/features/min_neighbors: must not exceed features/k");
  return p;
}

}  // namespace lidar
}  // namespace superodom
