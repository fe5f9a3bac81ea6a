// The "wheel" odometry plugin: wheel twists (or encoder speeds) integrated between consecutive
// factor times into RELATIVE_POSE factors T_B0_B1 in the IMU frame, checked against the IMU's
// prediction for slip. See README.md for the model and the params.
#include <superodom/json_params.hpp>
#include <superodom/plugin.hpp>

#include <cmath>
#include <cstdio>
#include <deque>
#include <string>

#include "plugins/wheel/slip_detector.h"
#include "plugins/wheel/wheel_odometry.h"

namespace superodom::wheel {
namespace {

constexpr double kNsToS = 1e-9;

Pose poseFromAbi(const sod_pose& p) {
  Pose out;
  // ABI quaternion order (x, y, z, w); Eigen's constructor takes (w, x, y, z).
  Eigen::Quaterniond q(p.rotation[3], p.rotation[0], p.rotation[1], p.rotation[2]);
  if (!(q.norm() > 0.5) || !std::isfinite(q.norm()))
    throw PluginError("wheel: extrinsic has a non-unit quaternion", SOD_INVALID_ARGUMENT);
  out.R = q.normalized().toRotationMatrix();
  out.t = Eigen::Vector3d(p.translation[0], p.translation[1], p.translation[2]);
  return out;
}

bool allFinite(const double* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

std::string fmt(const char* format, double a, double b = 0.0, double c = 0.0, double d = 0.0) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), format, a, b, c, d);
  return buf;
}

}  // namespace

struct WheelParams {
  double min_interval_s = 0.09;  // shortest factor [s]: 10 Hz messages give one factor each
  double max_gap_s = 0.5;        // longer message gaps restart the interval [s]
  double wheel_radius_m = 0.0;   // ENCODERS only
  double track_width_m = 0.0;    // ENCODERS only
  WheelCalibration calibration;
  WheelNoiseModel noise;
  SlipConfig slip;
};

// Reads and validates the params object; every error is "wheel: params/<key>: <problem>".
WheelParams parseWheelParams(const std::string& json_text) {
  namespace jp = superodom::json_params;
  const jp::Range positive = jp::Range::greaterThan(0.0), non_negative = jp::Range::atLeast(0.0);
  try {
    const nlohmann::json j = jp::parse(json_text.empty() ? "{}" : json_text, "params");
    jp::Reader r(j, "params");
    WheelParams p;
    p.min_interval_s = r.get("min_interval_s", p.min_interval_s, positive);
    p.max_gap_s = r.get("max_gap_s", p.max_gap_s, positive);
    p.wheel_radius_m = r.get("wheel_radius_m", p.wheel_radius_m, non_negative);
    p.track_width_m = r.get("track_width_m", p.track_width_m, non_negative);
    p.calibration.speed_scale =
        r.get("speed_scale", p.calibration.speed_scale, jp::Range::greaterThan(0.0));
    p.calibration.yaw_rate_scale =
        r.get("yaw_rate_scale", p.calibration.yaw_rate_scale, jp::Range::greaterThan(0.0));
    WheelNoiseModel& n = p.noise;
    n.forward_sigma_per_sqrt_m =
        r.get("forward_sigma_per_sqrt_m", n.forward_sigma_per_sqrt_m, non_negative);
    n.lateral_sigma_per_sqrt_m =
        r.get("lateral_sigma_per_sqrt_m", n.lateral_sigma_per_sqrt_m, non_negative);
    n.yaw_sigma_per_sqrt_m = r.get("yaw_sigma_per_sqrt_m", n.yaw_sigma_per_sqrt_m, non_negative);
    n.yaw_sigma_per_sqrt_rad =
        r.get("yaw_sigma_per_sqrt_rad", n.yaw_sigma_per_sqrt_rad, non_negative);
    n.use_message_covariance = r.get("use_message_covariance", n.use_message_covariance);
    n.lateral_observed = r.get("lateral_observed", n.lateral_observed);
    n.planar_motion = r.get("planar_motion", n.planar_motion);
    n.planar_sigma_translation =
        r.get("planar_sigma_translation", n.planar_sigma_translation, positive);
    n.planar_sigma_rotation = r.get("planar_sigma_rotation", n.planar_sigma_rotation, positive);
    n.unobserved_sigma_translation =
        r.get("unobserved_sigma_translation", n.unobserved_sigma_translation, positive);
    n.unobserved_sigma_rotation =
        r.get("unobserved_sigma_rotation", n.unobserved_sigma_rotation, positive);
    n.min_sigma_translation = r.get("min_sigma_translation", n.min_sigma_translation, positive);
    n.min_sigma_rotation = r.get("min_sigma_rotation", n.min_sigma_rotation, positive);
    jp::Reader s = r.object("slip");
    p.slip.enabled = s.get("enabled", p.slip.enabled);
    p.slip.gate_chi2 = s.get("gate_chi2", p.slip.gate_chi2, positive);
    p.slip.covariance_scale =
        s.get("covariance_scale", p.slip.covariance_scale, jp::Range::atLeast(1.0));
    p.slip.max_covariance_scale =
        s.get("max_covariance_scale", p.slip.max_covariance_scale, jp::Range::atLeast(1.0));
    p.slip.recovery_factors =
        s.get("recovery_factors", p.slip.recovery_factors, jp::Range::atLeast(1));
    p.slip.max_delay_s = s.get("max_delay_s", p.slip.max_delay_s, non_negative);
    s.finish();
    r.finish();
    return p;
  } catch (const jp::ParamError& e) {
    throw PluginError(std::string("wheel: ") + e.what(), SOD_INVALID_ARGUMENT);
  }
}

