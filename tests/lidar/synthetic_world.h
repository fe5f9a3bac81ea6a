// A synthetic world for the LiDAR tests and benchmarks: a hall with pillars seen by a 16-ring
// spinning LiDAR (VLP-16-like, +-15 deg, 10 Hz) on a body moving along a known trajectory.
#pragma once

#include "se3.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace superodom {
namespace lidar {
namespace synthetic {

inline constexpr int64_t kNsPerS = 1000000000;

// The world: a 30 x 20 x 6 m hall with pillars and a ramp-like box (non-degenerate). ----
struct Box {
  Vec3 lo, hi;
};
struct World {
  Box hall;  // the robot is inside this box
  std::vector<Box> obstacles;
};
inline const World kHallWorld{{{-15, -10, -1.0}, {15, 10, 5.0}},
                              {{{3, 2, -1}, {4, 3, 5}},
                               {{-6, -4, -1}, {-5, -3, 5}},
                               {{8, -7, -1}, {10, -5, 1.5}},
                               {{-10, 5, -1}, {-8, 8, 2.5}},
                               {{0, -9, -1}, {1, -8, 3}}}};
// A 3 m wide, 3.5 m high corridor along x whose only end wall is at x = 7.5 m: with a 9 m range
// limit it is invisible (degenerate along x) until the body is within reach of it.
inline const World kCorridorWorld{{{-60, -1.5, -1.0}, {7.5, 1.5, 2.5}}, {}};

// Distance along unit ray (o, d) to the first surface [m], or -1.
inline double castRay(const Vec3& o, const Vec3& d, const World& w = kHallWorld) {
  const Box& hall = w.hall;
  double best = 1e9;
  // Inside the hall: the exit distance.
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d(a)) < 1e-12) continue;
    const double t = ((d(a) > 0 ? hall.hi(a) : hall.lo(a)) - o(a)) / d(a);
    if (t > 0) best = std::min(best, t);
  }
  for (const auto& b : w.obstacles) {  // slab test, entering distance
    double t0 = 0, t1 = 1e9;
    bool hit = true;
    for (int a = 0; a < 3 && hit; ++a) {
      if (std::abs(d(a)) < 1e-12) {
        hit = o(a) >= b.lo(a) && o(a) <= b.hi(a);
        continue;
      }
      double ta = (b.lo(a) - o(a)) / d(a), tb = (b.hi(a) - o(a)) / d(a);
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      hit = t0 <= t1;
    }
    if (hit && t0 > 0) best = std::min(best, t0);
  }
  return best < 1e8 ? best : -1;
}

// ---- The true motion: planar arc with a gentle bump, T_W_B(t). ----
inline Pose truePose(double t) {
  const double yaw = 0.3 * t;  // [rad]
  return Pose::fromXyzRpy(1.0 * t - 2.0, 0.4 * std::sin(0.8 * t), 0.05 * std::sin(2.0 * t),
                          0.02 * std::sin(1.5 * t), 0.01 * t, yaw);
}
// The IMU-like prediction is off by a few cm / tenths of a degree, by an error that changes
// from one sweep interval [0.1 k, 0.1 (k+1)) s to the next (so the relative prediction between
// scans is wrong by up to ~7 cm, while the deskew within one sweep stays exact).
inline Pose predictedPose(double t) {
  const double k = std::floor(t * 10.0 + 1e-9);
  const Pose e = Pose::fromXyzRpy(0.04 * std::sin(1.3 * k), 0.03 * std::cos(0.7 * k),
                                  0.01 * std::sin(k), 0.0, 0.0, 0.005 * std::sin(0.9 * k));
  return truePose(t) * e;
}

inline const Pose kT_B_L = Pose::fromXyzRpy(0.15, -0.05, 0.30, 0.0, 0.05, 0.4);

// A 16-ring sweep over 100 ms starting at t_start; points in L at their own time.
struct Sweep {
  std::vector<float> xyz;
  std::vector<int64_t> offset;
  std::vector<uint16_t> ring;
};
inline Sweep makeSweep(int64_t t_ns, double az_step_deg, const World& world = kHallWorld) {
  Sweep s;
  const int cols = static_cast<int>(360.0 / az_step_deg);
  for (int c = 0; c < cols; ++c) {
    const double frac = static_cast<double>(c) / cols;
    const int64_t off = static_cast<int64_t>(frac * 0.1 * kNsPerS);
    const Pose T_W_L = truePose(static_cast<double>(t_ns + off) / kNsPerS) * kT_B_L;
    const double az = frac * 2 * M_PI;
    for (int r = 0; r < 16; ++r) {
      const double el = (-15.0 + 2.0 * r) * M_PI / 180.0;
      const Vec3 d_L(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      const double range = castRay(T_W_L.t, T_W_L.R * d_L, world);
      if (range < 0 || range > 100) continue;
      const Vec3 p = range * d_L;
      s.xyz.insert(s.xyz.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()),
                                 static_cast<float>(p.z())});
      s.offset.push_back(off);
      s.ring.push_back(static_cast<uint16_t>(r));
    }
  }
  return s;
}

}  // namespace synthetic
}  // namespace lidar
}  // namespace superodom
