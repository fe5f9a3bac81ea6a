#include "lidar_odometry.h"

#include "pca_features.h"
#include "scan_preprocessing.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <cmath>
#include <sstream>

namespace superodom {
namespace lidar {

Mat6 extrinsicConjugationJacobian(const Pose& T_B_L, const Pose& T_in) {
  // T_out = (R_e R_in R_e^T, R_e t_in + t_e - R_e R_in R_e^T t_e). Perturbing T_in:
  //   dtheta_out = R_e dtheta_in
  //   dp_out     = R_e dp_in + R_e R_in [R_e^T t_e]x dtheta_in
  const Mat3& Re = T_B_L.R;
  Mat6 J = Mat6::Zero();
  J.topLeftCorner<3, 3>() = Re;
  J.topRightCorner<3, 3>() = Re * T_in.R * skew(Re.transpose() * T_B_L.t);
  J.bottomRightCorner<3, 3>() = Re;
  return J;
}

Mat6 bodyPoseJacobian(const Pose& T_M_L, const Pose& T_L_B) {
  Mat6 J = Mat6::Identity();
  J.topRightCorner<3, 3>() = -T_M_L.R * skew(T_L_B.t);
  J.bottomRightCorner<3, 3>() = T_L_B.R.transpose();
  return J;
}

LidarOdometry::LidarOdometry(const LidarParams& params, const Pose& T_B_L)
    : params_(params),
      T_B_L_(T_B_L),
      T_L_B_(T_B_L.inverse()),
      map_(params.map),
      motion_(params.motion) {}

Mat6 LidarOdometry::relativePriorCovariance(const PredictedPose& prev,
                                            const PredictedPose& cur) const {
  // The host's covariances are absolute (they grow with drift); the prior constrains only the
  // motion since the previous scan, so use their growth, projected onto the PSD cone, plus a
  // floor. Without usable covariances fall back to the configured default.
  Mat6 S = Mat6::Zero();
  if (prev.covariance_valid && cur.covariance_valid) {
    const Mat6 D =
        0.5 * ((cur.covariance - prev.covariance) + (cur.covariance - prev.covariance).transpose());
    const Eigen::SelfAdjointEigenSolver<Mat6> es(D);
    S = es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() *
        es.eigenvectors().transpose();
    S.diagonal().head<3>().array() +=
        params_.prior_min_sigma_translation * params_.prior_min_sigma_translation;
    S.diagonal().tail<3>().array() +=
        params_.prior_min_sigma_rotation * params_.prior_min_sigma_rotation;
  } else {
    S.diagonal().head<3>().setConstant(params_.prior_default_sigma_translation *
                                       params_.prior_default_sigma_translation);
    S.diagonal().tail<3>().setConstant(params_.prior_default_sigma_rotation *
                                       params_.prior_default_sigma_rotation);
  }
  return S;
}

ScanOutput LidarOdometry::process(const ScanInput& scan, const PosePredictor& predict) {
  ScanOutput out;
  out.t1 = scan.t;
  out.points_in = scan.points.size();
  if (!scan.time_offset.empty() && scan.time_offset.size() != scan.points.size())
    throw std::invalid_argument(
        "LidarOdometry::process: " + std::to_string(scan.time_offset.size()) +
        " time offsets for " + std::to_string(scan.points.size()) + " points");

  // 1. Filters first (cheap), keeping each point's time for the deskew.
  std::vector<int64_t> offsets;
  std::vector<Vec3> pts = scan.time_offset.empty()
                              ? rangeFilter(scan.points, params_.min_range, params_.max_range)
                              : rangeFilter(scan.points, scan.time_offset, params_.min_range,
                                            params_.max_range, &offsets);
  // The self-body box applies to the raw points: the body moves with the sensor, so a body
  // return belongs where it was measured, not where the deskew would carry a static point.
  const bool body_box = (params_.body_box_min.array() < params_.body_box_max.array()).all();
  std::vector<size_t> body_kept;  // index into the range-filtered points, with a body box
  if (body_box)                   // else no copy
    pts = bodyBoxFilter(pts, T_B_L_, params_.body_box_min, params_.body_box_max, &body_kept);
  out.points_filtered = pts.size();
  // 2. Downsampling (one measured point per voxel), then the deskew of the kept points only,
  //    into the LiDAR frame at the scan's reference time with the IMU prediction. The voxel a
  //    point is drawn from is chosen on the raw sweep (the motion within a sweep moves a point
  //    by a few cm, which only changes which point of a 0.3 m voxel is kept); deskewing the
  //    <= max_points kept points instead of the ~28k of a VLP-16 sweep does ~1/5 of the work.
  std::vector<size_t> ds_kept;  // index into pts
  std::vector<Vec3> ds = voxelDownsample(pts, params_.voxel_size, params_.max_points, &ds_kept);
  if (params_.deskew && !offsets.empty()) {
    // Each kept point's firing time, through both index maps back to the range filter's output.
    std::vector<int64_t> ds_offsets(ds_kept.size());
    for (size_t i = 0; i < ds_kept.size(); ++i)
      ds_offsets[i] = offsets[body_box ? body_kept[ds_kept[i]] : ds_kept[i]];
    const BodyPoseAt at = [&](sod_time_ns t, Pose* T) {
      PredictedPose p;
      if (!predict(t, &p)) return false;
      *T = p.T_W_B;
      return true;
    };
    out.deskewed = deskewScan(ds, ds_offsets, scan.t, T_B_L_, at,
                              static_cast<int64_t>(params_.deskew_sample_interval * 1e9));
  }
  out.points_downsampled = ds.size();
  if (keep_scan_) out.scan_L = ds;

  PredictedPose pred_cur;
  const bool have_pred_cur = predict(scan.t, &pred_cur);

  auto insertScan = [&](const Pose& T_M_L) {
    std::vector<Vec3> world(ds.size());
    for (size_t i = 0; i < ds.size(); ++i) world[i] = T_M_L * ds[i];
    map_.insert(world);
    map_.removeFarVoxels(T_M_L.t, params_.map_radius);
  };
  const bool engine = params_.motion_prior == MotionPriorSource::kEngine;
  auto remember = [&](const Pose& T_M_L) {
    // The map frame's attitude in W, once a registered scan has an IMU prediction: gravity in M.
    if (engine && have_pred_cur && !motion_.hasWorldAttitude())
      motion_.setWorldAttitude(pred_cur.T_W_B.R * (T_M_L * T_L_B_).R.transpose());
    T_M_L_prev2_ = T_M_L_prev_;
    have_prev2_ = initialized_;
    T_M_L_prev_ = T_M_L;
    t_prev_ = scan.t;
    pred_prev_ = pred_cur;
    have_pred_prev_ = have_pred_cur;
    initialized_ = true;
  };

  if (!initialized_ || map_.empty()) {
    // The map frame M is the IMU's world frame at the first scan (gravity-aligned). Map poses
    // are absolute in W, so their map must start at a real prediction, not the identity.
    if (params_.factor == LidarFactor::kMapPose && !have_pred_cur) {
      out.waiting_for_prediction = true;
      out.problem = "no IMU prediction yet for the map frame";
      return out;
    }
    const Pose T_M_L = (have_pred_cur ? pred_cur.T_W_B : Pose{}) * T_B_L_;
    if (ds.empty()) {
      out.problem = "empty scan after filtering";
      return out;
    }
    insertScan(T_M_L);
    if (engine) motion_.start(scan.t, T_M_L * T_L_B_);
    out.first_scan = true;
    out.T_M_B = T_M_L * T_L_B_;
    remember(T_M_L);
    return out;
  }
  out.t0 = t_prev_;
  if (scan.t <= t_prev_) {
    out.problem = "scan stamp not after the previous scan";
    return out;
  }

  // 3. Initial guess and prior on T_M_L: the IMU-predicted motion since the previous scan,
  //    T_M_L = T_M_Lprev * T_L_B * (T_W_Bprev^-1 T_W_B) * T_B_L; else constant velocity.
  Pose T_init;
  PosePrior prior;
  MotionPrediction motion_pred;
  const bool use_prior = engine || (have_pred_cur && have_pred_prev_);
  if (engine) {
    // The engine's motion model: the IMU delta from the previous scan with the velocity of the
    // registrations (motion_model.h), or constant velocity. Floors as for the host's prior, in
    // the body tangent [dp_M, dtheta_B], then carried to the registration's [dp_M, dtheta_L].
    ImuDelta delta;
    const bool have_delta = imu_delta_ && imu_delta_(t_prev_, scan.t, &delta);
    motion_pred = motion_.predict(scan.t, have_delta ? &delta : nullptr);
    motion_pred.covariance.diagonal().head<3>().array() +=
        params_.prior_min_sigma_translation * params_.prior_min_sigma_translation;
    motion_pred.covariance.diagonal().tail<3>().array() +=
        params_.prior_min_sigma_rotation * params_.prior_min_sigma_rotation;
    T_init = motion_pred.T_M_B * T_B_L_;
    const Mat6 Hinv = bodyPoseJacobian(T_init, T_L_B_).inverse();
    prior.T = T_init;
    prior.covariance = Hinv * motion_pred.covariance * Hinv.transpose();
    out.used_engine_prior = true;
    out.engine_prior_constant_velocity = !motion_pred.with_imu;
    out.used_imu_prior = motion_pred.with_imu;
  } else if (use_prior) {
    const Pose dT_B = pred_prev_.T_W_B.inverse() * pred_cur.T_W_B;
    T_init = T_M_L_prev_ * T_L_B_ * dT_B * T_B_L_;
    // Covariance over [dp_W, dtheta_B] of T_W_B -> over [dp_M, dtheta_L] of T_M_L:
    //   dp_M = R_M_W dp_W - R_M_B [t_B_L]x dtheta_B,  dtheta_L = R_B_L^T dtheta_B.
    const Mat3 R_M_W = (T_M_L_prev_ * T_L_B_).R * pred_prev_.T_W_B.R.transpose();
    const Mat3 R_M_B = (T_init * T_L_B_).R;
    Mat6 J = Mat6::Zero();
    J.topLeftCorner<3, 3>() = R_M_W;
    J.topRightCorner<3, 3>() = -R_M_B * skew(T_B_L_.t);
    J.bottomRightCorner<3, 3>() = T_B_L_.R.transpose();
    prior.T = T_init;
    prior.covariance = J * relativePriorCovariance(pred_prev_, pred_cur) * J.transpose();
    out.used_imu_prior = true;
  } else if (have_prev2_) {
    T_init = T_M_L_prev_ * (T_M_L_prev2_.inverse() * T_M_L_prev_);
  } else {
    T_init = T_M_L_prev_;
  }

  if (ds.empty()) {
    // Nothing to register (an empty sweep, every return inside min_range or beyond max_range,
    // non-finite coordinates): as for a failed registration, the prediction carries the pose.
    std::ostringstream why;
    why << "no usable point: " << out.points_in << " in, " << out.points_filtered << " within ["
        << params_.min_range << ", " << params_.max_range
        << "] m and finite; pose carried by the prediction";
    out.problem = why.str();
    out.T_M_B = T_init * T_L_B_;
    if (engine) motion_.carry(scan.t, motion_pred);
    remember(T_init);
    return out;
  }

  // 4. PCA features and multi-metric ICP against the map. The registration uses at most
  //    max_registration_points of the sweep (an even stride over the downsampled points, which
  //    come in firing order, so every direction keeps its share); their PCA neighbourhoods are
  //    taken among all downsampled points, and the map receives all of them (step 6).
  const std::vector<Vec3> reg = evenSubset(ds, params_.max_registration_points);
  const auto features =
      extractPcaFeatures(reg, makeScanIndex(ds, params_.features), params_.features);
  out.icp = registerScan(features, map_, T_init, use_prior ? &prior : nullptr, params_.icp);
  if (!out.icp.valid && params_.recovery_search_factor > 1.0) {
    // Too few correspondences within the search radius of the guess (a guess off by more than
    // it, a sweep that sees little of the map): once more with a wider search, from the same
    // guess and prior, before the scan is given up.
    IcpParams wide = params_.icp;
    wide.max_correspondence_distance *= params_.recovery_search_factor;
    out.icp = registerScan(features, map_, T_init, use_prior ? &prior : nullptr, wide);
    out.recovered = out.icp.valid;
  }
  if (!out.icp.valid) {
    out.problem = "too few correspondences (" +
                  std::to_string(out.icp.num_correspondences[0] + out.icp.num_correspondences[1] +
                                 out.icp.num_correspondences[2]) +
                  ") for scan matching; pose carried by the prediction";
    out.T_M_B = T_init * T_L_B_;
    if (engine) motion_.carry(scan.t, motion_pred);
    remember(T_init);  // the next factor starts here; the map is not polluted by this scan
    return out;
  }
  const Pose T_M_L = out.icp.T;

  // 5. Relative pose and its covariance. Registration tangent [dp_M, dtheta_L1] ->
  //    relative LiDAR pose T_L0_L1 tangent [dp_L0, dtheta_L1] -> body T_B0_B1 [dp_B0, dtheta].
  const Pose T_L0_L1 = T_M_L_prev_.inverse() * T_M_L;
  Mat6 G1 = Mat6::Identity();
  G1.topLeftCorner<3, 3>() = T_M_L_prev_.R.transpose();
  const Mat6 G = extrinsicConjugationJacobian(T_B_L_, T_L0_L1) * G1;
  const Mat6 Ginv = G.inverse();
  const Mat6 N_out = Ginv.transpose() * out.icp.normal_matrix * Ginv;
  const double residual_variance = out.icp.residual_variance * params_.residual_correlation;
  // The scan-to-map bias no residual statistic sees, per factor of either kind.
  const auto withScanToMapBias = [&](Mat6 C) {
    C.diagonal().head<3>().array() +=
        params_.bias_sigma_translation * params_.bias_sigma_translation;
    C.diagonal().tail<3>().array() += params_.bias_sigma_rotation * params_.bias_sigma_rotation;
    return C;
  };
  out.degeneracy =
      analyzeDegeneracy(N_out, out.icp.residual_dimension, residual_variance, params_.degeneracy);
  out.covariance = withScanToMapBias(out.degeneracy.covariance);
  out.T_B0_B1 = T_B_L_ * T_L0_L1 * T_L_B_;
  out.has_factor = true;
  out.T_M_B = T_M_L * T_L_B_;

  // 5b. The same registration as the absolute pose T_M_B: the scan's error against the map,
  //     which stays bounded where the chained relative poses random-walk (a LiDAR map holds the
  //     tilt; consecutive relative factors taken as independent do not). The degeneracy test
  //     runs in the registration's own tangent [dp_M, dtheta_L], where a corridor's axis is a
  //     pure translation; in the body tangent the lever arm mixes it with rotation, and
  //     inflating that mixed direction by map_degenerate_variance would wipe out the tilt.
  //     The covariance is then carried to [dp_M, dtheta_B] and floored. Only computed when the
  //     plugin emits map poses (an extra eigen-analysis per scan otherwise).
  if (params_.factor == LidarFactor::kMapPose) {
    DegeneracyParams map_degeneracy = params_.degeneracy;
    map_degeneracy.degenerate_variance = params_.map_degenerate_variance;
    out.map_degeneracy = analyzeDegeneracy(out.icp.normal_matrix, out.icp.residual_dimension,
                                           residual_variance, map_degeneracy);
    const Mat6 H = bodyPoseJacobian(T_M_L, T_L_B_);
    const Mat6 C = H * out.map_degeneracy.covariance * H.transpose();
    out.map_covariance = withScanToMapBias(0.5 * (C + C.transpose()));
  }

  if (engine) {
    // The registration's posterior (geometry and prior) over [dp_M, dtheta_L], carried to the
    // body tangent: its position block updates the motion model's velocity.
    Mat6 info = out.icp.normal_matrix / residual_variance;
    info += prior.covariance.inverse();
    const Mat6 H = bodyPoseJacobian(T_M_L, T_L_B_);
    const Mat6 P_post = H * info.inverse() * H.transpose();
    motion_.update(scan.t, T_M_L * T_L_B_, P_post.topLeftCorner<3, 3>(), motion_pred);
  }
  // 6. Map update (only the voxels this scan touches) and bounded memory.
  insertScan(T_M_L);
  remember(T_M_L);
  return out;
}

}  // namespace lidar
}  // namespace superodom
