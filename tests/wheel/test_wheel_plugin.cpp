// The wheel plugin through its C ABI (dlopen of the built module, fake host).
#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "tests/wheel/fake_host.h"

namespace superodom::test {
namespace {

constexpr sod_time_ns kSecond = 1000000000;
constexpr const char* kSensor = "wheel_odom";

sod_wheel_odometry twistMessage(double t_s, const Eigen::Vector3d& v, const Eigen::Vector3d& w) {
  sod_wheel_odometry m;
  std::memset(&m, 0, sizeof(m));
  m.struct_size = sizeof(m);
  m.t = static_cast<sod_time_ns>(std::llround(t_s * 1e9));
  m.kind = SOD_WHEEL_BODY_TWIST;
  for (int i = 0; i < 3; ++i) {
    m.linear[i] = v[i];
    m.angular[i] = w[i];
  }
  return m;
}

// Exact relative pose of S after dt of constant forward speed v and yaw rate w (planar arc).
Eigen::Isometry3d arc(double v, double w, double dt) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const double yaw = w * dt;
  if (std::abs(w) < 1e-12) {
    T.translation() = Eigen::Vector3d(v * dt, 0, 0);
  } else {
    T.translation() = Eigen::Vector3d(v / w * std::sin(yaw), v / w * (1 - std::cos(yaw)), 0);
  }
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

Eigen::Isometry3d factorPose(const sod_factor& f) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = factorRotation(f).toRotationMatrix();
  T.translation() = factorTranslation(f);
  return T;
}

double poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm() +
         Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}

// The Husky of the robot_localization bag: base_link -> imu_link is x=0, y=-0.3, z=0.52,
// yaw=-pi/2, pitch=0, roll=+pi/2 (README of the data set). That transform is T_S_B with
// S = base_link (the wheel frame); the plugin wants T_B_S.
Eigen::Isometry3d huskyT_S_B() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(0.0, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.0, -0.3, 0.52);
  return T;
}

class WheelPluginTest : public ::testing::Test {
 protected:
  void SetUp() override {
    plugin_ = std::make_unique<LoadedPlugin>(SUPERODOM_WHEEL_PLUGIN_PATH);
    setExtrinsic(Eigen::Isometry3d::Identity());
    // Default IMU: always available, uninformative (the slip gate cannot fire), so factors
    // go out immediately. Slip tests install an informative one.
    host_.predict = [](sod_time_ns t, sod_imu_state* s) {
      s->t = t;
      s->q_WB[3] = 1.0;
      for (int i = 0; i < 15; ++i) s->covariance[i * 15 + i] = 1e6;
      return true;
    };
  }
  void setExtrinsic(const Eigen::Isometry3d& T_B_S) {
    host_.extrinsics[kSensor] = makePose(T_B_S.translation(), Eigen::Quaterniond(T_B_S.linear()));
  }
  void create(const std::string& params = "{}") {
    ASSERT_EQ(plugin_->create(host_, params), SOD_OK) << plugin_->error();
  }
  // Constant twist from t_begin to t_end at `rate_hz`.
  void drive(double t_begin, double t_end, double rate_hz, const Eigen::Vector3d& v,
             const Eigen::Vector3d& w, double cov_v = 0, double cov_w = 0) {
    const int n = static_cast<int>(std::llround((t_end - t_begin) * rate_hz));
    for (int k = 0; k <= n; ++k) {
      sod_wheel_odometry m = twistMessage(t_begin + k / rate_hz, v, w);
      imu_horizon_ = m.t - 1;  // the newest IMU sample is just before this wheel message
      for (int i = 0; i < 3; ++i) m.covariance[i * 6 + i] = cov_v;
      for (int i = 3; i < 6; ++i) m.covariance[i * 6 + i] = cov_w;
      ASSERT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_OK) << plugin_->error();
    }
  }
  Eigen::Isometry3d chain() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (const sod_factor& f : host_.factors) T = T * factorPose(f);
    return T;
  }

  FakeHost host_;
  std::unique_ptr<LoadedPlugin> plugin_;
  sod_time_ns imu_horizon_ = 0;
};

