// The "gps" plugin: GNSS fixes (WGS-84) to ABSOLUTE_POSITION factors of the antenna in a local
// ENU frame E (GeographicLib::LocalCartesian), with the antenna lever arm from the extrinsic,
// the fix's own covariance, status filtering, outage health and an optional jump check. See
// README.md for the params.
#include <superodom/json_params.hpp>
#include <superodom/plugin.hpp>

#include <GeographicLib/LocalCartesian.hpp>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>

#include "plugins/gps/gnss_position_model.h"

namespace superodom::gps {
namespace {

constexpr double kNsToS = 1e-9;

std::string fmt(const char* format, double a, double b = 0.0, double c = 0.0) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), format, a, b, c);
  return buf;
}

}  // namespace

struct GpsParams {
  int min_status = SOD_GNSS_FIX;  // fixes with a lower status are skipped
  bool has_origin = false;        // else the first usable fix is the origin
  double origin_latitude_deg = 0, origin_longitude_deg = 0, origin_altitude_m = 0;
  GnssCovarianceConfig covariance;
  double outage_timeout_s = 2.0;  // no usable fix for this long -> health FAILED
  // Fixes in [start, end] s after the first received fix are dropped (outage simulation).
  bool has_outage_window = false;
  double outage_start_s = 0, outage_end_s = 0;
  JumpCheckConfig jump;
};

// Reads and validates the params object; every error is "gps: params/<key>: <problem>".
GpsParams parseGpsParams(const std::string& json_text) {
  namespace jp = superodom::json_params;
  const jp::Range positive = jp::Range::greaterThan(0.0), non_negative = jp::Range::atLeast(0.0);
  try {
    const nlohmann::json j = jp::parse(json_text.empty() ? "{}" : json_text, "params");
    jp::Reader r(j, "params");
    GpsParams p;
    // -1 NO_FIX, 0 FIX, 1 SBAS_FIX, 2 GBAS_FIX (sod_gnss_status).
    p.min_status = r.get("min_status", p.min_status, jp::Range{-1, 2});
    if (r.has("origin")) {
      jp::Reader o = r.object("origin");
      p.has_origin = true;
      p.origin_latitude_deg = o.require<double>("latitude_deg", jp::Range{-90, 90});
      p.origin_longitude_deg = o.require<double>("longitude_deg", jp::Range{-180, 180});
      p.origin_altitude_m = o.require<double>("altitude_m");
      o.finish();
    }
    GnssCovarianceConfig& c = p.covariance;
    c.unknown_sigma_horizontal_m =
        r.get("unknown_sigma_horizontal_m", c.unknown_sigma_horizontal_m, positive);
    c.unknown_sigma_vertical_m =
        r.get("unknown_sigma_vertical_m", c.unknown_sigma_vertical_m, positive);
    c.min_sigma_m = r.get("min_sigma_m", c.min_sigma_m, positive);
    c.min_sigma_vertical_m = r.get("min_sigma_vertical_m", c.min_sigma_vertical_m, non_negative);
    p.outage_timeout_s = r.get("outage_timeout_s", p.outage_timeout_s, positive);
    const std::optional<double> start = r.optional<double>("outage_start_s", non_negative);
    const std::optional<double> end = r.optional<double>("outage_end_s", non_negative);
    if (start.has_value() != end.has_value())
      throw jp::ParamError(r.pathOf(start ? "outage_end_s" : "outage_start_s"),
                           "outage_start_s and outage_end_s must be given together");
    if (start) {
      if (!(*end > *start))
        throw jp::ParamError(r.pathOf("outage_end_s"),
                             "must be > outage_start_s (" + std::to_string(*start) + ")");
      p.has_outage_window = true;
      p.outage_start_s = *start;
      p.outage_end_s = *end;
    }
    p.jump.max_speed_mps = r.get("max_speed_mps", p.jump.max_speed_mps, non_negative);
    p.jump.margin_sigmas = r.get("jump_margin_sigmas", p.jump.margin_sigmas, non_negative);
    p.jump.max_consecutive =
        r.get("max_consecutive_jumps", p.jump.max_consecutive, jp::Range::atLeast(0));
    r.finish();
    return p;
  } catch (const jp::ParamError& e) {
    throw PluginError(std::string("gps: ") + e.what(), SOD_INVALID_ARGUMENT);
  }
}

