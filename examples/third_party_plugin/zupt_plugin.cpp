// Zero-velocity update (ZUPT) plugin: an example of a third-party superodom plugin, built out
// of tree against the installed SDK.
//
// While the IMU is at rest, its specific force equals -g (in B) and its angular rate is zero,
// up to noise. Over a sliding window of N samples we compute the test statistic of the
// stance-hypothesis detector of Skog et al. (2010, "Zero-velocity detection — an algorithm
// evaluation", the angular-rate-energy + acceleration-moving-variance family):
//
//   T = 1/N * sum_k ( ||a_k - g * mean(a)/||mean(a)|| ||^2 / sigma_a^2 + ||w_k||^2 / sigma_g^2 )
//
// and declare "static" when T < threshold. While static, the plugin emits one body-velocity
// factor v_B = 0 per `interval_s`, whose covariance is (velocity_sigma)^2 * I. The core fuses it
// like any other factor: it bounds the velocity drift of the IMU and makes biases observable.
#include <superodom/plugin.hpp>

#include <cmath>
#include <cstdlib>
#include <deque>
#include <sstream>
#include <string>

namespace {

// A tiny reader for a flat JSON object of numbers, so this example needs nothing but the SDK.
// (In-tree plugins use nlohmann-json; any JSON library works.)
double numberParam(const std::string& json, const std::string& key, double fallback) {
  const std::string quoted = "\"" + key + "\"";
  const size_t k = json.find(quoted);
  if (k == std::string::npos) return fallback;
  const size_t colon = json.find(':', k + quoted.size());
  if (colon == std::string::npos)
    throw superodom::PluginError("params: '" + key + "' has no value");
  char* end = nullptr;
  const double v = std::strtod(json.c_str() + colon + 1, &end);
  if (end == json.c_str() + colon + 1 || !std::isfinite(v))
    throw superodom::PluginError("params/" + key + ": expected a number", SOD_INVALID_ARGUMENT);
  return v;
}

struct Sample {
  sod_time_ns t;
  double a[3], w[3];
};

}  // namespace

class ZuptPlugin : public superodom::Plugin {
 public:
  ZuptPlugin(const superodom::Host& host, const std::string& params) : host_(host) {
    window_s_ = numberParam(params, "window_s", 0.25);
    threshold_ = numberParam(params, "threshold", 3.0);
    sigma_a_ = numberParam(params, "acc_sigma", 0.05);              // [m/s^2] accel noise at rest
    sigma_g_ = numberParam(params, "gyro_sigma", 0.005);            // [rad/s] gyro noise at rest
    velocity_sigma_ = numberParam(params, "velocity_sigma", 0.01);  // [m/s]
    interval_s_ = numberParam(params, "interval_s", 0.1);
    if (window_s_ <= 0 || threshold_ <= 0 || sigma_a_ <= 0 || sigma_g_ <= 0 ||
        velocity_sigma_ <= 0 || interval_s_ <= 0)
      throw superodom::PluginError("params: every value must be positive", SOD_INVALID_ARGUMENT);
  }

  void onImu(const std::string&, const sod_imu_sample& s) override {
    if (!window_.empty() && s.t <= window_.back().t) return;  // time must move forward
    window_.push_back({s.t, {s.acc[0], s.acc[1], s.acc[2]}, {s.gyro[0], s.gyro[1], s.gyro[2]}});
    const sod_time_ns span = static_cast<sod_time_ns>(window_s_ * 1e9);
    while (window_.size() > 2 && window_.back().t - window_.front().t > span) window_.pop_front();
    if (window_.back().t - window_.front().t < span * 9 / 10) return;  // window not full yet

    const bool now_static = statistic() < threshold_;
    if (now_static != static_) {
      static_ = now_static;
      host_.debug(static_ ? "zero velocity detected" : "motion detected");
    }
    if (!static_) return;
    const sod_time_ns interval = static_cast<sod_time_ns>(interval_s_ * 1e9);
    if (last_emit_ != 0 && s.t - last_emit_ < interval) return;
    last_emit_ = s.t;
    sod_factor f = superodom::makeFactor(SOD_FACTOR_BODY_VELOCITY);
    f.t1 = s.t;
    const double var = velocity_sigma_ * velocity_sigma_;
    for (int i = 0; i < 3; ++i) f.covariance[i * 6 + i] = var;
    host_.submit(f);
  }

 private:
  double statistic() const {
    double mean[3] = {0, 0, 0};
    for (const auto& s : window_)
      for (int i = 0; i < 3; ++i) mean[i] += s.a[i] / window_.size();
    const double norm = std::sqrt(mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]);
    if (norm < 1e-6) return 1e9;
    const double g = 9.81;
    double sum = 0;
    for (const auto& s : window_) {
      double ea = 0, ew = 0;
      for (int i = 0; i < 3; ++i) {
        const double d = s.a[i] - g * mean[i] / norm;
        ea += d * d;
        ew += s.w[i] * s.w[i];
      }
      sum += ea / (sigma_a_ * sigma_a_) + ew / (sigma_g_ * sigma_g_);
    }
    return sum / window_.size();
  }

  superodom::Host host_;
  double window_s_, threshold_, sigma_a_, sigma_g_, velocity_sigma_, interval_s_;
  std::deque<Sample> window_;
  bool static_ = false;
  sod_time_ns last_emit_ = 0;
};

SUPERODOM_REGISTER_PLUGIN(ZuptPlugin, "zupt", "1.0.0",
                          "zero-velocity updates from IMU stance detection (example plugin)",
                          SOD_MEAS_IMU, SOD_FACTOR_BODY_VELOCITY)