// The IMU truth of the slip tests: 1 m/s straight ahead along W x, known to 1 mm / 0.1 mrad.
bool straightAhead(sod_time_ns t, sod_imu_state* s) {
  s->t = t;
  s->p_W[0] = 1.0 * t * 1e-9;
  s->q_WB[3] = 1.0;
  s->v_W[0] = 1.0;
  for (int i = 0; i < 15; ++i) s->covariance[i * 15 + i] = i < 3 ? 1e-6 : 1e-8;
  return true;
}

TEST_F(WheelPluginTest, DescriptorDeclaresWheelToRelativePose) {
  const sod_plugin_descriptor& d = plugin_->descriptor();
  EXPECT_STREQ(d.id, "wheel");
  EXPECT_EQ(d.abi_major, SOD_ABI_VERSION_MAJOR);
  EXPECT_EQ(d.consumes, static_cast<uint32_t>(SOD_MEAS_WHEEL));
  EXPECT_EQ(d.emits, static_cast<uint32_t>(SOD_FACTOR_RELATIVE_POSE));
}

TEST_F(WheelPluginTest, StraightLineIntegratesExactly) {
  create();
  drive(0.0, 2.0, 10.0, Eigen::Vector3d(1.5, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(host_.factors.size(), 20u);
  EXPECT_TRUE(host_.rejections.empty());
  for (size_t k = 0; k < host_.factors.size(); ++k) {
    const sod_factor& f = host_.factors[k];
    EXPECT_EQ(f.kind, static_cast<uint32_t>(SOD_FACTOR_RELATIVE_POSE));
    EXPECT_EQ(f.t0, static_cast<sod_time_ns>(k) * kSecond / 10);
    EXPECT_EQ(f.t1, static_cast<sod_time_ns>(k + 1) * kSecond / 10);
    EXPECT_LT(poseError(factorPose(f), arc(1.5, 0, 0.1)), 1e-12);
  }
  EXPECT_LT(poseError(chain(), arc(1.5, 0, 2.0)), 1e-10);
}

TEST_F(WheelPluginTest, ConstantTurnRateIntegratesToTheExactArc) {
  create(R"({"min_interval_s": 0.5})");
  // 20 Hz messages, one factor every 0.5 s: each factor spans 10 steps of the arc.
  drive(0.0, 5.0, 20.0, Eigen::Vector3d(0.8, 0, 0), Eigen::Vector3d(0, 0, 0.7));
  ASSERT_EQ(host_.factors.size(), 10u);
  for (const sod_factor& f : host_.factors)
    EXPECT_LT(poseError(factorPose(f), arc(0.8, 0.7, 0.5)), 1e-12);
  EXPECT_LT(poseError(chain(), arc(0.8, 0.7, 5.0)), 1e-10);
}

TEST_F(WheelPluginTest, CovarianceIsSpdAndGrowsWithDistanceAndTurning) {
  // Params-only model, one factor per second, forward sigma 0.05 m/sqrt(m).
  create(R"({"min_interval_s": 1.0, "use_message_covariance": false,
             "forward_sigma_per_sqrt_m": 0.05, "min_sigma_translation": 0.001,
             "yaw_sigma_per_sqrt_m": 0.01, "yaw_sigma_per_sqrt_rad": 0.1})");
  drive(0.0, 1.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::Zero());
  drive(1.1, 2.0, 10.0, Eigen::Vector3d(3.0, 0, 0), Eigen::Vector3d::Zero());
  drive(2.1, 3.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d(0, 0, 1.0));
  ASSERT_EQ(host_.factors.size(), 3u);
  EXPECT_TRUE(host_.rejections.empty());
  const Eigen::Matrix<double, 6, 6> P1 = factorCovariance(host_.factors[0]);
  const Eigen::Matrix<double, 6, 6> P3 = factorCovariance(host_.factors[1]);
  const Eigen::Matrix<double, 6, 6> Pt = factorCovariance(host_.factors[2]);
  // Forward variance of a straight drive is exactly sigma^2 * distance + floor^2. The second
  // factor starts at 1.0 s at 1 m/s and ends at 3 m/s: its first step averages to 2 m/s.
  EXPECT_NEAR(P1(0, 0), 0.05 * 0.05 * 1.0 + 1e-6, 1e-12);
  EXPECT_NEAR(P3(0, 0), 0.05 * 0.05 * (0.2 + 0.9 * 3.0) + 1e-6, 1e-12);
  // Heading variance grows with distance, and more with turning.
  EXPECT_GT(P3(5, 5), P1(5, 5));
  EXPECT_GT(Pt(5, 5), P1(5, 5) + 0.1 * 0.1 * 0.9);
  for (const auto& P : {P1, P3, Pt}) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(P);
    EXPECT_GT(es.eigenvalues().minCoeff(), 0.0);
  }
}

