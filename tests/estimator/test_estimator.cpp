// The estimator's run-time behaviour on a simulated IMU with relative-pose factors: accuracy,
// Mahalanobis gating of a wrong factor, IMU-only stretches with growing covariance and recovery,
// static and tilted initialisation, and rejection of bad IMU input.
#include "core/estimator/estimator.h"
#include "core/imu/so3.h"

#include <gtest/gtest.h>
#include <superodom/plugin.hpp>

#include <cmath>
#include <random>

namespace superodom {
namespace {

constexpr sod_time_ns kT0 = 1'000'000'000'000;  // 1000 s
constexpr double kStatic = 2.0;                 // s at rest before moving

// Smooth motion after a static start (velocity continuous; acceleration steps at the start).
struct Truth {
  Eigen::Quaterniond q_tilt = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p(double t) const {
    const double s = std::max(0.0, t - kStatic);
    return {3 * (1 - std::cos(0.4 * s)), 2 * (1 - std::cos(0.3 * s)),
            0.3 * (1 - std::cos(0.5 * s))};
  }
  Eigen::Vector3d a(double t) const {
    const double s = t - kStatic;
    if (s < 0) return Eigen::Vector3d::Zero();
    return {3 * 0.16 * std::cos(0.4 * s), 2 * 0.09 * std::cos(0.3 * s),
            0.3 * 0.25 * std::cos(0.5 * s)};
  }
  double yaw(double t) const {
    const double s = std::max(0.0, t - kStatic);
    return 0.8 * (1 - std::cos(0.35 * s));
  }
  double yawRate(double t) const {
    const double s = t - kStatic;
    return s < 0 ? 0.0 : 0.8 * 0.35 * std::sin(0.35 * s);
  }
  Eigen::Quaterniond q(double t) const {
    return Eigen::Quaterniond(Eigen::AngleAxisd(yaw(t), Eigen::Vector3d::UnitZ())) * q_tilt;
  }
};

double sec(sod_time_ns t) { return static_cast<double>(t - kT0) * 1e-9; }

Deployment makeDeployment() {
  Deployment d;
  d.imu.sensor = "imu";
  d.imu.noise.gyro_noise_density = 2e-4;
  d.imu.noise.acc_noise_density = 2e-3;
  d.imu.noise.gyro_random_walk = 2e-5;
  d.imu.noise.acc_random_walk = 3e-4;
  d.estimator.window_size = 10;
  return d;
}

struct Sim {
  Truth truth;
  std::mt19937 rng{42};
  Eigen::Vector3d b_a{0.05, -0.03, 0.02}, b_g{0.002, -0.001, 0.003};
  double gyro_sigma = 2e-4 * std::sqrt(200.0), acc_sigma = 2e-3 * std::sqrt(200.0);

  void imu(Estimator& est, sod_time_ns t) {
    std::normal_distribution<double> n(0.0, 1.0);
    const double s = sec(t);
    const Eigen::Quaterniond q = truth.q(s);
    const Eigen::Vector3d w_B = truth.q_tilt.inverse() * Eigen::Vector3d(0, 0, truth.yawRate(s));
    const Eigen::Vector3d f_B = q.inverse() * (truth.a(s) + Eigen::Vector3d(0, 0, 9.81));
    const Eigen::Vector3d gyro = w_B + b_g + gyro_sigma * Eigen::Vector3d(n(rng), n(rng), n(rng));
    const Eigen::Vector3d acc = f_B + b_a + acc_sigma * Eigen::Vector3d(n(rng), n(rng), n(rng));
    est.addImu(t, acc, gyro);
  }

