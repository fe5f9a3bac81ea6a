// The gps plugin through its C ABI (dlopen of the built module, fake host), and a replay of the
// real NavSatFix stream of robot_localization's test1.bag (gps_fix.csv).
#include <gtest/gtest.h>

#include <GeographicLib/LocalCartesian.hpp>
#include <cmath>
#include <fstream>
#include <memory>
#include <sstream>

#include "tests/wheel/fake_host.h"

namespace superodom::test {
namespace {

constexpr sod_time_ns kSecond = 1000000000;
constexpr const char* kSensor = "gps";
// Near the robot_localization test site (data README).
constexpr double kLat0 = 42.3758120, kLon0 = -71.1473947, kAlt0 = 7.3;

sod_gnss_fix makeFix(double t_s, double lat, double lon, double alt, int32_t status = 1) {
  sod_gnss_fix f;
  std::memset(&f, 0, sizeof(f));
  f.struct_size = sizeof(f);
  f.t = static_cast<sod_time_ns>(std::llround(t_s * 1e9));
  f.status = status;
  f.latitude_deg = lat;
  f.longitude_deg = lon;
  f.altitude_m = alt;
  f.covariance_type = SOD_GNSS_COV_DIAGONAL_KNOWN;
  f.position_covariance[0] = f.position_covariance[4] = 0.81;
  f.position_covariance[8] = 3.24;
  return f;
}

// The fix whose ENU coordinates about the origin are `enu`.
sod_gnss_fix fixAtEnu(double t_s, const Eigen::Vector3d& enu, int32_t status = 1) {
  const GeographicLib::LocalCartesian lc(kLat0, kLon0, kAlt0);
  double lat, lon, alt;
  lc.Reverse(enu.x(), enu.y(), enu.z(), lat, lon, alt);
  return makeFix(t_s, lat, lon, alt, status);
}

std::string originParams(const std::string& extra = "") {
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                R"({"origin": {"latitude_deg": %.9f, "longitude_deg": %.9f, "altitude_m": %.3f})",
                kLat0, kLon0, kAlt0);
  return std::string(buf) + (extra.empty() ? "" : ", " + extra) + "}";
}

Eigen::Matrix3d cov3(const sod_factor& f) { return factorCovariance(f).topLeftCorner<3, 3>(); }

class GpsPluginTest : public ::testing::Test {
 protected:
  void SetUp() override {
    plugin_ = std::make_unique<LoadedPlugin>(SUPERODOM_GPS_PLUGIN_PATH);
    host_.extrinsics[kSensor] =
        makePose(Eigen::Vector3d(0.1, -0.2, 0.9), Eigen::Quaterniond::Identity());
  }
  void create(const std::string& params) {
    ASSERT_EQ(plugin_->create(host_, params), SOD_OK) << plugin_->error();
  }
  void send(const sod_gnss_fix& f) {
    ASSERT_EQ(plugin_->send(SOD_MEAS_GNSS, kSensor, &f), SOD_OK) << plugin_->error();
  }
  FakeHost host_;
  std::unique_ptr<LoadedPlugin> plugin_;
};

TEST_F(GpsPluginTest, Descriptor) {
  const sod_plugin_descriptor& d = plugin_->descriptor();
  EXPECT_STREQ(d.id, "gps");
  EXPECT_TRUE(d.consumes & SOD_MEAS_GNSS);
  EXPECT_EQ(d.emits, static_cast<uint32_t>(SOD_FACTOR_ABSOLUTE_POSITION));
}

TEST_F(GpsPluginTest, EnuConversionMatchesGeographicLibAndALocalApproximation) {
  create(originParams());
  const Eigen::Vector3d points[] = {
      {0, 0, 0}, {100, 0, 0}, {0, -150, 0}, {35.5, 80.25, -2.5}, {-1200, 900, 40}};
  for (size_t k = 0; k < 5; ++k) send(fixAtEnu(k * 0.4, points[k]));
  ASSERT_EQ(host_.factors.size(), 5u);
  for (size_t k = 0; k < 5; ++k) {
    EXPECT_LT((factorTranslation(host_.factors[k]) - points[k]).norm(), 1e-6) << k;
    EXPECT_EQ(host_.factors[k].frame, SOD_FRAME_ENU);
    EXPECT_EQ(host_.factors[k].kind, static_cast<uint32_t>(SOD_FACTOR_ABSOLUTE_POSITION));
  }
  // Independent of GeographicLib: small offsets in latitude/longitude scale by the WGS-84
  // meridian radius M and prime-vertical radius N at the origin (second-order error ~d^2/R).
  const double a = 6378137.0, f = 1 / 298.257223563, e2 = f * (2 - f);
  const double phi = kLat0 * M_PI / 180, s2 = std::sin(phi) * std::sin(phi);
  const double N = a / std::sqrt(1 - e2 * s2), M = a * (1 - e2) / std::pow(1 - e2 * s2, 1.5);
  host_.factors.clear();
  const double dlat = 0.0009, dlon = -0.0012;  // about 100 m north, 99 m west
  send(makeFix(10.0, kLat0 + dlat, kLon0, kAlt0));
  send(makeFix(10.4, kLat0, kLon0 + dlon, kAlt0 + 2.0));
  ASSERT_EQ(host_.factors.size(), 2u);
  const Eigen::Vector3d north = factorTranslation(host_.factors[0]);
  const Eigen::Vector3d west = factorTranslation(host_.factors[1]);
  EXPECT_NEAR(north.y(), dlat * M_PI / 180 * (M + kAlt0), 0.01);
  EXPECT_NEAR(north.x(), 0.0, 1e-6);
  EXPECT_NEAR(west.x(), dlon * M_PI / 180 * (N + kAlt0) * std::cos(phi), 0.01);
  EXPECT_NEAR(west.z(), 2.0, 0.01);  // the curvature drop over 99 m is < 1 mm
}

TEST_F(GpsPluginTest, FirstUsableFixIsTheOriginAndLeverArmIsPassed) {
  create(R"({"min_status": 1})");
  send(fixAtEnu(0.0, {50, 50, 0}, SOD_GNSS_FIX));  // status 0 < 1: skipped, not the origin
  send(fixAtEnu(0.4, {10, 20, 1}));
  send(fixAtEnu(0.8, {13, 24, 1}));
  ASSERT_EQ(host_.factors.size(), 2u);
  EXPECT_LT(factorTranslation(host_.factors[0]).norm(), 1e-9);
  EXPECT_LT((factorTranslation(host_.factors[1]) - Eigen::Vector3d(3, 4, 0)).norm(), 1e-3);
  for (const sod_factor& f : host_.factors) {
    EXPECT_DOUBLE_EQ(f.point_B[0], 0.1);
    EXPECT_DOUBLE_EQ(f.point_B[1], -0.2);
    EXPECT_DOUBLE_EQ(f.point_B[2], 0.9);
    EXPECT_EQ(f.t0, f.t1);
  }
}

TEST_F(GpsPluginTest, FixesBelowMinStatusAreSkippedAndCounted) {
  create(originParams(R"("min_status": 1, "outage_timeout_s": 100.0)"));
  send(fixAtEnu(0.0, {0, 0, 0}, SOD_GNSS_NO_FIX));
  send(fixAtEnu(0.4, {0, 0, 0}, SOD_GNSS_FIX));
  send(fixAtEnu(0.8, {1, 0, 0}, SOD_GNSS_SBAS_FIX));
  send(fixAtEnu(1.2, {2, 0, 0}, SOD_GNSS_GBAS_FIX));
  ASSERT_EQ(host_.factors.size(), 2u);
  EXPECT_EQ(host_.factors[0].t1, 800 * kSecond / 1000);
  ASSERT_EQ(plugin_->stop(), SOD_OK);
  EXPECT_TRUE(host_.logged("2 status < 1")) << host_.logs.back().message;
}

TEST_F(GpsPluginTest, OutageWindowIsHonouredWithHealthReports) {
  create(originParams(R"("outage_start_s": 10.0, "outage_end_s": 20.0, "outage_timeout_s": 2.0)"));
  const double t_first = 1000.0;  // window is relative to the first fix, not to t = 0
  for (int k = 0; k <= 100; ++k) send(fixAtEnu(t_first + 0.4 * k, {0.4 * k, 0, 0}));
  for (const sod_factor& f : host_.factors) {
    const double t = f.t1 * 1e-9 - t_first;
    EXPECT_TRUE(t < 10.0 - 1e-6 || t > 20.0 + 1e-6) << t;
  }
  EXPECT_EQ(host_.factors.size(), 101u - 26u);  // the 26 fixes at 10.0, 10.4, ..., 20.0 dropped
  ASSERT_EQ(host_.health.size(), 2u);
  EXPECT_EQ(host_.health[0].state, SOD_HEALTH_FAILED);
  // Last good fix at 9.6 s; the first fix more than 2 s later is the one at 12.0 s.
  EXPECT_NEAR(host_.health[0].t * 1e-9 - t_first, 12.0, 1e-6);
  EXPECT_NE(host_.health[0].reason.find("no usable fix"), std::string::npos);
  EXPECT_EQ(host_.health[1].state, SOD_HEALTH_OK);
  EXPECT_NEAR(host_.health[1].t * 1e-9 - t_first, 20.4, 1e-6);
  EXPECT_TRUE(host_.rejections.empty());
}

TEST_F(GpsPluginTest, SilentReceiverIsNoticedThroughTheImuClock) {
  create(originParams(R"("outage_timeout_s": 1.0)"));
  send(fixAtEnu(0.0, {0, 0, 0}));
  sod_imu_sample s;
  std::memset(&s, 0, sizeof(s));
  s.struct_size = sizeof(s);
  for (int k = 1; k <= 300; ++k) {  // 3 s of 100 Hz IMU, no GNSS at all
    s.t = k * kSecond / 100;
    ASSERT_EQ(plugin_->send(SOD_MEAS_IMU, "imu", &s), SOD_OK);
  }
  ASSERT_EQ(host_.health.size(), 1u);
  EXPECT_EQ(host_.health[0].state, SOD_HEALTH_FAILED);
  EXPECT_EQ(host_.health[0].t, 101 * kSecond / 100);
  send(fixAtEnu(3.0, {1, 0, 0}));
  ASSERT_EQ(host_.health.size(), 2u);
  EXPECT_EQ(host_.health[1].state, SOD_HEALTH_OK);
}

TEST_F(GpsPluginTest, CovarianceFromTheFixOrTheFallback) {
  create(originParams(R"("unknown_sigma_horizontal_m": 4.0, "unknown_sigma_vertical_m": 8.0,
                         "min_sigma_m": 0.05)"));
  sod_gnss_fix f = fixAtEnu(0.0, {0, 0, 0});
  f.covariance_type = SOD_GNSS_COV_KNOWN;
  const double full[9] = {1.0, 0.3, 0.1, 0.3, 2.0, 0.2, 0.1, 0.2, 4.0};
  std::memcpy(f.position_covariance, full, sizeof(full));
  send(f);
  f.t += kSecond;
  f.covariance_type = SOD_GNSS_COV_DIAGONAL_KNOWN;
  send(f);
  f.t += kSecond;
  f.covariance_type = SOD_GNSS_COV_UNKNOWN;
  send(f);
  f.t += kSecond;
  f.covariance_type = SOD_GNSS_COV_APPROXIMATED;
  std::memset(f.position_covariance, 0, sizeof(f.position_covariance));
  send(f);
  f.t += kSecond;
  f.position_covariance[0] = f.position_covariance[4] = 1e-6;  // RTK-like, below the floor
  f.position_covariance[8] = 4e-6;
  send(f);
  ASSERT_EQ(host_.factors.size(), 5u);
  EXPECT_TRUE(cov3(host_.factors[0]).isApprox(Eigen::Map<const Eigen::Matrix3d>(full), 1e-12));
  EXPECT_TRUE(cov3(host_.factors[1])
                  .isApprox(Eigen::Vector3d(1, 2, 4).asDiagonal().toDenseMatrix(), 1e-12));
  const Eigen::Matrix3d fallback = Eigen::Vector3d(16, 16, 64).asDiagonal();
  EXPECT_TRUE(cov3(host_.factors[2]).isApprox(fallback, 1e-12));
  EXPECT_TRUE(cov3(host_.factors[3]).isApprox(fallback, 1e-12));
  EXPECT_TRUE(cov3(host_.factors[4]).isApprox(Eigen::Matrix3d::Identity() * 0.0025, 1e-12));
  EXPECT_TRUE(host_.rejections.empty());
}

TEST_F(GpsPluginTest, AnAsymmetricCovarianceIsSymmetrisedExactly) {
  // A receiver driver that fills the two triangles differently: the factor carries their mean.
  // (Symmetrising in place, P = 0.5 (P + P^T), would read coefficients already overwritten.)
  create(originParams(R"("min_sigma_m": 0.05)"));
  sod_gnss_fix f = fixAtEnu(0.0, {0, 0, 0});
  f.covariance_type = SOD_GNSS_COV_KNOWN;
  const double asymmetric[9] = {1.0, 0.4, 0.2, 0.0, 2.0, 0.6, 0.0, 0.2, 4.0};
  std::memcpy(f.position_covariance, asymmetric, sizeof(asymmetric));
  send(f);
  ASSERT_EQ(host_.factors.size(), 1u);
  Eigen::Matrix3d expected;
  expected << 1.0, 0.2, 0.1, 0.2, 2.0, 0.4, 0.1, 0.4, 4.0;
  const Eigen::Matrix3d P = cov3(host_.factors[0]);
  EXPECT_TRUE(P.isApprox(expected, 1e-15));
  EXPECT_EQ(P, P.transpose());
}

TEST_F(GpsPluginTest, VerticalFloorRaisesOnlyTheUpAxis) {
  create(originParams(R"("min_sigma_vertical_m": 30.0)"));
  sod_gnss_fix f = fixAtEnu(0.0, {0, 0, 0});
  f.covariance_type = SOD_GNSS_COV_DIAGONAL_KNOWN;
  const double diag[9] = {0.81, 0, 0, 0, 0.81, 0, 0, 0, 3.24};  // the Husky receiver's
  std::memcpy(f.position_covariance, diag, sizeof(diag));
  send(f);
  ASSERT_EQ(host_.factors.size(), 1u);
  EXPECT_TRUE(
      cov3(host_.factors[0])
          .isApprox(Eigen::Vector3d(0.81, 0.81, 900.0).asDiagonal().toDenseMatrix(), 1e-12));
}

TEST_F(GpsPluginTest, JumpCheckSkipsImplausibleFixes) {
  create(originParams(R"("max_speed_mps": 5.0, "max_consecutive_jumps": 3)"));
  send(fixAtEnu(0.0, {0, 0, 0}));
  send(fixAtEnu(0.4, {1, 0, 0}));
  send(fixAtEnu(0.8, {80, 0, 0}));  // 79 m in 0.4 s: skipped
  EXPECT_TRUE(host_.logged("jumps"));
  send(fixAtEnu(1.2, {3, 0, 0}));
  ASSERT_EQ(host_.factors.size(), 3u);
  EXPECT_NEAR(factorTranslation(host_.factors[2]).x(), 3.0, 1e-6);
  // A persistent shift (e.g. a bad reference before) is accepted after 3 rejections.
  for (int k = 0; k < 4; ++k) send(fixAtEnu(1.6 + 0.4 * k, {200, 0, 0}));
  ASSERT_EQ(host_.factors.size(), 4u);
  EXPECT_NEAR(factorTranslation(host_.factors[3]).x(), 200.0, 1e-6);
}

TEST_F(GpsPluginTest, BadFixesAreLoggedNotFatal) {
  create(originParams());
  send(makeFix(0.0, NAN, kLon0, kAlt0));
  send(makeFix(0.4, 95.0, kLon0, kAlt0));
  EXPECT_TRUE(host_.factors.empty());
  EXPECT_TRUE(host_.logged("invalid fix"));
  sod_gnss_fix f = makeFix(0.8, kLat0, kLon0, kAlt0);
  EXPECT_EQ(plugin_->send(SOD_MEAS_GNSS, "no_such_sensor", &f), SOD_INVALID_ARGUMENT);
  EXPECT_NE(plugin_->error().find("no_such_sensor"), std::string::npos);
}

TEST_F(GpsPluginTest, ParamErrorsNameTheJsonPath) {
  struct Case {
    const char* params;
    const char* expected;
  } cases[] = {
      {R"({"min_stauts": 1})", "gps: params/min_stauts: unknown key (did you mean 'min_status'?)"},
      {R"({"min_status": "sbas"})", "gps: params/min_status: expected an integer, got string"},
      {R"({"min_status": 7})", "gps: params/min_status: expected a value in [-1, 2], got 7"},
      {R"({"outage_start_s": 5})", "gps: params/outage_end_s: outage_start_s and outage_end_s"},
      {R"({"outage_start_s": 5, "outage_end_s": 4})", "gps: params/outage_end_s: must be >"},
      {R"({"origin": {"latitude_deg": 42}})",
       "gps: params/origin/longitude_deg: required field is missing"},
      {R"({"origin": {"latitude_deg": 42, "longitude_deg": 1, "altitude_m": 0, "h": 1}})",
       "gps: params/origin/h: unknown key"},
      {R"({"origin": 3})", "gps: params/origin: expected an object, got number"},
      {R"({"min_sigma_m": 0})", "gps: params/min_sigma_m: expected a value > 0, got 0"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(plugin_->create(host_, c.params), SOD_INVALID_ARGUMENT) << c.params;
    EXPECT_EQ(plugin_->error().rfind(c.expected, 0), 0u)
        << "params " << c.params << "\n  got: " << plugin_->error() << "\n  want: " << c.expected;
  }
}

// The real receiver: 989 SBAS fixes at 2.5 Hz. The data README gives the extent (about 57 m
// east-west, 146 m north-south) and the last fix 13.4 m E, -1.4 m N of the first.
TEST_F(GpsPluginTest, HuskyBagFixesReproduceTheReportedTrack) {
  const std::string path = std::string(SUPERODOM_SOURCE_DIR) +
                           "/../shared/data/robot_localization_husky_test1/gps_fix.csv";
  std::ifstream in(path);
  ASSERT_TRUE(in) << path;
  create(R"({"min_status": 1})");
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<double> v;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) v.push_back(std::stod(cell));
    sod_gnss_fix f = makeFix(v[0], v[2], v[3], v[4], static_cast<int32_t>(v[5]));
    f.covariance_type = static_cast<int32_t>(v[7]);
    f.position_covariance[0] = v[8];
    f.position_covariance[4] = v[9];
    f.position_covariance[8] = v[10];
    send(f);
    ++n;
  }
  ASSERT_EQ(n, 989);
  ASSERT_EQ(host_.factors.size(), 989u);
  EXPECT_TRUE(host_.health.empty());
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
  for (const sod_factor& f : host_.factors) {
    lo = lo.cwiseMin(factorTranslation(f));
    hi = hi.cwiseMax(factorTranslation(f));
  }
  EXPECT_NEAR(hi.x() - lo.x(), 57.0, 1.0);
  EXPECT_NEAR(hi.y() - lo.y(), 146.0, 1.0);
  const Eigen::Vector3d last = factorTranslation(host_.factors.back());
  EXPECT_NEAR(last.x(), 13.4, 0.1);
  EXPECT_NEAR(last.y(), -1.4, 0.1);
  EXPECT_TRUE(cov3(host_.factors[0])
                  .isApprox(Eigen::Vector3d(0.81, 0.81, 3.24).asDiagonal().toDenseMatrix(), 1e-12));
  std::printf("husky gps: %zu factors, extent E %.1f m x N %.1f m, last fix (%.2f, %.2f) m\n",
              host_.factors.size(), hi.x() - lo.x(), hi.y() - lo.y(), last.x(), last.y());
}

}  // namespace
}  // namespace superodom::test
