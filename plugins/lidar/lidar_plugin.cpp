// The LiDAR-inertial odometry plugin: adapts LidarOdometry to the superodom C ABI.
// Consumes point clouds, emits RELATIVE_POSE factors between consecutive scans (or, with
// params.factor "map_pose", ABSOLUTE_POSE factors T_W_B from the scan-to-map registration) with
// degeneracy-aware covariances, and reports health (DEGRADED naming the body-frame directions
// the scan cannot observe, FAILED when scan matching fails, OK when it recovers).
#include "lidar_odometry.h"
#include "lidar_params.h"
#include "point_cloud_io.h"

#include <superodom/plugin.hpp>

#include <Eigen/Cholesky>

#include <cmath>
#include <memory>
#include <set>
#include <sstream>

namespace superodom {
namespace lidar {
namespace {

using Mat9 = Eigen::Matrix<double, 9, 9>;

Pose toPose(const sod_pose& p) {
  Pose T;
  T.t = Vec3(p.translation[0], p.translation[1], p.translation[2]);
  const Eigen::Quaterniond q(p.rotation[3], p.rotation[0], p.rotation[1], p.rotation[2]);
  if (!(std::abs(q.norm() - 1.0) < 1e-3) || !T.t.allFinite())
    throw PluginError("extrinsic T_B_L is not a finite pose with a unit quaternion (x,y,z,w)",
                      SOD_INVALID_ARGUMENT);
  T.R = q.normalized().toRotationMatrix();
  return T;
}

class LidarPlugin : public Plugin {
 public:
  LidarPlugin(const Host& host, const std::string& params_json) : host_(host) {
    try {
      params_ = parseLidarParams(params_json);
    } catch (const std::exception& e) {
      throw PluginError(std::string("lidar: ") + e.what(), SOD_INVALID_ARGUMENT);
    }
  }