  sod_factor relative(sod_time_ns t0, sod_time_ns t1, double offset_m = 0.0) {
    const Eigen::Quaterniond q0 = truth.q(sec(t0)), q1 = truth.q(sec(t1));
    const Eigen::Vector3d t = q0.inverse() * (truth.p(sec(t1)) - truth.p(sec(t0)));
    const Eigen::Quaterniond dq = q0.inverse() * q1;
    sod_factor f = makeFactor(SOD_FACTOR_RELATIVE_POSE);
    f.t0 = t0;
    f.t1 = t1;
    for (int i = 0; i < 3; ++i) f.translation[i] = t[i] + (i == 0 ? offset_m : 0.0);
    f.rotation[0] = dq.x();
    f.rotation[1] = dq.y();
    f.rotation[2] = dq.z();
    f.rotation[3] = dq.w();
    for (int i = 0; i < 3; ++i) f.covariance[i * 6 + i] = 0.01 * 0.01;
    for (int i = 3; i < 6; ++i) f.covariance[i * 6 + i] = 0.002 * 0.002;
    return f;
  }
};

struct Scenario {
  double duration_s = 20.0;
  double silent_from = -1, silent_to = -1;  // no factors in this span [s]
  double wrong_at = -1;                     // one factor 1 m off at this time [s]
};

struct Outcome {
  std::unique_ptr<Estimator> est;
  std::vector<KeyframeRecord> keyframes;  // every keyframe, in order
  size_t taken_before_finish = 0;         // of them, taken while the input ran
  double max_error_after_init = 0;
  double cov_trace_at_silence_start = 0, cov_trace_at_silence_end = 0;
};

Outcome simulate(const Scenario& sc, Sim sim = Sim{}) {
  Outcome o;
  Deployment d = makeDeployment();
  o.est = std::make_unique<Estimator>(d);
  Weighting w;
  w.gate_sigmas = 5.0;
  o.est->registerPlugin("odom", w);
  sod_time_ns last_factor = 0;
  const sod_time_ns end = kT0 + static_cast<sod_time_ns>(sc.duration_s * 1e9);
  for (sod_time_ns t = kT0; t <= end; t += 5'000'000) {
    sim.imu(*o.est, t);
    const double s = sec(t);
    if (o.est->initialized() && (t - kT0) % 100'000'000 == 0) {
      const bool silent = s >= sc.silent_from && s < sc.silent_to;
      if (!silent) {
        if (last_factor != 0) {
          const bool wrong = sc.wrong_at > 0 && std::abs(s - sc.wrong_at) < 1e-6;
          o.est->submitFactor("odom", sim.relative(last_factor, t, wrong ? 1.0 : 0.0));
        }
        last_factor = t;
      } else {
        last_factor = 0;  // the plugin lost track: it restarts without a link across the gap
      }
      const double trace = o.est->imuCovariance().topLeftCorner<3, 3>().trace();
      if (sc.silent_from > 0 && std::abs(s - (sc.silent_from + 1.0)) < 1e-6)
        o.cov_trace_at_silence_start = trace;
      if (sc.silent_from > 0 && std::abs(s - (sc.silent_to - 0.1)) < 1e-6)
        o.cov_trace_at_silence_end = trace;
    }
    o.est->update();
    // As a front end does: each keyframe is taken as it leaves the window.
    for (auto& k : o.est->takeKeyframes()) o.keyframes.push_back(std::move(k));
  }
  o.taken_before_finish = o.keyframes.size();
  o.est->finish();
  for (auto& k : o.est->takeKeyframes()) o.keyframes.push_back(std::move(k));
  EXPECT_EQ(o.keyframes.size(), o.est->keyframeCount());
  // Error of the keyframes (the estimator's W has yaw 0 at start, as the truth does).
  for (const auto& k : o.keyframes) {
    const double e = (k.state.p_W - sim.truth.p(sec(k.state.t))).norm();
    o.max_error_after_init = std::max(o.max_error_after_init, e);
  }
  return o;
}

TEST(Estimator, TracksSimulatedMotionAndEstimatesBiases) {
  Outcome o = simulate(Scenario{});
  ASSERT_TRUE(o.est->initialized());
  const auto& c = o.est->factorCounts().at("odom");
  EXPECT_GT(c.accepted, 150u);
  EXPECT_EQ(c.rejectedTotal(), 0u);
  EXPECT_LT(o.max_error_after_init, 0.05) << "keyframe position error [m]";
  const NavState& x = o.keyframes.back().state;
  EXPECT_LT((x.b_g - Sim{}.b_g).norm(), 1e-3) << x.b_g.transpose();
}

// The estimator keeps no keyframe once it has been taken (memory stays flat over a run of any
// length): each is handed over once, in order, as it leaves the window, and finish() hands over
// the window.
TEST(Estimator, KeyframesAreHandedOverOnceAsTheyLeaveTheWindow) {
  Scenario sc;
  sc.duration_s = 20.0;
  Outcome o = simulate(sc);
  ASSERT_TRUE(o.est->initialized());
  const size_t window = static_cast<size_t>(makeDeployment().estimator.window_size);
  ASSERT_GT(o.keyframes.size(), window + 100);
  // Everything but the window (and what finish() commits last) left it while the input ran.
  EXPECT_GE(o.keyframes.size() - o.taken_before_finish, window);
  EXPECT_LE(o.keyframes.size() - o.taken_before_finish, window + 5);
  for (size_t i = 1; i < o.keyframes.size(); ++i)
    ASSERT_GT(o.keyframes[i].state.t, o.keyframes[i - 1].state.t) << i;
  EXPECT_TRUE(o.est->takeKeyframes().empty());
  ASSERT_TRUE(o.est->lastKeyframe().has_value());
  EXPECT_EQ(o.est->lastKeyframe()->state.t, o.keyframes.back().state.t);
}

// The bound follows gate_sigmas beyond 8 sigmas (it used to be capped there) and matches the
// chi-square quantiles: 3 sigmas in 1 dof is 9 exactly; 3 dof at 3 sigmas (p = 0.9973) is 14.16.
TEST(Estimator, ChiSquareGateBoundFollowsSigmasBeyondEight) {
  EXPECT_NEAR(chiSquareGateBound(1, 3.0), 9.0, 1e-9);
  EXPECT_NEAR(chiSquareGateBound(1, 10.0), 100.0, 1e-6);
  EXPECT_NEAR(chiSquareGateBound(3, 3.0), 14.156, 1e-3);
  const double b8 = chiSquareGateBound(6, 8.0), b12 = chiSquareGateBound(6, 12.0);
  EXPECT_NEAR(b8, 82.3, 0.1);  // the bound sim_lio's gate_sigmas 8 reports
  EXPECT_GT(b12, 1.5 * b8);
  EXPECT_LT(chiSquareGateBound(6, 20.0), chiSquareGateBound(6, 30.0));
  EXPECT_TRUE(std::isinf(chiSquareGateBound(6, 1000.0)));
}

TEST(Estimator, GateRejectsAFactorOneMetreOff) {
  Scenario sc;
  sc.wrong_at = 8.0;
  Outcome o = simulate(sc);
  const auto& c = o.est->factorCounts().at("odom");
  ASSERT_EQ(c.rejected.count("gate"), 1u);
  EXPECT_EQ(c.rejected.at("gate"), 1u);
  EXPECT_LT(o.max_error_after_init, 0.05);
  bool logged = false;
  for (const auto& e : o.est->healthEvents())
    if (e.module == "core" && e.reason.find("factor from odom rejected (gate") != std::string::npos)
      logged = true;
  EXPECT_TRUE(logged);
}

TEST(Estimator, SilentPluginGivesImuOnlyStretchWithGrowingCovarianceAndRecovers) {
  Scenario sc;
  sc.duration_s = 28.0;
  sc.silent_from = 8.0;
  sc.silent_to = 18.0;
  Outcome o = simulate(sc);
  EXPECT_GT(o.cov_trace_at_silence_end, 10.0 * o.cov_trace_at_silence_start)
      << o.cov_trace_at_silence_start << " -> " << o.cov_trace_at_silence_end;
  bool imu_only = false, resumed = false;
  for (const auto& e : o.est->healthEvents()) {
    if (e.module == "core" && e.reason.find("no factor accepted") != std::string::npos) {
      imu_only = true;
      EXPECT_NEAR(sec(e.t), 9.0, 0.2);
    }
    if (e.module == "core" && e.reason.find("resumed") != std::string::npos) resumed = true;
  }
  EXPECT_TRUE(imu_only);
  EXPECT_TRUE(resumed);
  // After the return, relative poses fix the drift's rate again; the position error stays
  // bounded by the IMU-only drift (about 0.5 m over 10 s here).
  const auto& last = o.keyframes.back().state;
  Sim s;
  EXPECT_LT((last.p_W - s.truth.p(sec(last.t))).norm(), 1.0);
}

TEST(Estimator, TiltedStaticStartInitialisesRollAndPitch) {
  Sim sim;
  // Gravity along the sensor's +y axis (as on the Husky's IMU): a 90 deg roll.
  sim.truth.q_tilt = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()));
  Scenario sc;
  sc.duration_s = 6.0;
  Outcome o = simulate(sc, sim);
  ASSERT_TRUE(o.est->initialized());
  const auto& k = o.keyframes.front().state;
  const Eigen::Vector3d up_est = k.q_WB.inverse() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d up_true = sim.truth.q_tilt.inverse() * Eigen::Vector3d::UnitZ();
  EXPECT_LT(std::acos(std::min(1.0, up_est.dot(up_true))), 0.01);
  EXPECT_LT(o.max_error_after_init, 0.05);
}

