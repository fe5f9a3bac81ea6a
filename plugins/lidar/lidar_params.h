// Parameters of the LiDAR odometry plugin (documented in README.md, defaults for a
// VLP-16-class LiDAR at 10 Hz on a hand-held or ground robot).
#pragma once

#include "degeneracy.h"
#include "dynamic_octree_map.h"
#include "motion_model.h"
#include "multi_metric_icp.h"
#include "pca_features.h"
#include "se3.h"

#include <string>

namespace superodom {
namespace lidar {

// What the plugin emits per registered scan (README "Factor"):
// - kRelativePose: T_B0_B1 between consecutive scans (RELATIVE_POSE). Safe with any other
//   absolute sensor, but the core takes consecutive factors as independent, so the map's
//   bounded error (tilt in particular) becomes a random walk.
// - kMapPose: T_W_B from the scan-to-map registration (ABSOLUTE_POSE, M = W at the first scan),
//   as FAST-LIO-type filters use it: the tilt and the observable position stay bounded by the
//   map. The map's own drift is not in the covariance, so do not fuse it with another absolute
//   sensor (GNSS) over long runs.
enum class LidarFactor { kRelativePose, kMapPose };

// Where the scan matching's initial guess and prior come from (README "Motion prior"):
// - kHost: the host's IMU prediction (predict_state) and the growth of its covariance between
//   the scans; right when the host fuses the IMU (its velocity is estimated).
// - kEngine: the engine's own motion model (motion_model.h): the IMU delta (preintegrate) with
//   the velocity of its own registrations, constant velocity without the IMU. For a host whose
//   prediction is no better than that (IMU only deskews and seeds: sim_lidar_only).
enum class MotionPriorSource { kHost, kEngine };

struct LidarParams {
  std::string sensor;                // point-cloud sensor to use; "" = the first one seen
  double min_range = 1.0;            // [m] drops the operator / robot close to the sensor
  double max_range = 100.0;          // [m] VLP-16 nominal range
  Vec3 body_box_min = Vec3::Zero();  // self-body box in B [m]; empty (min >= max) = off
  Vec3 body_box_max = Vec3::Zero();
  double voxel_size = 0.3;   // scan downsampling [m]
  size_t max_points = 6000;  // bound after downsampling (all of them go into the map)
  // Bound on the points registered to the map (even stride over the downsampled ones): the cost
  // of the ICP and the PCA features is linear in it, and ~1200 well-spread points constrain
  // 6 DoF far beyond the scan-to-map bias (bias_sigma_*): over 10 seeds x 6 scenarios the ATE
  // with 1200 equals that with 1500 within the seed spread (plugins/lidar/README.md).
  size_t max_registration_points = 1200;
  bool deskew = true;
  double deskew_sample_interval = 0.01;  // [s] between IMU pose samples across a sweep
  PcaFeatureParams features;
  IcpParams icp;
  DynamicOctreeMapParams map;
  double map_radius = 150.0;  // [m] voxels farther from the sensor are dropped
  // Honest covariance of the relative pose (see README "Covariance"): the Hessian part
  // sigma_hat^2 N^-1 is multiplied by residual_correlation (neighbouring residuals share map
  // points, so m rows carry about m / residual_correlation independent ones), and the
  // scan-to-map bias that no residual statistic sees (ring sampling, map discretisation) is
  // added as an independent error of bias_sigma_translation [m] / bias_sigma_rotation [rad] per
  // factor, measured against the simulator's ground truth (tests/lidar/test_lidar_consistency).
  double residual_correlation = 2.0;
  double bias_sigma_translation = 0.0015;  // [m]
  double bias_sigma_rotation = 0.0005;     // [rad]
  DegeneracyParams degeneracy;
  // IMU prior: relative-motion covariance floors, and the fallback when the host's covariance
  // is missing or not positive-definite.
  double prior_min_sigma_translation = 0.02;        // [m]
  double prior_min_sigma_rotation = 0.005;          // [rad]
  double prior_default_sigma_translation = 0.2;     // [m]
  double prior_default_sigma_rotation = 0.05;       // [rad]
  std::string map_output_pcd;                       // write the map here at stop ("" = do not)
  // Products (ABI 1.2), built only when the host has a consumer: the deskewed, downsampled
  // sweep in B at its stamp ("registered_scan", every sweep) and the map's points in W
  // ("local_map", at most once per local_map_period_s of sweep time; 0 = never).
  double local_map_period_s = 1.0;  // [s]
  LidarFactor factor = LidarFactor::kRelativePose;  // "relative_pose" | "map_pose"
  MotionPriorSource motion_prior = MotionPriorSource::kHost;  // "host" | "engine"
  MotionModelParams motion;  // the engine's motion model (motion_prior "engine")
  // A registration with too few correspondences is tried once more from the same guess with the
  // map search radius (icp.max_correspondence_distance) times this; 1 = no retry.
  double recovery_search_factor = 3.0;
  // Variance of a map pose along a degenerate direction [m^2 or rad^2]. Larger than
  // degeneracy.degenerate_variance because absolute factors on one state pile up in the
  // window's marginalisation prior: 600 factors at 1e2 (a 60 s corridor) would hold the axis to
  // ~0.4 m at positions that were only the IMU's own predictions.
  double map_degenerate_variance = 1e6;
};

// Parses the plugin's "params" JSON object with sdk's json_params reader. Every key is optional;
// unknown keys, wrong types and out-of-range values throw json_params::ParamError
// ("params/<key>: <problem>", a std::runtime_error).
LidarParams parseLidarParams(const std::string& json_text);

}  // namespace lidar
}  // namespace superodom