TEST_F(WheelPluginTest, UnobservedDirectionsAreLargeButFinite) {
  create(R"({"unobserved_sigma_translation": 2.0, "unobserved_sigma_rotation": 0.8})");
  drive(0.0, 1.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_FALSE(host_.factors.empty());
  const Eigen::Matrix<double, 6, 6> P = factorCovariance(host_.factors.back());
  // lateral, vertical, roll, pitch carry the configured large variance ...
  EXPECT_GE(P(1, 1), 4.0);
  EXPECT_GE(P(2, 2), 4.0);
  EXPECT_GE(P(3, 3), 0.64);
  EXPECT_GE(P(4, 4), 0.64);
  // ... while forward and yaw are observed at the millimetre / milliradian level.
  EXPECT_LT(P(0, 0), 1e-4);
  EXPECT_LT(P(5, 5), 1e-4);
  for (int i = 0; i < 36; ++i) EXPECT_TRUE(std::isfinite(host_.factors.back().covariance[i]));
}

TEST_F(WheelPluginTest, PlanarMotionConstrainsZRollPitch) {
  create(R"({"planar_motion": true, "planar_sigma_translation": 0.005,
             "planar_sigma_rotation": 0.002})");
  // A bogus vertical velocity and roll rate are projected out by the planar model.
  drive(0.0, 1.0, 10.0, Eigen::Vector3d(1.0, 0, 0.3), Eigen::Vector3d(0.2, 0, 0));
  ASSERT_EQ(host_.factors.size(), 10u);
  EXPECT_LT(poseError(chain(), arc(1.0, 0, 1.0)), 1e-12);
  const Eigen::Matrix<double, 6, 6> P = factorCovariance(host_.factors.back());
  EXPECT_NEAR(P(2, 2), 0.005 * 0.005 + 1e-6, 1e-12);
  EXPECT_NEAR(P(3, 3), 0.002 * 0.002 + 1e-6, 1e-12);
  EXPECT_GE(P(1, 1), 1.0);  // lateral still unobserved
}

TEST_F(WheelPluginTest, MessageCovarianceIsUsedForObservedAxes) {
  create(R"({"min_interval_s": 1.0})");
  // sigma_v^2 = 0.001 (m/s)^2, sigma_w^2 = 0.03 (rad/s)^2, as the Husky reports.
  drive(0.0, 1.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::Zero(), 0.001, 0.03);
  ASSERT_EQ(host_.factors.size(), 1u);
  const Eigen::Matrix<double, 6, 6> P = factorCovariance(host_.factors[0]);
  // 10 steps of dt = 0.1 s, each adding dt^2 * Sigma (velocity error held over the step).
  EXPECT_NEAR(P(0, 0), 10 * 0.01 * 0.001 + 1e-6, 1e-12);
  EXPECT_NEAR(P(5, 5), 10 * 0.01 * 0.03 + 1e-6, 1e-12);
}