TEST(Estimator, DropsImuSamplesThatGoBackwardsOrAreNotFinite) {
  Estimator est(makeDeployment());
  EXPECT_FALSE(est.addImu(kT0, Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero()));
  est.addImu(kT0 + 5'000'000, Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero());
  est.addImu(kT0 + 1'000'000, Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero());
  est.addImu(kT0 + 10'000'000, Eigen::Vector3d(NAN, 0, 9.81), Eigen::Vector3d::Zero());
  ASSERT_EQ(est.healthEvents().size(), 2u);
  EXPECT_NE(est.healthEvents()[0].reason.find("backwards"), std::string::npos);
  EXPECT_NE(est.healthEvents()[1].reason.find("non-finite"), std::string::npos);
}

TEST(Estimator, FactorsBeforeInitialisationAreCountedNotUsed) {
  Estimator est(makeDeployment());
  est.registerPlugin("odom", Weighting{});
  Sim sim;
  est.submitFactor("odom", sim.relative(kT0, kT0 + 100'000'000));
  EXPECT_EQ(est.factorCounts().at("odom").rejected.at("before_init"), 1u);
}

// weighting.shared_information: a second plugin whose relative poses span two of the first's
// (ends on its stamps) is discounted against their chain; where the first is silent there is no
// chain and the factor keeps its covariance. `flag_every`: every n-th vio factor carries
// SOD_FACTOR_FLAG_SHARED_INPUT (0: none).
FactorCounts runSharedInformation(const std::string& factors, int flag_every) {
  Deployment d = makeDeployment();
  Estimator est(d);
  Sim sim;
  Weighting lio, vio;
  vio.shared_information_with = "lio";
  vio.shared_information_factors = factors;
  est.registerPlugin("lio", lio);
  est.registerPlugin("vio", vio);
  sod_time_ns last_lio = 0, last_vio = 0;
  int n_vio = 0;
  const sod_time_ns end = kT0 + 12'000'000'000;
  for (sod_time_ns t = kT0; t <= end; t += 5'000'000) {
    sim.imu(est, t);
    const double s = sec(t);
    if (est.initialized() && (t - kT0) % 100'000'000 == 0) {
      const bool lio_silent = s >= 8.0 && s < 9.0;
      if (!lio_silent && last_lio != 0) est.submitFactor("lio", sim.relative(last_lio, t));
      last_lio = lio_silent ? 0 : t;
      if ((t - kT0) % 200'000'000 == 0) {
        if (last_vio != 0) {
          sod_factor f = sim.relative(last_vio, t);
          if (flag_every > 0 && ++n_vio % flag_every == 0) f.flags = SOD_FACTOR_FLAG_SHARED_INPUT;
          est.submitFactor("vio", f);
        }
        last_vio = t;
      }
    }
    est.update();
  }
  est.finish();
  EXPECT_EQ(est.factorCounts().at("lio").shared_discounted, 0u);
  EXPECT_EQ(est.factorCounts().at("vio").rejectedTotal(), 0u);
  return est.factorCounts().at("vio");
}

