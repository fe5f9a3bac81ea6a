// The engine's motion model (plugins/lidar/motion_model.h): the IMU-delta prediction is exact on
// exact inputs, a direction the registrations do not observe keeps the IMU-integrated velocity
// while an observed one follows the registrations, and constant velocity without the IMU.
#include "lidar_params.h"
#include "motion_model.h"

#include <gtest/gtest.h>

namespace superodom {
namespace lidar {
namespace {

constexpr sod_time_ns kDt = 100000000;  // 0.1 s
const Vec3 kGravity(0, 0, -9.81);

// Body with constant world acceleration a and angular rate w (body frame), starting at rest in
// attitude R0: the exact IMU delta over [t, t + dt] (specific force R^T (a - g) integrated on a
// fine grid) and the exact state.
struct Truth {
  Vec3 a, w;
  Mat3 R0 = Mat3::Identity();
  Pose pose(double t) const { return Pose{R0 * expSO3(w * t), 0.5 * a * t * t}; }
  Vec3 velocity(double t) const { return a * t; }
  ImuDelta delta(double t0, double t1) const {
    ImuDelta d;
    const int n = 2000;
    const double h = (t1 - t0) / n;
    const Mat3 R_t0 = pose(t0).R;
    for (int i = 0; i < n; ++i) {
      const double tm = t0 + (i + 0.5) * h;
      const Mat3 dR_mid = R_t0.transpose() * pose(tm).R;  // body at tm in body at t0
      const Vec3 f = pose(tm).R.transpose() * (a - kGravity);
      const Vec3 acc0 = dR_mid * f;  // in the body frame at t0
      d.alpha += d.beta * h + 0.5 * acc0 * h * h;
      d.beta += acc0 * h;
    }
    d.gamma = R_t0.transpose() * pose(t1).R;
    d.gravity_W = kGravity;
    return d;
  }
};

TEST(MotionModel, ImuPredictionIsExactAndVelocityFollowsObservedRegistrations) {
  Truth truth{Vec3(0.3, -0.2, 0.1), Vec3(0.05, -0.1, 0.4)};
  MotionModel m(MotionModelParams{});
  m.setWorldAttitude(Mat3::Identity());
  m.start(0, truth.pose(0));
  for (int k = 1; k <= 20; ++k) {
    const double t0 = (k - 1) * 0.1, t1 = k * 0.1;
    const ImuDelta d = truth.delta(t0, t1);
    const MotionPrediction p = m.predict(k * kDt, &d);
    ASSERT_TRUE(p.with_imu);
    const Pose T = truth.pose(t1);
    if (k > 2) {
      // The velocity is known after two registrations: the prediction is the truth.
      EXPECT_LT((p.T_M_B.t - T.t).norm(), 1e-4) << k;
      EXPECT_LT(logSO3(p.T_M_B.R.transpose() * T.R).norm(), 1e-6) << k;
    }
    m.update(k * kDt, T, Mat3::Identity() * 1e-6, p);
  }
  EXPECT_LT((m.velocity() - truth.velocity(2.0)).norm(), 1e-3);
}

TEST(MotionModel, UnobservedDirectionKeepsTheImuVelocity) {
  // Registrations that know y and z but say nothing along x (a corridor): they return the
  // prediction's x with the prediction's variance. The velocity along x is then the
  // integrated IMU; a y offset in the registrations moves only v_y.
  Truth truth{Vec3(0.2, 0.0, 0.0), Vec3::Zero()};
  MotionModel m(MotionModelParams{});
  m.setWorldAttitude(Mat3::Identity());
  m.start(0, truth.pose(0));
  // Known initial velocity: two exact registrations.
  for (int k = 1; k <= 2; ++k) {
    const ImuDelta d = truth.delta((k - 1) * 0.1, k * 0.1);
    const MotionPrediction p = m.predict(k * kDt, &d);
    m.update(k * kDt, truth.pose(k * 0.1), Mat3::Identity() * 1e-8, p);
  }
  for (int k = 3; k <= 30; ++k) {
    const ImuDelta d = truth.delta((k - 1) * 0.1, k * 0.1);
    const MotionPrediction p = m.predict(k * kDt, &d);
    Pose reg = truth.pose(k * 0.1);
    reg.t.x() = p.T_M_B.t.x();
    Mat3 P = Mat3::Identity() * 1e-8;
    P(0, 0) = p.covariance(0, 0);
    m.update(k * kDt, reg, P, p);
    EXPECT_NEAR(reg.t.x(), truth.pose(k * 0.1).t.x(), 1e-4) << k;
  }
  EXPECT_NEAR(m.velocity().x(), truth.velocity(3.0).x(), 1e-3);
  EXPECT_NEAR(m.velocity().y(), 0.0, 1e-3);
}

TEST(MotionModel, ConstantVelocityWithoutTheImu) {
  MotionModel m(MotionModelParams{});
  const Vec3 v(1.0, -0.5, 0.1), w(0, 0, 0.3);
  auto pose = [&](double t) { return Pose{expSO3(w * t), v * t}; };
  m.start(0, pose(0));
  for (int k = 1; k <= 10; ++k) {
    const MotionPrediction p = m.predict(k * kDt, nullptr);
    EXPECT_FALSE(p.with_imu);
    // The white-acceleration model reads the first steps partly as acceleration; it settles.
    if (k > 5) {
      EXPECT_LT((p.T_M_B.t - pose(k * 0.1).t).norm(), 1e-3) << k;
      EXPECT_LT(logSO3(p.T_M_B.R.transpose() * pose(k * 0.1).R).norm(), 1e-9) << k;
    }
    m.update(k * kDt, pose(k * 0.1), Mat3::Identity() * 1e-8, p);
  }
  // An IMU delta without the map frame's attitude in W cannot be used: constant velocity.
  ImuDelta d;
  EXPECT_FALSE(m.predict(11 * kDt, &d).with_imu);
}

TEST(MotionModel, ParamsAreReadAndBadValuesNamed) {
  const LidarParams p = parseLidarParams(
      R"({"motion_prior": "engine", "motion": {"imu_acc_sigma": 0.1}, "recovery_search_factor": 2})");
  EXPECT_EQ(p.motion_prior, MotionPriorSource::kEngine);
  EXPECT_DOUBLE_EQ(p.motion.imu_acc_sigma, 0.1);
  EXPECT_DOUBLE_EQ(p.recovery_search_factor, 2.0);
  EXPECT_EQ(parseLidarParams("{}").motion_prior, MotionPriorSource::kHost);
  auto message = [](const std::string& json) {
    try {
      parseLidarParams(json);
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message(R"({"motion_prior": "imu"})").find("params/motion_prior"), std::string::npos);
  EXPECT_NE(message(R"({"motion": {"imu_acc_sigma": -1}})").find("params/motion/imu_acc_sigma"),
            std::string::npos);
  EXPECT_NE(message(R"({"motion": {"bogus": 1}})").find("bogus"), std::string::npos);
  EXPECT_NE(message(R"({"recovery_search_factor": 0.5})").find("params/recovery_search_factor"),
            std::string::npos);
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