class WheelOdometryPlugin : public Plugin {
 public:
  WheelOdometryPlugin(const Host& host, const std::string& params_json)
      : host_(host),
        params_(parseWheelParams(params_json)),
        integrator_(params_.noise),
        slip_(params_.slip) {}

  void onWheel(const std::string& sensor, const sod_wheel_odometry& w) override {
    bindSensor(sensor);
    const BodyTwist twist = toTwist(w);
    if (!running_) {
      restart(w.t, twist);
      return;
    }
    if (w.t <= t_last_) {
      ++num_out_of_order_;
      host_.warn("wheel: message at t=" + std::to_string(w.t) +
                 " ns is not after the previous one (" + std::to_string(t_last_) + " ns); skipped");
      return;
    }
    const double dt = (w.t - t_last_) * kNsToS;
    if (dt > params_.max_gap_s) {
      ++num_gaps_;
      host_.warn(fmt("wheel: %.3f s gap in wheel messages (max_gap_s %.3f); interval restarted", dt,
                     params_.max_gap_s));
      processPending(w.t, false);
      restart(w.t, twist);
      return;
    }
    integrator_.integrate(twist, dt);
    t_last_ = w.t;
    processPending(w.t, false);
    if ((w.t - t0_) * kNsToS >= params_.min_interval_s - 1e-9) {
      emitFactor(w.t);
      restart(w.t, twist);
    }
  }

  void stop() override {
    processPending(t_last_, true);
    host_.info("wheel: " + std::to_string(num_factors_) + " factors submitted, " +
               std::to_string(num_rejected_) + " rejected by the host, " +
               std::to_string(num_slip_factors_) + " with slip-inflated covariance, " +
               std::to_string(num_unchecked_) + " without an IMU prediction to check, " +
               std::to_string(num_gaps_) + " gaps, " + std::to_string(num_out_of_order_) +
               " out-of-order messages");
  }

 private:
  void bindSensor(const std::string& sensor) {
    if (!sensor_.empty()) {
      if (sensor != sensor_)
        throw PluginError("wheel: one instance integrates one wheel sensor; got '" + sensor +
                              "' after '" + sensor_ + "'",
                          SOD_INVALID_ARGUMENT);
      return;
    }
    T_B_S_ = poseFromAbi(host_.extrinsic(sensor));
    sensor_ = sensor;
  }