TEST_F(WheelPluginTest, SpeedAndYawRateScalesCalibrateTheTwist) {
  // A base whose controller reports 3% too much speed and 6% too little yaw rate: the
  // calibrated plugin integrates the true arc, and the twist covariance is scaled with it.
  create(R"({"min_interval_s": 0.5, "speed_scale": 0.97, "yaw_rate_scale": 1.06})");
  drive(0.0, 2.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d(0, 0, 0.5), 0.001, 0.03);
  ASSERT_EQ(host_.factors.size(), 4u);
  for (const sod_factor& f : host_.factors)
    EXPECT_LT(poseError(factorPose(f), arc(0.97, 0.53, 0.5)), 1e-12);
  // Yaw variance of one 0.5 s factor: 5 steps of dt^2 * k_w^2 * 0.03, plus the floor.
  const Eigen::Matrix<double, 6, 6> P = factorCovariance(host_.factors[0]);
  EXPECT_NEAR(P(5, 5), 5 * 0.01 * 1.06 * 1.06 * 0.03 + 1e-6, 1e-12);
}

TEST_F(WheelPluginTest, HuskyExtrinsicIsApplied) {
  const Eigen::Isometry3d T_S_B = huskyT_S_B();
  const Eigen::Isometry3d T_B_S = T_S_B.inverse();
  setExtrinsic(T_B_S);
  // Physics check of the mounting first: gravity (+z up in base_link) reads on imu +y.
  EXPECT_LT((T_B_S.linear() * Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitY()).norm(), 1e-9);
  create();
  // Turning on the spot at 1 rad/s: base_link does not translate, but the IMU, 0.3 m to the
  // right of the rotation axis, moves on a circle of radius 0.3 m.
  drive(0.0, 1.0, 10.0, Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 1.0));
  ASSERT_EQ(host_.factors.size(), 10u);
  const sod_factor& f = host_.factors[0];
  EXPECT_NEAR(factorTranslation(f).norm(), 2 * 0.3 * std::sin(0.05), 1e-12);
  // The rotation axis is base z, which is imu +y.
  const Eigen::AngleAxisd aa(factorRotation(f));
  EXPECT_NEAR(aa.angle(), 0.1, 1e-12);
  EXPECT_LT((aa.axis() - Eigen::Vector3d::UnitY()).norm(), 1e-9);
  // And generally T_B0_B1 = T_B_S * T_S0_S1 * T_S_B, here for an arc.
  host_.factors.clear();
  drive(2.0, 3.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d(0, 0, 0.5));
  for (const sod_factor& g : host_.factors)
    EXPECT_LT(poseError(factorPose(g), T_B_S * arc(1.0, 0.5, 0.1) * T_S_B), 1e-12);
  // Covariance: given the rotation, the translation uncertainty is the wheels' own, rotated:
  // forward (base x = imu -z) small, lateral (base y = imu -x) large. Unconditionally the roll
  // and pitch uncertainty leaks into translation through the 0.6 m lever arm, as it must.
  const Eigen::Matrix<double, 6, 6> P = factorCovariance(host_.factors.back());
  const Eigen::Matrix3d cond = P.topLeftCorner<3, 3>() - P.topRightCorner<3, 3>() *
                                                             P.bottomRightCorner<3, 3>().inverse() *
                                                             P.bottomLeftCorner<3, 3>();
  EXPECT_LT(cond(2, 2), 1e-4);
  EXPECT_GT(cond(0, 0), 0.99);
  EXPECT_GT(P(2, 2), 0.1);
}