class GpsPlugin : public Plugin {
 public:
  GpsPlugin(const Host& host, const std::string& params_json)
      : host_(host), params_(parseGpsParams(params_json)), jump_(params_.jump) {
    if (params_.has_origin)
      setOrigin(params_.origin_latitude_deg, params_.origin_longitude_deg,
                params_.origin_altitude_m, "configured");
  }

  // IMU samples, when routed here, only serve as a clock: they let an outage be reported
  // while no GNSS message arrives at all.
  void onImu(const std::string&, const sod_imu_sample& s) override { checkOutage(s.t); }

  void onGnss(const std::string& sensor, const sod_gnss_fix& fix) override {
    bindSensor(sensor);
    if (!have_first_) {
      have_first_ = true;
      t_first_ = fix.t;
    }
    ++num_received_;
    if (!std::isfinite(fix.latitude_deg) || !std::isfinite(fix.longitude_deg) ||
        !std::isfinite(fix.altitude_m) || std::abs(fix.latitude_deg) > 90.0 ||
        std::abs(fix.longitude_deg) > 180.0) {
      ++num_invalid_;
      host_.warn(fmt("gps: invalid fix (lat %.9g, lon %.9g, alt %.9g) skipped", fix.latitude_deg,
                     fix.longitude_deg, fix.altitude_m));
      return checkOutage(fix.t);
    }
    if (fix.status < params_.min_status) {
      ++num_low_status_;
      return checkOutage(fix.t);
    }
    const double since_first = (fix.t - t_first_) * kNsToS;
    if (params_.has_outage_window && since_first >= params_.outage_start_s &&
        since_first <= params_.outage_end_s) {
      ++num_in_window_;
      return checkOutage(fix.t);
    }
    if (!origin_) setOrigin(fix.latitude_deg, fix.longitude_deg, fix.altitude_m, "first fix");

    Eigen::Vector3d p_E;
    origin_->Forward(fix.latitude_deg, fix.longitude_deg, fix.altitude_m, p_E.x(), p_E.y(),
                     p_E.z());
    std::string source;
    const Eigen::Matrix3d P = fixCovariance(fix, params_.covariance, &source);
    if (source != "message") ++num_fallback_covariance_;

    double distance = 0, allowed = 0;
    if (!jump_.accept(fix.t * kNsToS, p_E, P, &distance, &allowed)) {
      ++num_jumps_;
      host_.warn(
          fmt("gps: fix jumps %.1f m from the previous one (at most %.1f m plausible); "
              "skipped",
              distance, allowed));
      return checkOutage(fix.t);
    }

    sod_factor f = makeFactor(SOD_FACTOR_ABSOLUTE_POSITION);
    f.t0 = fix.t;
    f.t1 = fix.t;
    f.frame = SOD_FRAME_ENU;
    for (int i = 0; i < 3; ++i) {
      f.translation[i] = p_E[i];
      f.point_B[i] = lever_arm_B_[i];
      for (int j = 0; j < 3; ++j) f.covariance[i * 6 + j] = P(i, j);
    }
    const int32_t st = host_.submit(f);
    if (st != SOD_OK) {
      ++num_rejected_;
      // SOD_UNAVAILABLE (before the core's initialisation) is expected and counted by the host;
      // only an invalid factor warns.
      if (st != SOD_UNAVAILABLE)
        host_.warn("gps: factor at t=" + std::to_string(fix.t) + " ns rejected by the host (status " +
                   std::to_string(st) + ")");
      return checkOutage(fix.t);
    }
    ++num_factors_;
    if (failed_) {
      failed_ = false;
      host_.reportHealth(SOD_HEALTH_OK, fix.t,
                         fmt("gps: usable fixes again after %.1f s",
                             have_good_ ? (fix.t - t_last_good_) * kNsToS : since_first));
    }
    have_good_ = true;
    t_last_good_ = fix.t;
  }