  BodyTwist toTwist(const sod_wheel_odometry& w) const {
    return calibrated(rawTwist(w), params_.calibration);
  }

  BodyTwist rawTwist(const sod_wheel_odometry& w) const {
    BodyTwist twist;
    if (w.kind == SOD_WHEEL_BODY_TWIST) {
      if (!allFinite(w.linear, 3) || !allFinite(w.angular, 3) || !allFinite(w.covariance, 36))
        throw PluginError("wheel: non-finite twist at t=" + std::to_string(w.t) + " ns",
                          SOD_INVALID_ARGUMENT);
      twist.v_S = Eigen::Vector3d(w.linear[0], w.linear[1], w.linear[2]);
      twist.w_S = Eigen::Vector3d(w.angular[0], w.angular[1], w.angular[2]);
      twist.covariance =
          Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(w.covariance);
      for (int i = 0; i < 6; ++i)
        if (twist.covariance(i, i) < 0.0)
          throw PluginError(
              "wheel: twist covariance has a negative diagonal at t=" + std::to_string(w.t) + " ns",
              SOD_INVALID_ARGUMENT);
      return twist;
    }
    if (w.kind == SOD_WHEEL_ENCODERS) {
      if (!(params_.wheel_radius_m > 0.0) || !(params_.track_width_m > 0.0))
        throw PluginError(
            "wheel: encoder speeds received but params/wheel_radius_m and params/track_width_m "
            "are not set",
            SOD_INVALID_ARGUMENT);
      if (!std::isfinite(w.wheel_speed_left) || !std::isfinite(w.wheel_speed_right))
        throw PluginError("wheel: non-finite wheel speed at t=" + std::to_string(w.t) + " ns",
                          SOD_INVALID_ARGUMENT);
      return twistFromEncoders(w.wheel_speed_left, w.wheel_speed_right, params_.wheel_radius_m,
                               params_.track_width_m);
    }
    throw PluginError("wheel: unknown wheel message kind " + std::to_string(int(w.kind)),
                      SOD_UNSUPPORTED);
  }

  void restart(sod_time_ns t, const BodyTwist& twist) {
    integrator_.reset(twist);
    t0_ = t;
    t_last_ = t;
    running_ = true;
  }

  // A finished interval waits here until the IMU prediction covers t1: in replay the wheel
  // message at t1 usually arrives before the IMU sample after t1, so predictState(t1) would
  // still be SOD_UNAVAILABLE.
  struct PendingFactor {
    sod_time_ns t0, t1;
    Pose T_B0_B1;
    Matrix6 P_B;
  };

  void emitFactor(sod_time_ns t1) {
    PendingFactor p{t0_, t1, Pose(), Matrix6::Zero()};
    sensorToBody(integrator_.T_S0_S(), integrator_.factorCovariance(), T_B_S_, &p.T_B0_B1, &p.P_B);
    pending_.push_back(p);
    processPending(t1, false);
  }

  // Checks and submits pending factors in order. A factor whose prediction is still missing
  // after slip/max_delay_s (or at stop) goes out unchecked with the current slip inflation.
  void processPending(sod_time_ns now, bool flush) {
    while (!pending_.empty()) {
      PendingFactor& p = pending_.front();
      double inflation = 1.0;
      if (params_.slip.enabled) {
        double d2 = 0.0, d2_wheel = 0.0;
        Pose T_pred;
        if (predictRelative(p.t0, p.t1, &T_pred, &d2, &d2_wheel, p.T_B0_B1, p.P_B)) {
          inflation = applySlipVerdict(p, T_pred, d2, d2_wheel);
        } else if (flush || (now - p.t1) * kNsToS > params_.slip.max_delay_s) {
          ++num_unchecked_;
          inflation = slip_.slipping() ? last_inflation_ : 1.0;
        } else {
          return;  // wait for the IMU
        }
      }
      submit(p.t0, p.t1, p.T_B0_B1, inflation * p.P_B);
      pending_.pop_front();
    }
  }