  void onPointCloud(const std::string& sensor, const sod_point_cloud& c) override {
    if (stopped_) return;
    if (sensor_.empty()) {
      if (!params_.sensor.empty() && sensor != params_.sensor) return;  // another LiDAR
      sensor_ = sensor;
      T_B_L_ = toPose(host_.extrinsic(sensor));
      odometry_ = std::make_unique<LidarOdometry>(params_, T_B_L_);
      odometry_->setImuDeltaSource([this](sod_time_ns t0, sod_time_ns t1, ImuDelta* out) {
        sod_imu_delta d;
        if (!host_.preintegrate(t0, t1, &d)) return false;
        Mat9 C;
        for (int r = 0; r < 9; ++r)
          for (int k = 0; k < 9; ++k) C(r, k) = d.covariance[9 * r + k];
        const Eigen::Quaterniond q(d.gamma[3], d.gamma[0], d.gamma[1], d.gamma[2]);
        out->alpha = Vec3(d.alpha[0], d.alpha[1], d.alpha[2]);
        out->beta = Vec3(d.beta[0], d.beta[1], d.beta[2]);
        out->gravity_W = Vec3(d.gravity_W[0], d.gravity_W[1], d.gravity_W[2]);
        if (!(q.norm() > 0.5) || !out->alpha.allFinite() || !out->beta.allFinite() ||
            !C.allFinite() || !out->gravity_W.allFinite())
          return false;
        out->gamma = q.normalized().toRotationMatrix();
        out->cov_alpha = C.topLeftCorner<3, 3>();  // [alpha, gamma, beta] (ABI order)
        out->cov_gamma = C.block<3, 3>(3, 3);
        return true;
      });
      host_.info("lidar: using sensor '" + sensor + "'");
    } else if (sensor != sensor_) {
      if (warned_other_.insert(sensor).second)
        host_.warn("lidar: ignoring point clouds of sensor '" + sensor + "' (this instance uses '" +
                   sensor_ + "'; set params.sensor or add a second instance)");
      return;
    }
    if (c.num_points > 0 && !c.xyz)
      throw PluginError("lidar: point cloud of '" + sensor + "' has num_points=" +
                            std::to_string(c.num_points) + " but no xyz array",
                        SOD_INVALID_ARGUMENT);
    ScanInput scan;
    scan.t = c.t;
    scan.points.resize(c.num_points);
    for (uint32_t i = 0; i < c.num_points; ++i)
      scan.points[i] = Vec3(c.xyz[3 * i], c.xyz[3 * i + 1], c.xyz[3 * i + 2]);
    if (c.time_offset) {
      scan.time_offset.assign(c.time_offset, c.time_offset + c.num_points);
    } else if (params_.deskew && !warned_no_time_) {
      warned_no_time_ = true;
      host_.warn("lidar: point clouds of '" + sensor +
                 "' carry no per-point time (time_offset); processing them without deskew "
                 "(this warning is shown once)");
    }

    const PosePredictor predict = [this](sod_time_ns t, PredictedPose* out) {
      sod_imu_state s;
      if (!host_.predictState(t, &s)) return false;
      out->T_W_B.t = Vec3(s.p_W[0], s.p_W[1], s.p_W[2]);
      const Eigen::Quaterniond q(s.q_WB[3], s.q_WB[0], s.q_WB[1], s.q_WB[2]);
      if (!(q.norm() > 0.5) || !out->T_W_B.t.allFinite()) return false;
      out->T_W_B.R = q.normalized().toRotationMatrix();
      for (int r = 0; r < 6; ++r)
        for (int k = 0; k < 6; ++k) out->covariance(r, k) = s.covariance[15 * r + k];
      out->covariance_valid =
          out->covariance.allFinite() && Eigen::LLT<Mat6>(out->covariance).info() == Eigen::Success;
      return true;
    };
    odometry_->keepScan(host_.wantsProduct("registered_scan"));
    const ScanOutput o = odometry_->process(scan, predict);
    publishProducts(c.t, o);
    if (scan.time_offset.size() && params_.deskew && !o.deskewed)
      host_.debug("lidar: no IMU prediction across the sweep at t=" + std::to_string(c.t) +
                  " ns; scan used without deskew");
    if (o.first_scan || o.waiting_for_prediction) return;
    if (!o.has_factor) {
      setHealth(SOD_HEALTH_FAILED, c.t, "scan matching failed: " + o.problem);
      return;
    }
    const bool map_pose = params_.factor == LidarFactor::kMapPose;
    sod_factor f = makeFactor(map_pose ? SOD_FACTOR_ABSOLUTE_POSE : SOD_FACTOR_RELATIVE_POSE);
    f.t0 = map_pose ? 0 : o.t0;
    f.t1 = o.t1;
    const Pose& T = map_pose ? o.T_M_B : o.T_B0_B1;
    const Mat6& cov = map_pose ? o.map_covariance : o.covariance;
    const Eigen::Quaterniond q(T.R);
    for (int i = 0; i < 3; ++i) f.translation[i] = T.t(i);
    f.rotation[0] = q.x();
    f.rotation[1] = q.y();
    f.rotation[2] = q.z();
    f.rotation[3] = q.w();
    for (int r = 0; r < 6; ++r)
      for (int k = 0; k < 6; ++k) f.covariance[6 * r + k] = cov(r, k);
    const int32_t st = host_.submit(f);
    // SOD_UNAVAILABLE (before the core's initialisation, after the input's end) is expected and
    // counted by the host; anything else is a factor the host found invalid.
    if (st != SOD_OK && st != SOD_UNAVAILABLE)
      host_.warn(std::string("lidar: host rejected the ") +
                 (map_pose ? "map pose" : "relative pose") + " factor at t=" + std::to_string(c.t) +
                 " ns (status " + std::to_string(st) + ")");
    const DegeneracyResult& d = map_pose ? o.map_degeneracy : o.degeneracy;
    if (o.recovered)
      setHealth(SOD_HEALTH_DEGRADED, c.t,
                "scan matching recovered: too few correspondences within the search radius of "
                "the prior, registered with a search radius " +
                    std::to_string(params_.recovery_search_factor) + " times wider");
    else if (d.isDegenerate())
      setHealth(SOD_HEALTH_DEGRADED, c.t,
                "geometrically degenerate scan: " + d.summary() +
                    (map_pose ? " (translation in the map frame, rotation in the LiDAR frame)"
                              : " (body frame)") +
                    "; covariance inflated along these directions");
    else
      setHealth(SOD_HEALTH_OK, c.t, "scan matching well constrained");
  }

