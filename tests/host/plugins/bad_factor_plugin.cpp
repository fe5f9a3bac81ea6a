// Test-only plugin that, every 0.1 s of IMU time, submits one NaN factor, one factor with a
// non-positive-definite covariance and one valid zero-velocity factor. The host must reject the
// first two with a logged reason and keep running; the valid one must go through.
// It also throws from on_measurement when params say so, to test the exception barrier there,
// and with "bad_products": true publishes (ABI 1.2) a point cloud with a NaN coordinate and one
// in a frame nobody knows, which the host must refuse and plugin-check must fail.
#include <superodom/plugin.hpp>

#include <cmath>
#include <limits>

class BadFactorPlugin : public superodom::Plugin {
 public:
  BadFactorPlugin(const superodom::Host& host, const std::string& params)
      : host_(host),
        throw_on_measurement_(params.find("\"throw\": true") != std::string::npos),
        bad_products_(params.find("\"bad_products\": true") != std::string::npos) {}

  void onImu(const std::string&, const sod_imu_sample& s) override {
    if (throw_on_measurement_) throw std::runtime_error("measurement handler failed on purpose");
    if (last_ != 0 && s.t - last_ < 100'000'000) return;
    last_ = s.t;
    sod_factor nan_factor = superodom::makeFactor(SOD_FACTOR_BODY_VELOCITY);
    nan_factor.t1 = s.t;
    nan_factor.translation[0] = std::numeric_limits<double>::quiet_NaN();
    for (int i = 0; i < 3; ++i) nan_factor.covariance[i * 6 + i] = 1e-2;
    host_.submit(nan_factor);

    sod_factor not_pd = superodom::makeFactor(SOD_FACTOR_BODY_VELOCITY);
    not_pd.t1 = s.t;
    not_pd.covariance[0] = 1e-2;
    not_pd.covariance[7] = -1e-2;  // negative variance
    not_pd.covariance[14] = 1e-2;
    host_.submit(not_pd);

    sod_factor good = superodom::makeFactor(SOD_FACTOR_BODY_VELOCITY);
    good.t1 = s.t;
    for (int i = 0; i < 3; ++i) good.covariance[i * 6 + i] = 1.0;
    host_.submit(good);

    if (bad_products_ && host_.wantsProduct("points")) {
      const float nan_point[3] = {0.0f, std::numeric_limits<float>::quiet_NaN(), 1.0f};
      host_.publishPointCloud("points", "B", s.t, nan_point, 1);
      const float point[3] = {1.0f, 2.0f, 3.0f};
      host_.publishPointCloud("points", "nowhere", s.t, point, 1);
    }
  }

 private:
  superodom::Host host_;
  bool throw_on_measurement_;
  bool bad_products_;
  sod_time_ns last_ = 0;
};

SUPERODOM_REGISTER_PLUGIN(BadFactorPlugin, "bad_factor", "0.0.1", "test: emits invalid factors",
                          SOD_MEAS_IMU, SOD_FACTOR_BODY_VELOCITY)