  void submit(sod_time_ns t0, sod_time_ns t1, const Pose& T_B0_B1, const Matrix6& P_B) {
    sod_factor f = makeFactor(SOD_FACTOR_RELATIVE_POSE);
    f.t0 = t0;
    f.t1 = t1;
    const Eigen::Quaterniond qn = Eigen::Quaterniond(T_B0_B1.R).normalized();
    for (int i = 0; i < 3; ++i) f.translation[i] = T_B0_B1.t[i];
    for (int i = 0; i < 4; ++i) f.rotation[i] = qn.coeffs()[i];  // (x, y, z, w)
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(f.covariance) = P_B;
    const int32_t st = host_.submit(f);
    if (st == SOD_OK) {
      ++num_factors_;
    } else {
      ++num_rejected_;
      // SOD_UNAVAILABLE (before the core's initialisation, after the input's end) is expected
      // and counted by the host (report.json, the run's summary); only an invalid factor warns.
      if (st != SOD_UNAVAILABLE)
        host_.warn("wheel: factor [" + std::to_string(t0) + ", " + std::to_string(t1) +
                   "] ns rejected by the host (status " + std::to_string(st) + ")");
    }
  }

  // IMU-predicted T_B0_B1 and the squared Mahalanobis distance of the wheel factor from it,
  // under both covariances (d2) and under the wheel's alone (d2_wheel); false while the host
  // cannot predict both ends. The prediction is the state at t0 carried by the preintegrated IMU
  // (imuRelativePose); a host without preintegration gets the two predicted states' difference.
  bool predictRelative(sod_time_ns t0, sod_time_ns t1, Pose* T_pred, double* d2, double* d2_wheel,
                       const Pose& T_wheel, const Matrix6& P_wheel) const {
    sod_imu_state s0, s1;
    if (!host_.predictState(t0, &s0) || !host_.predictState(t1, &s1)) return false;
    if (!allFinite(s0.covariance, 225) || !allFinite(s1.covariance, 225) || !allFinite(s0.p_W, 3) ||
        !allFinite(s1.p_W, 3) || !allFinite(s0.q_WB, 4) || !allFinite(s1.q_WB, 4))
      return false;
    Matrix6 P_pred;
    sod_imu_delta delta{};
    delta.struct_size = sizeof(delta);
    if (host_.preintegrate(t0, t1, &delta) && allFinite(delta.covariance, 81) &&
        allFinite(delta.alpha, 3) && allFinite(delta.gamma, 4) && allFinite(s0.v_W, 3)) {
      imuRelativePose(stateAtT0(s0), deltaOf(delta, t0, t1), T_pred, &P_pred);
    } else {
      predictedRelativePose(stateToPose(s0), stateCovariance(s0), stateToPose(s1),
                            stateCovariance(s1), T_pred, &P_pred);
    }
    *d2 = mahalanobisSquared(T_wheel, P_wheel, *T_pred, P_pred);
    *d2_wheel = mahalanobisSquared(T_wheel, P_wheel, *T_pred, Matrix6::Zero());
    return true;
  }

  // Feeds the slip detector; reports health changes; returns the covariance inflation.
  double applySlipVerdict(const PendingFactor& p, const Pose& T_pred, double d2, double d2_wheel) {
    const Pose& T_wheel = p.T_B0_B1;
    const sod_time_ns t1 = p.t1;
    const SlipDetector::Verdict v = slip_.update(d2, d2_wheel);
    last_inflation_ = v.inflation;
    if (v.slipping) ++num_slip_factors_;
    if (v.changed) {
      if (v.slipping) {
        host_.reportHealth(
            SOD_HEALTH_DEGRADED, t1,
            fmt("wheel slip: wheels moved %.3f m / %.3f rad, IMU predicts %.3f m / %.3f rad",
                T_wheel.t.norm(), logSO3(T_wheel.R).norm(), T_pred.t.norm(),
                logSO3(T_pred.R).norm()) +
                fmt(" (Mahalanobis d^2 %.1f > gate %.1f); covariance x%.0f", d2,
                    params_.slip.gate_chi2, v.inflation));
      } else {
        host_.reportHealth(SOD_HEALTH_OK, t1,
                           "wheel: consistent with the IMU again for " +
                               std::to_string(params_.slip.recovery_factors) + " factors");
      }
    }
    return v.inflation;
  }

