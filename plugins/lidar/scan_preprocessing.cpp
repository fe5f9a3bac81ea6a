#include "scan_preprocessing.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <stdexcept>
#include <string>

namespace superodom {
namespace lidar {

namespace {

// floor(x) as an integer without the libm call (the baseline x86-64 target has no SSE4.1 round
// instruction, and a sweep needs ~85k of these); identical to std::floor for |x| < 2^52, and
// falls back to it (saturated to the int64 range) beyond.
inline int64_t floorIndex(double x) {
  if (std::abs(x) < 4503599627370496.0) {  // 2^52: the truncation below is exact
    const int64_t i = static_cast<int64_t>(x);
    return i - (static_cast<double>(i) > x ? 1 : 0);
  }
  return static_cast<int64_t>(std::clamp(std::floor(x), -9.2e18, 9.2e18));
}

}  // namespace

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

namespace {
// At most max_points of `items` at an even stride, in order (see evenSubset).
template <typename T>
std::vector<T> evenSubsetOf(const std::vector<T>& items, size_t max_points) {
  if (max_points == 0 || items.size() <= max_points) return items;
  std::vector<T> out;
  out.reserve(max_points);
  const double stride = static_cast<double>(items.size()) / static_cast<double>(max_points);
  for (size_t i = 0; i < max_points; ++i) out.push_back(items[static_cast<size_t>(i * stride)]);
  return out;
}

// Finite points with min_range <= |p| <= max_range, in order; on_keep(i) for each kept index.
template <typename OnKeep>
std::vector<Vec3> rangeFilterImpl(const std::vector<Vec3>& points_L, double min_range,
                                  double max_range, OnKeep on_keep) {
  std::vector<Vec3> out;
  out.reserve(points_L.size());
  const double lo2 = min_range * min_range, hi2 = max_range * max_range;
  for (size_t i = 0; i < points_L.size(); ++i) {
    const Vec3& p = points_L[i];
    if (!p.allFinite()) continue;
    const double r2 = p.squaredNorm();
    if (r2 < lo2 || r2 > hi2) continue;
    out.push_back(p);
    on_keep(i);
  }
  return out;
}
}  // namespace

std::vector<Vec3> rangeFilter(const std::vector<Vec3>& points_L, double min_range, double max_range,
                              std::vector<size_t>* keep) {
  if (keep) keep->clear();
  return rangeFilterImpl(points_L, min_range, max_range, [&](size_t i) {
    if (keep) keep->push_back(i);
  });
}

std::vector<Vec3> rangeFilter(const std::vector<Vec3>& points_L,
                              const std::vector<int64_t>& time_offset_ns, double min_range,
                              double max_range, std::vector<int64_t>* kept_offsets) {
  if (time_offset_ns.size() != points_L.size())
    throw std::invalid_argument("rangeFilter: " + std::to_string(time_offset_ns.size()) +
                                " time offsets for " + std::to_string(points_L.size()) + " points");
  kept_offsets->clear();
  kept_offsets->reserve(points_L.size());
  return rangeFilterImpl(points_L, min_range, max_range,
                         [&](size_t i) { kept_offsets->push_back(time_offset_ns[i]); });
}

std::vector<Vec3> bodyBoxFilter(const std::vector<Vec3>& points_L, const Pose& T_B_L,
                                const Vec3& box_min_B, const Vec3& box_max_B,
                                std::vector<size_t>* keep) {
  const bool empty_box = !(box_min_B.array() < box_max_B.array()).all();
  if (keep) {
    keep->clear();
    keep->reserve(points_L.size());
  }
  std::vector<Vec3> out;
  out.reserve(points_L.size());
  for (size_t i = 0; i < points_L.size(); ++i) {
    const Vec3& p = points_L[i];
    if (!empty_box) {
      const Vec3 pb = T_B_L * p;
      const bool inside =
          (pb.array() >= box_min_B.array()).all() && (pb.array() <= box_max_B.array()).all();
      if (inside) continue;
    }
    out.push_back(p);
    if (keep) keep->push_back(i);
  }
  return out;
}

std::vector<Vec3> voxelDownsample(const std::vector<Vec3>& points, double voxel_size,
                                  size_t max_points, std::vector<size_t>* kept_index) {
  if (!(voxel_size > 0.0))
    throw std::invalid_argument("voxelDownsample: voxel_size must be > 0, got " +
                                std::to_string(voxel_size));
  // One measured point per voxel (the first), not the centroid: a centroid of a voxel that
  // straddles an edge or corner lies off every surface, and because the grid moves with the
  // sensor that offset moves with it and biases the motion estimate toward zero.
  // Open-addressing hash set of voxel keys (linear probing, load <= 1/2): each slot is the key
  // itself, the three indices biased and packed in 21 bits each (0 = empty slot), so a lookup
  // touches one 8-byte slot. The table is a per-thread scratch buffer that is only cleared
  // between sweeps: a fresh table per sweep costs a page fault per 4 KiB, which on the
  // development VM was most of the downsampling's time. It starts small and doubles (a sweep of
  // ~28k points occupies ~8k voxels of 0.3 m). Indices beyond the packed range (points more than
  // ~2^20 voxels from the origin) go to an ordered set instead.
  constexpr int64_t kPackLimit = (int64_t{1} << 20) - 1;
  thread_local std::vector<uint64_t> slots;
  int bits = 12;
  while ((size_t{1} << bits) < 2 * std::min<size_t>(points.size(), 8192)) ++bits;
  slots.assign(size_t{1} << bits, 0);
  // Fibonacci hashing (the top bits of the product with 2^64 / golden ratio) spreads
  // neighbouring voxels over the table, which keeps the probe sequences short.
  auto slotOf = [&bits](uint64_t key) {
    return static_cast<size_t>((key * 0x9E3779B97F4A7C15ULL) >> (64 - bits));
  };
  size_t occupied = 0;
  auto grow = [&] {
    std::vector<uint64_t> old(2 * slots.size(), 0);
    old.swap(slots);
    ++bits;
    const size_t m = slots.size() - 1;
    for (const uint64_t key : old) {
      if (key == 0) continue;
      size_t i = slotOf(key);
      while (slots[i] != 0) i = (i + 1) & m;
      slots[i] = key;
    }
  };
  std::set<std::array<int64_t, 3>> far_keys;
  std::vector<Vec3> kept;
  kept.reserve(std::min<size_t>(points.size(), 8192));
  if (kept_index) kept_index->clear();  // input index of kept[j]
  const double inv = 1.0 / voxel_size;
  // The keys of the last kRecent points (0 = none; a packed key is never 0). A spinning LiDAR
  // delivers its points column by column (VLP-16: 16 lasers per firing), so a point usually
  // shares its voxel with the same laser's point one column earlier (kRecent points back), or
  // with the point just before it: such a key is already in the set and needs no probe.
  constexpr size_t kRecent = 16;
  uint64_t recent[kRecent] = {};
  size_t n_seen = 0;
  for (size_t pi = 0; pi < points.size(); ++pi) {
    const Vec3& p = points[pi];
    if (!p.allFinite()) continue;
    const int64_t k[3] = {floorIndex(p.x() * inv), floorIndex(p.y() * inv),
                          floorIndex(p.z() * inv)};
    uint64_t& back = recent[n_seen % kRecent];  // the key of the point kRecent back
    const uint64_t previous = recent[(n_seen + kRecent - 1) % kRecent];
    ++n_seen;
    if (std::abs(k[0]) >= kPackLimit || std::abs(k[1]) >= kPackLimit ||
        std::abs(k[2]) >= kPackLimit) {
      back = 0;
      if (far_keys.insert({k[0], k[1], k[2]}).second) {
        kept.push_back(p);
        if (kept_index) kept_index->push_back(pi);
      }
      continue;
    }
    const uint64_t key = (static_cast<uint64_t>(k[0] + kPackLimit + 1) << 42) |
                         (static_cast<uint64_t>(k[1] + kPackLimit + 1) << 21) |
                         static_cast<uint64_t>(k[2] + kPackLimit + 1);
    const bool seen = key == back || key == previous;
    back = key;
    if (seen) continue;
    const size_t mask = slots.size() - 1;
    for (size_t slot = slotOf(key);; slot = (slot + 1) & mask) {
      if (slots[slot] == 0) {
        slots[slot] = key;
        kept.push_back(p);
        if (kept_index) kept_index->push_back(pi);
        if (2 * ++occupied > slots.size()) grow();
        break;
      }
      if (slots[slot] == key) break;
    }
  }
  if (max_points == 0 || kept.size() <= max_points) return kept;
  if (kept_index) *kept_index = evenSubsetOf(*kept_index, max_points);
  return evenSubset(kept, max_points);
}

std::vector<Vec3> evenSubset(const std::vector<Vec3>& points, size_t max_points) {
  return evenSubsetOf(points, max_points);
}

}  // namespace lidar
}  // namespace superodom
