#include "core/imu/static_initializer.h"

#include <gtest/gtest.h>

#include <random>

#include "core/imu/so3.h"

namespace superodom {
namespace {

std::vector<ImuSample> staticSamples(const Eigen::Vector3d& up_acc, const Eigen::Vector3d& bg,
                                     double duration, uint32_t seed, double rate_amp = 0.0) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<ImuSample> s;
  for (int k = 0; k <= static_cast<int>(duration * 200); ++k) {
    ImuSample x;
    x.t = 1000000000LL + k * 5000000LL;
    const double t = k / 200.0;
    x.acc = up_acc + 0.02 * Eigen::Vector3d(n(rng), n(rng), n(rng));
    x.gyro = bg + 0.002 * Eigen::Vector3d(n(rng), n(rng), n(rng)) +
             rate_amp * Eigen::Vector3d(std::sin(3 * t), std::cos(2 * t), 0.5 * std::sin(t));
    s.push_back(x);
  }
  return s;
}

void expectGravityAligned(const StaticInitResult& r, const Eigen::Vector3d& mean_acc) {
  const Eigen::Vector3d up_W = r.q_WB * mean_acc.normalized();
  EXPECT_LT((up_W - Eigen::Vector3d::UnitZ()).norm(), 1e-9);
  const Eigen::Matrix3d R = r.q_WB.toRotationMatrix();
  EXPECT_NEAR(std::atan2(R(1, 0), R(0, 0)), 0.0, 1e-9);  // yaw 0
}

TEST(StaticInitializer, LevelStart) {
  const Eigen::Vector3d bg(0.003, -0.002, 0.01);
  const auto s = staticSamples(Eigen::Vector3d(0, 0, 9.81), bg, 2.0, 1);
  std::string reason;
  const auto r = StaticInitializer().tryInitialize(s, &reason);
  ASSERT_TRUE(r.has_value()) << reason;
  expectGravityAligned(*r, r->mean_acc);
  EXPECT_LT(so3::Log(r->q_WB).norm(), 0.005);  // level: about identity
  EXPECT_LT((r->b_g - bg).norm(), 5e-4);       // 200 samples of 0.002 noise: ~1.5e-4 per axis
  EXPECT_NEAR(r->duration_s, 1.0, 0.01);
}

TEST(StaticInitializer, MeanAccSigmaSeesCorrelatedSway) {
  // White noise: the batch-means standard error agrees with sigma / sqrt(n) (0.02 / sqrt(201)).
  const auto white = staticSamples(Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero(), 1.0, 3);
  const auto rw = StaticInitializer().tryInitialize(white, nullptr);
  ASSERT_TRUE(rw.has_value());
  for (int i = 0; i < 3; ++i) {
    EXPECT_GE(rw->mean_acc_sigma(i), rw->acc_std(i) / std::sqrt(201.0) * 0.999);
    EXPECT_LT(rw->mean_acc_sigma(i), 2.5 * 0.02 / std::sqrt(201.0));
  }
  // A slow sway of 0.02 m/s^2 on x (0.7 Hz, not averaging out over 1 s) plus the same noise:
  // the white-noise formula would claim ~0.002 m/s^2; the batch means see the sway's mean.
  auto sway = white;
  for (auto& s : sway) s.acc.x() += 0.02 * std::sin(2 * M_PI * 0.7 * (s.t - 1000000000LL) * 1e-9);
  const auto rs = StaticInitializer().tryInitialize(sway, nullptr);
  ASSERT_TRUE(rs.has_value());
  EXPECT_GT(rs->mean_acc_sigma.x(), 2.0 * rs->acc_std.x() / std::sqrt(201.0));
  EXPECT_LT(rs->mean_acc_sigma.y(), 2.5 * 0.02 / std::sqrt(201.0));
}

TEST(StaticInitializer, TiltedStartWithGravityAlongY) {
  const Eigen::Vector3d bg(-0.01, 0.02, 0.0);
  const auto s = staticSamples(Eigen::Vector3d(0, 9.81, 0), bg, 1.5, 2);
  std::string reason;
  const auto r = StaticInitializer().tryInitialize(s, &reason);
  ASSERT_TRUE(r.has_value()) << reason;
  expectGravityAligned(*r, r->mean_acc);
  // Body y is up: R_WB * e_y ~ e_z, i.e. a roll of +90 deg.
  EXPECT_LT((r->q_WB * Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitZ()).norm(), 0.01);
  EXPECT_LT((r->b_g - bg).norm(), 5e-4);
  // Also upside down and along -x.
  for (const Eigen::Vector3d& up : {Eigen::Vector3d(0, 0, -9.81), Eigen::Vector3d(-9.81, 0, 0)}) {
    const auto r2 = StaticInitializer().tryInitialize(staticSamples(up, bg, 1.5, 3), &reason);
    ASSERT_TRUE(r2.has_value()) << reason;
    expectGravityAligned(*r2, r2->mean_acc);
  }
}

TEST(StaticInitializer, RefusesMovingOrShortStart) {
  std::string reason;
  const auto moving =
      staticSamples(Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero(), 2.0, 4, 0.5);
  EXPECT_FALSE(StaticInitializer().tryInitialize(moving, &reason).has_value());
  EXPECT_NE(reason.find("moving"), std::string::npos) << reason;
  const auto shaking = [] {
    auto s = staticSamples(Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero(), 2.0, 5);
    for (size_t k = 0; k < s.size(); ++k) s[k].acc.x() += 2.0 * std::sin(0.3 * k);
    return s;
  }();
  EXPECT_FALSE(StaticInitializer().tryInitialize(shaking, &reason).has_value());
  EXPECT_NE(reason.find("accel"), std::string::npos) << reason;
  const auto short_s = staticSamples(Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero(), 0.5, 6);
  EXPECT_FALSE(StaticInitializer().tryInitialize(short_s, &reason).has_value());
  EXPECT_NE(reason.find("need"), std::string::npos) << reason;
  const auto free_fall = staticSamples(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d::Zero(), 2.0, 7);
  EXPECT_FALSE(StaticInitializer().tryInitialize(free_fall, &reason).has_value());
  EXPECT_NE(reason.find("gravity"), std::string::npos) << reason;
}

}  // namespace
}  // namespace superodom