  static Pose stateToPose(const sod_imu_state& s) {
    Pose p;
    p.R = Eigen::Quaterniond(s.q_WB[3], s.q_WB[0], s.q_WB[1], s.q_WB[2])
              .normalized()
              .toRotationMatrix();
    p.t = Eigen::Vector3d(s.p_W[0], s.p_W[1], s.p_W[2]);
    return p;
  }
  static ImuStateAtT0 stateAtT0(const sod_imu_state& s) {
    ImuStateAtT0 x;
    x.T_W_B = stateToPose(s);
    x.v_W = Eigen::Vector3d(s.v_W[0], s.v_W[1], s.v_W[2]);
    x.b_a = Eigen::Vector3d(s.b_a[0], s.b_a[1], s.b_a[2]);
    x.b_g = Eigen::Vector3d(s.b_g[0], s.b_g[1], s.b_g[2]);
    x.P = Eigen::Map<const Eigen::Matrix<double, 15, 15, Eigen::RowMajor>>(s.covariance);
    return x;
  }
  static ImuDelta deltaOf(const sod_imu_delta& d, sod_time_ns t0, sod_time_ns t1) {
    using M3 = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>;
    using V3 = Eigen::Map<const Eigen::Vector3d>;
    ImuDelta x;
    x.dt = (t1 - t0) * kNsToS;
    x.alpha = V3(d.alpha);
    x.gamma = Eigen::Quaterniond(d.gamma[3], d.gamma[0], d.gamma[1], d.gamma[2])
                  .normalized()
                  .toRotationMatrix();
    // The ABI's 9x9 is over [alpha, gamma, beta]: its top-left 6x6 is [alpha, gamma].
    x.cov_alpha_gamma = Eigen::Map<const Eigen::Matrix<double, 9, 9, Eigen::RowMajor>>(d.covariance)
                            .block<6, 6>(0, 0);
    x.b_a_lin = V3(d.bias_a);
    x.b_g_lin = V3(d.bias_g);
    x.d_alpha_d_ba = M3(d.d_alpha_d_ba);
    x.d_alpha_d_bg = M3(d.d_alpha_d_bg);
    x.d_gamma_d_bg = M3(d.d_gamma_d_bg);
    x.g_W = V3(d.gravity_W);
    return x;
  }
  static Matrix6 stateCovariance(const sod_imu_state& s) {
    return Eigen::Map<const Eigen::Matrix<double, 15, 15, Eigen::RowMajor>>(s.covariance)
        .block<6, 6>(0, 0);
  }

  Host host_;
  WheelParams params_;
  WheelOdometryIntegrator integrator_;
  SlipDetector slip_;
  std::string sensor_;
  Pose T_B_S_;
  bool running_ = false;
  sod_time_ns t0_ = 0, t_last_ = 0;
  double last_inflation_ = 1.0;
  std::deque<PendingFactor> pending_;
  long num_factors_ = 0, num_rejected_ = 0, num_slip_factors_ = 0, num_gaps_ = 0,
       num_out_of_order_ = 0, num_unchecked_ = 0;
};

}  // namespace superodom::wheel

SUPERODOM_REGISTER_PLUGIN(
    superodom::wheel::WheelOdometryPlugin, "wheel", "1.0.0",
    "wheel odometry: relative-pose factors with slip detection against the IMU", SOD_MEAS_WHEEL,
    SOD_FACTOR_RELATIVE_POSE)