TEST(Estimator, SharedInformationDiscountsAgainstTheReferenceChain) {
  const FactorCounts c = runSharedInformation("all", 0);
  // Equal covariances per link: the chain of two holds twice the variance of one vio factor,
  // so lambda = 2 on every axis and the vio keeps half its information (det ratio 2^-6).
  EXPECT_GT(c.shared_discounted, 20u);
  EXPECT_NEAR(c.shared_kept_logdet / c.shared_discounted, 6 * std::log(0.5), 0.05);
  // 8-9 s without lio links, and the first vio factor after init may start before the first
  // lio link: no chain, no discount.
  EXPECT_GE(c.shared_no_reference, 5u);
  EXPECT_LE(c.shared_no_reference, 7u);
  EXPECT_EQ(c.shared_not_flagged, 0u);
}

TEST(Estimator, SharedInformationByDefaultOnlyTouchesFlaggedFactors) {
  const FactorCounts none = runSharedInformation("flagged", 0);
  EXPECT_EQ(none.shared_discounted + none.shared_no_reference, 0u);
  EXPECT_EQ(none.shared_not_flagged, none.accepted);
  const FactorCounts half = runSharedInformation("flagged", 2);
  EXPECT_GT(half.shared_discounted, 10u);
  EXPECT_NEAR(static_cast<double>(half.shared_not_flagged), half.accepted / 2.0, 1.0);
  EXPECT_EQ(half.shared_discounted + half.shared_no_reference + half.shared_not_flagged,
            half.accepted);
}

}  // namespace
}  // namespace superodom