TEST_F(WheelPluginTest, SlipDegradesHealthAndInflatesCovariance) {
  // The IMU knows the truth: 1 m/s straight ahead along W x. From 2 s to 3 s the wheels spin
  // at 2x the speed (slip); the plugin must notice, inflate, and recover.
  host_.predict = straightAhead;
  create();
  drive(0.0, 2.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::Zero());
  const size_t before = host_.factors.size();
  EXPECT_TRUE(host_.health.empty());
  const double normal_var = factorCovariance(host_.factors.back())(0, 0);
  drive(2.1, 3.0, 10.0, Eigen::Vector3d(2.0, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(host_.health.size(), 1u);
  EXPECT_EQ(host_.health[0].state, SOD_HEALTH_DEGRADED);
  EXPECT_NE(host_.health[0].reason.find("wheel slip"), std::string::npos) << host_.health[0].reason;
  // Every factor of the slipping stretch is inflated at least 100x.
  for (size_t k = before; k < host_.factors.size(); ++k)
    EXPECT_GE(factorCovariance(host_.factors[k])(0, 0), 100 * normal_var * 0.99) << k;
  // Back to 1 m/s: OK again after 5 consistent factors.
  drive(3.1, 5.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(host_.health.size(), 2u);
  EXPECT_EQ(host_.health[1].state, SOD_HEALTH_OK);
  EXPECT_TRUE(host_.rejections.empty());
  EXPECT_NEAR(factorCovariance(host_.factors.back())(0, 0), normal_var, 1e-12);
}

// In replay the wheel message at t1 arrives before the IMU sample after t1: the factor waits
// one message for the prediction and the slip is still caught.
TEST_F(WheelPluginTest, SlipIsCaughtWhenTheImuLagsTheWheels) {
  host_.predict = [this](sod_time_ns t, sod_imu_state* s) {
    return t <= imu_horizon_ && straightAhead(t, s);
  };
  create();
  drive(0.0, 2.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::Zero());
  EXPECT_EQ(host_.factors.size(), 19u);  // the last one waits for the IMU
  drive(2.1, 3.0, 10.0, Eigen::Vector3d(2.0, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(host_.health.size(), 1u);
  EXPECT_EQ(host_.health[0].state, SOD_HEALTH_DEGRADED);
  EXPECT_EQ(host_.health[0].t, 2100 * kSecond / 1000);  // the first slipping factor's end
  ASSERT_EQ(plugin_->stop(), SOD_OK);
  EXPECT_EQ(host_.factors.size(), 30u);  // stop() flushes the waiting factor
  for (size_t k = 1; k < host_.factors.size(); ++k)
    EXPECT_EQ(host_.factors[k].t0, host_.factors[k - 1].t1);  // in order, no gaps
  EXPECT_TRUE(host_.logged("1 without an IMU prediction"));
}

TEST_F(WheelPluginTest, FactorsGoOutUncheckedWhenNoPredictionComes) {
  host_.predict = [](sod_time_ns, sod_imu_state*) { return false; };
  create(R"({"slip": {"max_delay_s": 0.25}})");
  drive(0.0, 2.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::Zero());
  // Factors ending within 0.25 s of the newest message (t1 = 1.8, 1.9, 2.0 s) still wait.
  EXPECT_EQ(host_.factors.size(), 17u);
  ASSERT_EQ(plugin_->stop(), SOD_OK);
  EXPECT_EQ(host_.factors.size(), 20u);
  EXPECT_TRUE(host_.health.empty());
  EXPECT_TRUE(host_.logged("20 without an IMU prediction"));
}

TEST_F(WheelPluginTest, NoSlipAlarmWhenWheelsAgreeWithTheImu) {
  host_.predict = [](sod_time_ns t, sod_imu_state* s) {
    // Same arc as the wheels: yaw 0.5 rad/s, 1 m/s.
    const Eigen::Isometry3d T = arc(1.0, 0.5, t * 1e-9);
    const Eigen::Quaterniond q(T.linear());
    for (int i = 0; i < 3; ++i) s->p_W[i] = T.translation()[i];
    s->q_WB[0] = q.x(), s->q_WB[1] = q.y(), s->q_WB[2] = q.z(), s->q_WB[3] = q.w();
    for (int i = 0; i < 15; ++i) s->covariance[i * 15 + i] = 1e-6;
    return true;
  };
  create();
  drive(0.0, 10.0, 10.0, Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d(0, 0, 0.5));
  EXPECT_EQ(host_.factors.size(), 100u);
  EXPECT_TRUE(host_.health.empty());
  EXPECT_GT(host_.num_predict_calls, 0);
}

TEST_F(WheelPluginTest, EncoderMessagesNeedRadiusAndTrack) {
  create();
  sod_wheel_odometry m;
  std::memset(&m, 0, sizeof(m));
  m.struct_size = sizeof(m);
  m.kind = SOD_WHEEL_ENCODERS;
  m.wheel_speed_left = m.wheel_speed_right = 3.0;
  EXPECT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_INVALID_ARGUMENT);
  EXPECT_NE(plugin_->error().find("wheel_radius_m"), std::string::npos) << plugin_->error();

  create(R"({"wheel_radius_m": 0.2, "track_width_m": 0.5})");
  // Right wheel faster: v = 0.2 * (2 + 3) / 2 = 0.5 m/s, w = 0.2 * (3 - 2) / 0.5 = 0.4 rad/s.
  for (int k = 0; k <= 10; ++k) {
    m.t = k * kSecond / 10;
    m.wheel_speed_left = 2.0;
    m.wheel_speed_right = 3.0;
    ASSERT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_OK) << plugin_->error();
  }
  ASSERT_EQ(host_.factors.size(), 10u);
  EXPECT_LT(poseError(chain(), arc(0.5, 0.4, 1.0)), 1e-12);
}

TEST_F(WheelPluginTest, BadInputIsReportedNotFatal) {
  create();
  sod_wheel_odometry m = twistMessage(0.0, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_OK);
  m = twistMessage(0.1, Eigen::Vector3d(NAN, 0, 0), Eigen::Vector3d::Zero());
  EXPECT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_INVALID_ARGUMENT);
  EXPECT_NE(plugin_->error().find("non-finite"), std::string::npos);
  // An unknown sensor has no extrinsic: a clear error, not a crash.
  EXPECT_EQ(plugin_->send(SOD_MEAS_WHEEL, "other", &m), SOD_INVALID_ARGUMENT);
  // Out-of-order message: skipped with a warning.
  m = twistMessage(0.1, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_OK);
  m = twistMessage(0.05, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_OK);
  EXPECT_TRUE(host_.logged("not after the previous one"));
  // A 2 s gap restarts the interval instead of bridging it.
  m = twistMessage(2.1, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_OK);
  EXPECT_TRUE(host_.logged("gap"));
  m = twistMessage(2.2, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero());
  ASSERT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_OK);
  ASSERT_EQ(host_.factors.size(), 2u);
  EXPECT_EQ(host_.factors[1].t0, 2100 * kSecond / 1000);
  EXPECT_NEAR(factorTranslation(host_.factors[1]).x(), 0.1, 1e-12);
  // Negative variance in the message.
  m = twistMessage(2.3, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero());
  m.covariance[0] = -1.0;
  EXPECT_EQ(plugin_->send(SOD_MEAS_WHEEL, kSensor, &m), SOD_INVALID_ARGUMENT);
  EXPECT_EQ(plugin_->stop(), SOD_OK);
  EXPECT_TRUE(host_.logged("factors submitted"));
}

TEST_F(WheelPluginTest, ParamErrorsNameTheJsonPath) {
  struct Case {
    const char* params;
    const char* expected;
  } cases[] = {
      {R"({"min_intervall_s": 0.1})",
       "wheel: params/min_intervall_s: unknown key (did you mean 'min_interval_s'?)"},
      {R"({"min_interval_s": "fast"})",
       "wheel: params/min_interval_s: expected a number, got string"},
      {R"({"planar_motion": 1})", "wheel: params/planar_motion: expected a boolean, got number"},
      {R"({"min_interval_s": -0.1})",
       "wheel: params/min_interval_s: expected a value > 0, got -0.1"},
      {R"({"slip": {"gate_chi2": true}})",
       "wheel: params/slip/gate_chi2: expected a number, got boolean"},
      {R"({"slip": {"gate": 3}})", "wheel: params/slip/gate: unknown key"},
      {R"({"slip": {"recovery_factors": 1.5}})",
       "wheel: params/slip/recovery_factors: expected an integer"},
      {R"([1, 2])", "wheel: params: expected an object, got array"},
      {R"({"speed_scale": 0})", "wheel: params/speed_scale: expected a value > 0, got 0"},
      {R"({"min_interval_s": )", "wheel: params: malformed JSON at line 1"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(plugin_->create(host_, c.params), SOD_INVALID_ARGUMENT) << c.params;
    EXPECT_EQ(plugin_->error().rfind(c.expected, 0), 0u)
        << "params " << c.params << "\n  got: " << plugin_->error() << "\n  want: " << c.expected;
  }
}

}  // namespace
}  // namespace superodom::test
