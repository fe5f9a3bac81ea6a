// Simulated VLP-16 input for the LiDAR benchmarks (bm_lidar.cpp, bm_lidar_map.cpp) and the
// LiDAR memory test: sweeps from core/sim (ray-cast, per-point firing time, motion distortion)
// converted to the pipeline's ScanInput, and an IMU-like pose predictor built on the ground truth.
#pragma once

#include "core/sim/scenario.h"
#include "core/sim/sensors.h"
#include "lidar_odometry.h"
#include "scan_preprocessing.h"

#include <cmath>
#include <vector>

namespace superodom {
namespace lidar {
namespace simbench {

// Sweep message (sensor frame L, per-point offsets since the stamp) -> pipeline input.
inline ScanInput toScanInput(const Measurement& m) {
  ScanInput in;
  in.t = m.t;
  const size_t n = m.cloud.size();
  in.points.resize(n);
  for (size_t i = 0; i < n; ++i)
    in.points[i] = Vec3(m.cloud.xyz[3 * i], m.cloud.xyz[3 * i + 1], m.cloud.xyz[3 * i + 2]);
  in.time_offset = m.cloud.time_offset;
  return in;
}

inline Pose toPose(const Extrinsic& e) {
  Pose p;
  p.R = e.rotation.toRotationMatrix();
  p.t = e.translation;
  return p;
}

// Seconds since the run start (the simulator's trajectory time) of a host stamp [ns].
inline double simSeconds(sod_time_ns t) { return static_cast<double>(t - sim::kRunStartNs) * 1e-9; }

inline Pose truthPose(const sim::Trajectory& traj, double t_s) {
  const sim::TrajectoryState s = traj.evaluate(t_s);
  Pose p;
  p.R = s.R_W_B;
  p.t = s.p_W;
  return p;
}

// An IMU-odometry-like prediction: the truth times a small error that is constant within one
// 0.1 s sweep interval and changes between intervals (so the relative motion between two scans is
// wrong by ~1-3 cm / ~0.2 deg, as after 0.1 s of IMU dead reckoning, while the deskew within one
// sweep stays consistent). Covariance grows with time like a drifting odometry's.
inline bool predictFromTruth(const sim::Trajectory& traj, sod_time_ns t, PredictedPose* out) {
  const double ts = simSeconds(t);
  const double k = std::floor(ts * 10.0 + 1e-6);
  const Pose e = Pose::fromXyzRpy(0.02 * std::sin(1.3 * k), 0.015 * std::cos(0.7 * k),
                                  0.01 * std::sin(k), 0.001 * std::cos(1.1 * k),
                                  0.001 * std::sin(0.5 * k), 0.003 * std::sin(0.9 * k));
  out->T_W_B = truthPose(traj, ts) * e;
  out->covariance = Mat6::Identity() * (1e-4 + 0.01 * ts);
  out->covariance_valid = true;
  return true;
}

// One scan's map-frame points: the sweep deskewed with the exact per-point truth pose, then
// downsampled as the pipeline does (voxel 0.3 m, at most 6000 points). Used by the map
// benchmarks so that both map structures see exactly the same points.
inline std::vector<Vec3> truthRegisteredScan(const Measurement& m, const sim::Trajectory& traj,
                                             const Pose& T_B_L, double voxel_size = 0.3,
                                             size_t max_points = 6000) {
  const ScanInput in = toScanInput(m);
  std::vector<Vec3> world;
  world.reserve(in.points.size());
  const double t0 = simSeconds(in.t);
  // The firing times of one column are 2.3 us apart: evaluate the truth once per distinct offset.
  int64_t last_off = -1;
  Pose T_W_L;
  for (size_t i = 0; i < in.points.size(); ++i) {
    const double r = in.points[i].norm();
    if (!(r >= 1.0 && r <= 100.0)) continue;  // the pipeline's default range filter
    if (in.time_offset[i] != last_off) {
      last_off = in.time_offset[i];
      T_W_L = truthPose(traj, t0 + 1e-9 * static_cast<double>(last_off)) * T_B_L;
    }
    world.push_back(T_W_L * in.points[i]);
  }
  return voxelDownsample(world, voxel_size, max_points);
}

}  // namespace simbench
}  // namespace lidar
}  // namespace superodom