  void stop() override {
    host_.info("gps: " + std::to_string(num_received_) + " fixes received, " +
               std::to_string(num_factors_) + " factors submitted; skipped: " +
               std::to_string(num_low_status_) + " status < " + std::to_string(params_.min_status) +
               ", " + std::to_string(num_in_window_) + " in the outage window, " +
               std::to_string(num_jumps_) + " jumps, " + std::to_string(num_invalid_) +
               " invalid; " + std::to_string(num_rejected_) + " rejected by the host; " +
               std::to_string(num_fallback_covariance_) + " with the fallback covariance");
  }

 private:
  void bindSensor(const std::string& sensor) {
    if (!sensor_.empty()) {
      if (sensor != sensor_)
        throw PluginError("gps: one instance handles one GNSS receiver; got '" + sensor +
                              "' after '" + sensor_ + "'",
                          SOD_INVALID_ARGUMENT);
      return;
    }
    // The antenna's lever arm in B is the translation of T_B_S; its rotation is irrelevant for
    // a position fix.
    const sod_pose T_B_S = host_.extrinsic(sensor);
    for (int i = 0; i < 3; ++i) lever_arm_B_[i] = T_B_S.translation[i];
    if (!std::isfinite(lever_arm_B_[0] + lever_arm_B_[1] + lever_arm_B_[2]))
      throw PluginError("gps: non-finite lever arm for '" + sensor + "'", SOD_INVALID_ARGUMENT);
    sensor_ = sensor;
  }

  void setOrigin(double lat, double lon, double alt, const char* what) {
    origin_ = std::make_unique<GeographicLib::LocalCartesian>(lat, lon, alt);
    host_.info(std::string("gps: ENU origin (") + what + ") " +
               fmt("lat %.9f deg, lon %.9f deg, alt %.3f m", lat, lon, alt));
  }

  // Reports FAILED once no usable fix has been seen for outage_timeout_s.
  void checkOutage(sod_time_ns now) {
    if (failed_ || !have_first_) return;
    const sod_time_ns since = have_good_ ? t_last_good_ : t_first_;
    const double silent_s = (now - since) * kNsToS;
    if (silent_s <= params_.outage_timeout_s) return;
    failed_ = true;
    host_.reportHealth(SOD_HEALTH_FAILED, now,
                       fmt("gps: no usable fix for %.1f s (timeout %.1f s); ", silent_s,
                           params_.outage_timeout_s) +
                           (have_good_ ? "waiting for fixes" : "no usable fix yet"));
  }

  Host host_;
  GpsParams params_;
  JumpCheck jump_;
  std::unique_ptr<GeographicLib::LocalCartesian> origin_;
  std::string sensor_;
  double lever_arm_B_[3] = {0, 0, 0};
  bool have_first_ = false, have_good_ = false, failed_ = false;
  sod_time_ns t_first_ = 0, t_last_good_ = 0;
  long num_received_ = 0, num_factors_ = 0, num_low_status_ = 0, num_in_window_ = 0, num_jumps_ = 0,
       num_invalid_ = 0, num_rejected_ = 0, num_fallback_covariance_ = 0;
};

}  // namespace superodom::gps

SUPERODOM_REGISTER_PLUGIN(superodom::gps::GpsPlugin, "gps", "1.0.0",
                          "GNSS fixes to ENU absolute-position factors of the antenna",
                          SOD_MEAS_GNSS | SOD_MEAS_IMU, SOD_FACTOR_ABSOLUTE_POSITION)