  // The products a host has consumers for (ABI 1.2): the sweep as registered, in B at its
  // stamp, and the local map in W (the map frame is W at the first sweep; it drifts from the
  // fused estimate as the LiDAR odometry does).
  void publishProducts(sod_time_ns t, const ScanOutput& o) {
    if (!o.scan_L.empty()) {
      std::vector<float> xyz(3 * o.scan_L.size());
      for (size_t i = 0; i < o.scan_L.size(); ++i) {
        const Vec3 p_B = T_B_L_ * o.scan_L[i];
        for (int a = 0; a < 3; ++a) xyz[3 * i + a] = static_cast<float>(p_B[a]);
      }
      host_.publishPointCloud("registered_scan", "B", t, xyz.data(),
                              static_cast<uint32_t>(o.scan_L.size()));
    }
    if (params_.local_map_period_s <= 0 || odometry_->map().empty()) return;
    if (have_map_product_ &&
        static_cast<double>(t - last_map_product_t_) * 1e-9 < params_.local_map_period_s)
      return;
    if (!host_.wantsProduct("local_map")) return;
    const std::vector<Eigen::Vector3d> pts = odometry_->map().points();
    std::vector<float> xyz(3 * pts.size());
    for (size_t i = 0; i < pts.size(); ++i)
      for (int a = 0; a < 3; ++a) xyz[3 * i + a] = static_cast<float>(pts[i][a]);
    host_.publishPointCloud("local_map", "W", t, xyz.data(), static_cast<uint32_t>(pts.size()));
    have_map_product_ = true;
    last_map_product_t_ = t;
  }

  void stop() override {
    if (stopped_) return;
    stopped_ = true;
    if (!params_.map_output_pcd.empty() && odometry_ && !odometry_->map().empty()) {
      savePointCloudPcd(params_.map_output_pcd, odometry_->map().points());
      host_.info("lidar: wrote map (" + std::to_string(odometry_->map().numPoints()) +
                 " points) to " + params_.map_output_pcd);
    }
  }

 private:
  // Reports only changes of state or reason, as the host records every report.
  void setHealth(sod_health_state s, sod_time_ns t, const std::string& reason) {
    if (have_health_ && s == health_ && reason == health_reason_) return;
    if (!have_health_ && s == SOD_HEALTH_OK) {  // OK is the initial state; nothing to say
      have_health_ = true;
      health_ = s;
      health_reason_ = reason;
      return;
    }
    have_health_ = true;
    health_ = s;
    health_reason_ = reason;
    host_.reportHealth(s, t, reason);
  }

  Host host_;
  LidarParams params_;
  std::string sensor_;
  Pose T_B_L_;  // the sensor's extrinsic, read once with the first sweep
  std::unique_ptr<LidarOdometry> odometry_;
  bool warned_no_time_ = false;
  std::set<std::string> warned_other_;
  bool stopped_ = false;
  bool have_map_product_ = false;
  sod_time_ns last_map_product_t_ = 0;
  bool have_health_ = false;
  sod_health_state health_ = SOD_HEALTH_OK;
  std::string health_reason_;
};

}  // namespace
}  // namespace lidar
}  // namespace superodom

SUPERODOM_REGISTER_PLUGIN(superodom::lidar::LidarPlugin, "lidar", "0.1.0",
                          "LiDAR-inertial odometry: PCA features, multi-metric ICP on a dynamic "
                          "octree map, degeneracy-aware relative or map pose factors",
                          SOD_MEAS_POINT_CLOUD, SOD_FACTOR_RELATIVE_POSE | SOD_FACTOR_ABSOLUTE_POSE)
