// LiDAR-inertial odometry pipeline (Super Odometry sec. IV-B), independent of the plugin ABI:
// deskew -> range/self-body filters -> voxel downsampling -> PCA features -> multi-metric ICP
// against the dynamic octree map with the IMU-predicted pose as prior -> degeneracy-aware
// covariance -> relative pose T_B0_B1 between consecutive scans -> map update.
//
// Frames: M the odometry map frame (the world frame W of the IMU prediction at the first scan,
// so the map is gravity-aligned), L the LiDAR, B the body (IMU). T_B_L is the extrinsic.
#pragma once

#include "degeneracy.h"
#include "dynamic_octree_map.h"
#include "lidar_params.h"
#include "motion_model.h"
#include "multi_metric_icp.h"
#include "se3.h"

#include <superodom/plugin_abi.h>

#include <functional>
#include <string>
#include <vector>

namespace superodom {
namespace lidar {

struct ScanInput {
  sod_time_ns t = 0;                 // reference stamp of the sweep [ns]
  std::vector<Vec3> points;          // p_L [m]
  std::vector<int64_t> time_offset;  // per point [ns] relative to t, or empty
};

// The IMU odometry's prediction of T_W_B at t with its covariance over [dp_W, dtheta_B].
struct PredictedPose {
  Pose T_W_B;
  Mat6 covariance = Mat6::Zero();
  bool covariance_valid = false;  // finite and positive-definite
};
using PosePredictor = std::function<bool(sod_time_ns t, PredictedPose* out)>;
// The host's IMU delta between two stamps (preintegrate), for the engine's motion model.
using ImuDeltaSource = std::function<bool(sod_time_ns t0, sod_time_ns t1, ImuDelta* out)>;

struct ScanOutput {
  bool has_factor = false;  // a relative pose between the previous scan and this one
  sod_time_ns t0 = 0, t1 = 0;
  Pose T_B0_B1;
  Mat6 covariance = Mat6::Zero();  // over [dp_B0, dtheta] (ABI RELATIVE_POSE convention)
  DegeneracyResult degeneracy;     // in the same tangent (body-frame words)
  IcpResult icp;
  Pose T_M_B;  // this scan's body pose in the map frame
  // The same registration as an absolute pose T_M_B (M = W at the first scan): its covariance
  // over [dp_M, dtheta_B] (ABI ABSOLUTE_POSE convention) and its degeneracy in the registration
  // tangent [dp_M, dtheta_L], valid with has_factor and params.factor == kMapPose.
  // The error it describes is the scan's against the map; the map's own drift is not in it.
  Mat6 map_covariance = Mat6::Zero();
  DegeneracyResult map_degeneracy;
  bool deskewed = false;
  bool first_scan = false;
  // map_pose only: no IMU prediction yet, so the map frame cannot be the world frame; the scan
  // is skipped (the host's world frame exists once the IMU is initialised).
  bool waiting_for_prediction = false;
  bool used_imu_prior = false;
  // motion_prior "engine": the prior was the engine's motion model, with the IMU delta or at
  // constant velocity (no delta, or the map frame's gravity not known yet).
  bool used_engine_prior = false, engine_prior_constant_velocity = false;
  bool recovered = false;  // registered only with the wider search (recovery_search_factor)
  size_t points_in = 0, points_filtered = 0, points_downsampled = 0;
  // With keepScan(true): the downsampled (and, when deskewed, motion-corrected) sweep in L at
  // the stamp, i.e. the points registered and inserted into the map.
  std::vector<Vec3> scan_L;
  std::string problem;  // why there is no factor (empty when has_factor or first scan)
};

class LidarOdometry {
 public:
  LidarOdometry(const LidarParams& params, const Pose& T_B_L);

  ScanOutput process(const ScanInput& scan, const PosePredictor& predict);

  const DynamicOctreeMap& map() const { return map_; }
  // Whether process() hands the processed sweep back in ScanOutput::scan_L (a copy).
  void keepScan(bool on) { keep_scan_ = on; }
  // The IMU deltas of the engine's motion model (motion_prior "engine"); without one it runs at
  // constant velocity.
  void setImuDeltaSource(ImuDeltaSource source) { imu_delta_ = std::move(source); }
  const MotionModel& motionModel() const { return motion_; }
  const LidarParams& params() const { return params_; }

 private:
  Mat6 relativePriorCovariance(const PredictedPose& prev, const PredictedPose& cur) const;

  LidarParams params_;
  Pose T_B_L_, T_L_B_;
  DynamicOctreeMap map_;
  bool initialized_ = false;
  sod_time_ns t_prev_ = 0;
  Pose T_M_L_prev_, T_M_L_prev2_;
  bool have_prev2_ = false;
  PredictedPose pred_prev_;
  bool have_pred_prev_ = false;
  bool keep_scan_ = false;
  ImuDeltaSource imu_delta_;
  MotionModel motion_;
};

// d xi_out / d xi_in for T_out = T_B_L * T_in * T_L_B with both poses perturbed as
// (t + dp, R Exp(dtheta)): the covariance of a LiDAR-frame relative pose is carried into the
// body frame as J Sigma J^T (the adjoint-like map of this perturbation convention).
Mat6 extrinsicConjugationJacobian(const Pose& T_B_L, const Pose& T_in);

// d xi_B / d xi_L for T_M_B = T_M_L * T_L_B with both poses perturbed as (t + dp, R Exp(dtheta)):
//   dp_B = dp_L - R_M_L [t_L_B]x dtheta_L,  dtheta_B = R_L_B^T dtheta_L.
// Carries the registration's information from the LiDAR tangent into the body tangent.
Mat6 bodyPoseJacobian(const Pose& T_M_L, const Pose& T_L_B);

}  // namespace lidar
}  // namespace superodom
