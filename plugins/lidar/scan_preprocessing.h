// Scan preprocessing: motion deskew, range and self-body filters, voxel-grid downsampling to a
// bounded number of points (Super Odometry sec. IV-B-a: "downsampled to a fixed number").
#pragma once

#include "se3.h"

#include <superodom/plugin_abi.h>

#include <cstdint>
#include <functional>
#include <vector>

namespace superodom {
namespace lidar {

// T_W_B at time t from the IMU odometry (bias-corrected prediction); false if unavailable.
using BodyPoseAt = std::function<bool(sod_time_ns t, Pose* T_W_B)>;

// Moves every point p_L(t_i) (measured at t_ref + time_offset[i]) into the LiDAR frame at t_ref:
//   p_L(ref) = T_B_L^-1 * T_W_B(ref)^-1 * T_W_B(t_i) * T_B_L * p_L(t_i).
// T_W_B is asked for at t_ref, the first and last point times and every sample_interval between;
// poses are interpolated between the bracketing samples (linear in t, geodesic in R) on a grid of
// <= 0.25 ms and blended linearly per point (error < 1e-7 rad; see the .cpp).
// Returns false (points untouched) when the predictor cannot answer for some sample.
bool deskewScan(std::vector<Vec3>& points_L, const std::vector<int64_t>& time_offset_ns,
                sod_time_ns t_ref, const Pose& T_B_L, const BodyPoseAt& T_W_B_at,
                int64_t sample_interval_ns);

// Keeps points with min_range <= |p_L| <= max_range [m] (and drops non-finite points); `keep`
// receives the surviving input indices when not null.
std::vector<Vec3> rangeFilter(const std::vector<Vec3>& points_L, double min_range, double max_range,
                              std::vector<size_t>* keep = nullptr);
// The same filter for a cloud with per-point times: `kept_offsets` receives the survivors' time
// offsets (one pass, no index list). Throws std::invalid_argument if the sizes differ.
std::vector<Vec3> rangeFilter(const std::vector<Vec3>& points_L,
                              const std::vector<int64_t>& time_offset_ns, double min_range,
                              double max_range, std::vector<int64_t>* kept_offsets);

// Drops points inside the axis-aligned box [box_min, box_max] of the body frame B (the robot or
// the operator carrying the sensor). An empty box (any min >= max) keeps everything. `keep`
// receives the surviving input indices when not null.
std::vector<Vec3> bodyBoxFilter(const std::vector<Vec3>& points_L, const Pose& T_B_L,
                                const Vec3& box_min_B, const Vec3& box_max_B,
                                std::vector<size_t>* keep = nullptr);

// Voxel-grid downsampling: the first point of every occupied voxel of edge `voxel_size` [m], in
// order of first occurrence (deterministic); then, if more than max_points remain, an even stride
// keeps max_points of them. `kept` receives the input index of every returned point when not
// null (e.g. to look up the kept points' firing times).
std::vector<Vec3> voxelDownsample(const std::vector<Vec3>& points, double voxel_size,
                                  size_t max_points, std::vector<size_t>* kept = nullptr);

// At most max_points of `points` at an even stride, in order (all of them when max_points is 0
// or not exceeded).
std::vector<Vec3> evenSubset(const std::vector<Vec3>& points, size_t max_points);

}  // namespace lidar
}  // namespace superodom
