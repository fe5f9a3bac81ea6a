#include "scan_preprocessing.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <unordered_map>

namespace superodom {
namespace lidar {

bool deskewScan(std::vector<Vec3>& points_L, const std::vector<int64_t>& time_offset_ns,
                sod_time_ns t_ref, const Pose& T_B_L, const BodyPoseAt& T_W_B_at,
                int64_t sample_interval_ns) {
  if (time_offset_ns.size() != points_L.size())
    throw std::invalid_argument("deskewScan: " + std::to_string(time_offset_ns.size()) +
                                " time offsets for " + std::to_string(points_L.size()) + " points");
  if (sample_interval_ns <= 0)
    throw std::invalid_argument("deskewScan: sample_interval_ns must be > 0");
  if (points_L.empty()) return true;
  const auto [mn, mx] = std::minmax_element(time_offset_ns.begin(), time_offset_ns.end());
  const int64_t t0 = t_ref + *mn, t1 = t_ref + *mx;
  std::vector<sod_time_ns> times;
  for (int64_t t = t0; t < t1; t += sample_interval_ns) times.push_back(t);
  times.push_back(t1);
  Pose T_W_Bref;
  if (!T_W_B_at(t_ref, &T_W_Bref)) return false;
  // T_Lref_L(t) = T_L_B * T_W_Bref^-1 * T_W_B(t) * T_B_L at every sample time.
  const Pose T_L_B = T_B_L.inverse();
  const Pose T_Lref_W = T_L_B * T_W_Bref.inverse();
  std::vector<Pose> samples(times.size());
  for (size_t i = 0; i < times.size(); ++i) {
    Pose T_W_B;
    if (!T_W_B_at(times[i], &T_W_B)) return false;
    samples[i] = T_Lref_W * T_W_B * T_B_L;
  }
  for (size_t i = 0; i < points_L.size(); ++i) {
    const int64_t t = t_ref + time_offset_ns[i];
    size_t k = static_cast<size_t>((t - t0) / sample_interval_ns);
    k = std::min(k, samples.size() - 1);
    Pose T;
    if (k + 1 >= samples.size()) {
      T = samples.back();
    } else {
      const double s =
          static_cast<double>(t - times[k]) / static_cast<double>(times[k + 1] - times[k]);
      T = interpolate(samples[k], samples[k + 1], std::clamp(s, 0.0, 1.0));
    }
    points_L[i] = T * points_L[i];
  }
  return true;
}

std::vector<Vec3> rangeFilter(const std::vector<Vec3>& points_L, double min_range, double max_range,
                              std::vector<size_t>* keep) {
  std::vector<Vec3> out;
  out.reserve(points_L.size());
  if (keep) keep->clear();
  const double lo2 = min_range * min_range, hi2 = max_range * max_range;
  for (size_t i = 0; i < points_L.size(); ++i) {
    const Vec3& p = points_L[i];
    if (!p.allFinite()) continue;
    const double r2 = p.squaredNorm();
    if (r2 < lo2 || r2 > hi2) continue;
    out.push_back(p);
    if (keep) keep->push_back(i);
  }
  return out;
}

std::vector<Vec3> bodyBoxFilter(const std::vector<Vec3>& points_L, const Pose& T_B_L,
                                const Vec3& box_min_B, const Vec3& box_max_B) {
  if (!(box_min_B.array() < box_max_B.array()).all()) return points_L;
  std::vector<Vec3> out;
  out.reserve(points_L.size());
  for (const auto& p : points_L) {
    const Vec3 pb = T_B_L * p;
    const bool inside =
        (pb.array() >= box_min_B.array()).all() && (pb.array() <= box_max_B.array()).all();
    if (!inside) out.push_back(p);
  }
  return out;
}

std::vector<Vec3> voxelDownsample(const std::vector<Vec3>& points, double voxel_size,
                                  size_t max_points) {
  if (!(voxel_size > 0.0))
    throw std::invalid_argument("voxelDownsample: voxel_size must be > 0, got " +
                                std::to_string(voxel_size));
  struct KeyHash {
    size_t operator()(const std::array<int64_t, 3>& k) const {
      return static_cast<size_t>(k[0] * 73856093LL) ^ static_cast<size_t>(k[1] * 19349669LL) ^
             static_cast<size_t>(k[2] * 83492791LL);
    }
  };
  // One measured point per voxel (the first), not the centroid: a centroid of a voxel that
  // straddles an edge or corner lies off every surface, and because the grid moves with the
  // sensor that offset moves with it and biases the motion estimate toward zero.
  std::unordered_map<std::array<int64_t, 3>, size_t, KeyHash> index;
  index.reserve(points.size());
  std::vector<Vec3> kept;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    const std::array<int64_t, 3> k = {static_cast<int64_t>(std::floor(p.x() / voxel_size)),
                                      static_cast<int64_t>(std::floor(p.y() / voxel_size)),
                                      static_cast<int64_t>(std::floor(p.z() / voxel_size))};
    if (index.emplace(k, kept.size()).second) kept.push_back(p);
  }
  if (max_points == 0 || kept.size() <= max_points) return kept;
  std::vector<Vec3> out;
  out.reserve(max_points);
  const double stride = static_cast<double>(kept.size()) / static_cast<double>(max_points);
  for (size_t i = 0; i < max_points; ++i) out.push_back(kept[static_cast<size_t>(i * stride)]);
  return out;
}

}  // namespace lidar
}  // namespace superodom
