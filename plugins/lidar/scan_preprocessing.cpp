#include "scan_preprocessing.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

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
  // A fine grid of poses (step <= kDeskewGridNs) geodesically interpolated between the IMU
  // samples; every point then blends the two grid poses around its firing time linearly, entry
  // by entry. Over one grid step the rotation turns by theta = omega * 0.25 ms (< 1e-3 rad even
  // at 4 rad/s), and the linear blend departs from the geodesic by < theta^2 / 8 (< 1.3e-7 rad,
  // 13 um at 100 m), far below the range noise, while it costs one multiply-add per matrix entry
  // instead of a Log and an Exp per point (a VLP-16 sweep has ~28k points).
  constexpr int64_t kDeskewGridNs = 250000;
  const int64_t span = t1 - t0;
  const int64_t cells = std::max<int64_t>(1, (span + kDeskewGridNs - 1) / kDeskewGridNs);
  const double step = static_cast<double>(span) / static_cast<double>(cells);
  std::vector<Pose> grid(static_cast<size_t>(cells) + 1);
  for (int64_t g = 0; g <= cells; ++g) {
    const int64_t t = t0 + static_cast<int64_t>(std::llround(step * static_cast<double>(g)));
    size_t k = span > 0 ? static_cast<size_t>((t - t0) / sample_interval_ns) : 0;
    k = std::min(k, samples.size() - 1);
    if (k + 1 >= samples.size()) {
      grid[g] = samples.back();
    } else {
      const double s =
          static_cast<double>(t - times[k]) / static_cast<double>(times[k + 1] - times[k]);
      grid[g] = interpolate(samples[k], samples[k + 1], std::clamp(s, 0.0, 1.0));
    }
  }
  const double inv_step = span > 0 ? 1.0 / step : 0.0;
  for (size_t i = 0; i < points_L.size(); ++i) {
    const double u = static_cast<double>(time_offset_ns[i] - *mn) * inv_step;
    const int64_t g = std::clamp<int64_t>(static_cast<int64_t>(u), 0, cells - 1);
    const double a = std::clamp(u - static_cast<double>(g), 0.0, 1.0);
    const Pose& A = grid[g];
    const Pose& B = grid[g + 1];
    const Vec3& p = points_L[i];
    points_L[i] = (1.0 - a) * (A.R * p + A.t) + a * (B.R * p + B.t);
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
  // One measured point per voxel (the first), not the centroid: a centroid of a voxel that
  // straddles an edge or corner lies off every surface, and because the grid moves with the
  // sensor that offset moves with it and biases the motion estimate toward zero.
  // Open-addressing hash set of voxel keys (linear probing, load <= 1/2): one flat allocation
  // instead of a node per voxel.
  size_t capacity = 16;
  while (capacity < 2 * points.size()) capacity <<= 1;
  const size_t mask = capacity - 1;
  std::vector<std::array<int64_t, 3>> keys;
  keys.reserve(points.size());
  std::vector<int32_t> slots(capacity, -1);  // index into keys / kept
  std::vector<Vec3> kept;
  kept.reserve(points.size());
  const double inv = 1.0 / voxel_size;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    const std::array<int64_t, 3> k = {static_cast<int64_t>(std::floor(p.x() * inv)),
                                      static_cast<int64_t>(std::floor(p.y() * inv)),
                                      static_cast<int64_t>(std::floor(p.z() * inv))};
    // Primes of Teschner et al. 2003 ("Optimized Spatial Hashing").
    size_t h = (static_cast<size_t>(k[0]) * 73856093ULL) ^
               (static_cast<size_t>(k[1]) * 19349669ULL) ^
               (static_cast<size_t>(k[2]) * 83492791ULL);
    h ^= h >> 29;  // spread the product's high bits into the masked low ones
    for (size_t slot = h & mask;; slot = (slot + 1) & mask) {
      const int32_t idx = slots[slot];
      if (idx < 0) {
        slots[slot] = static_cast<int32_t>(kept.size());
        keys.push_back(k);
        kept.push_back(p);
        break;
      }
      const auto& o = keys[idx];
      if (o[0] == k[0] && o[1] == k[1] && o[2] == k[2]) break;
    }
  }
  if (max_points == 0 || kept.size() <= max_points) return kept;
  return evenSubset(kept, max_points);
}

std::vector<Vec3> evenSubset(const std::vector<Vec3>& points, size_t max_points) {
  if (max_points == 0 || points.size() <= max_points) return points;
  std::vector<Vec3> out;
  out.reserve(max_points);
  const double stride = static_cast<double>(points.size()) / static_cast<double>(max_points);
  for (size_t i = 0; i < max_points; ++i) out.push_back(points[static_cast<size_t>(i * stride)]);
  return out;
}

}  // namespace lidar
}  // namespace superodom
