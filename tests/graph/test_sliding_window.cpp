#include "core/graph/sliding_window.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cstring>

#include "tests/graph/window_sim.h"

namespace superodom {
namespace {

double rotErr(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return so3::Log(Eigen::Quaterniond(a.inverse() * b)).norm();
}

struct WindowVsBatch {
  double max_dp = 0, max_dth = 0, max_dv = 0, err_window = 0, err_batch = 0;
};

// Runs the same simulated factors through a 10-node window with marginalisation and through a
// full batch (no marginalisation, every node kept), both solved after every node, and compares
// the newest state after each solve.
WindowVsBatch compareWindowWithBatch(double sigma_p, double sigma_theta) {
  const auto s = test::makeScenario(60, 11, sigma_p, sigma_theta);
  WindowOptions wo;
  wo.window_size = 10;
  // The gauge anchor (a deliberate approximation, tested below) holds the oldest node's
  // position and yaw during a solve; the batch has no such constraint. This test checks the
  // Schur-complement prior itself, so both run without it.
  wo.anchor_gauge = false;
  SlidingWindowGraph window(wo);
  WindowOptions bo = wo;
  bo.window_size = 1000;
  SlidingWindowGraph batch(bo);
  WindowVsBatch out;
  std::vector<NavState> newest_window;
  test::runScenario(s, window, true, [&](SlidingWindowGraph& g, size_t, const auto& rep) {
    EXPECT_TRUE(rep.usable);
    EXPECT_LE(g.size(), wo.window_size);
    newest_window.push_back(g.newest());
  });
  test::runScenario(s, batch, false, [&](SlidingWindowGraph& g, size_t k, const auto&) {
    const NavState a = newest_window[k - 1], b = g.newest();
    out.max_dp = std::max(out.max_dp, (a.p_W - b.p_W).norm());
    out.max_dth = std::max(out.max_dth, rotErr(a.q_WB, b.q_WB));
    out.max_dv = std::max(out.max_dv, (a.v_W - b.v_W).norm());
  });
  EXPECT_EQ(batch.size(), 60u);
  EXPECT_EQ(window.size(), 10u);
  out.err_window = (window.newest().p_W - s.truth.back().p_W).norm();
  out.err_batch = (batch.newest().p_W - s.truth.back().p_W).norm();
  std::cout << "odometry noise " << sigma_p << " m / " << sigma_theta
            << " rad: window vs batch max |dp| " << out.max_dp << " m, |dtheta| " << out.max_dth
            << " rad, |dv| " << out.max_dv << " m/s; final error to truth: window "
            << out.err_window << " m, batch " << out.err_batch << " m\n";
  return out;
}

TEST(SlidingWindowGraph, MarginalisedWindowMatchesFullBatch) {
  // The Schur-complement prior is exact for a linear problem; the remaining difference comes from
  // linearising the removed factors once (first estimates), so it scales with how far the
  // estimates move after marginalisation, i.e. with the measurement noise. Stated tolerances:
  //   odometry 1 mm / 0.03 deg per step: 1.5 mm, 0.03 deg, 1.5 mm/s
  //   odometry 2 cm / 0.57 deg per step: 1 cm, 0.3 deg, 5 mm/s (final error to truth ~17 cm)
  const auto lo = compareWindowWithBatch(0.001, 0.0005);
  EXPECT_LT(lo.max_dp, 1.5e-3);
  EXPECT_LT(lo.max_dth, 5e-4);
  EXPECT_LT(lo.max_dv, 1.5e-3);
  const auto hi = compareWindowWithBatch(0.02, 0.01);
  EXPECT_LT(hi.max_dp, 1e-2);
  EXPECT_LT(hi.max_dth, 5e-3);
  EXPECT_LT(hi.max_dv, 5e-3);
  // The window is as good as the batch against the truth (within 5%).
  EXPECT_LT(hi.err_window, 1.05 * hi.err_batch + 1e-3);
  EXPECT_LT(lo.err_window, 1.05 * lo.err_batch + 1e-3);
}

TEST(SlidingWindowGraph, DeterministicAndBounded) {
  const auto s = test::makeScenario(35, 21);
  WindowOptions wo;
  std::vector<double> bytes[2];
  for (int run = 0; run < 2; ++run) {
    SlidingWindowGraph g(wo);
    test::runScenario(s, g, true, [&](SlidingWindowGraph& g, size_t k, const auto&) {
      if (k > wo.window_size) {
        EXPECT_EQ(g.size(), wo.window_size);
        // One IMU and one relative-pose factor per remaining interval, and one prior on the
        // oldest node (15 residuals).
        EXPECT_EQ(g.numFactors(), 2 * (wo.window_size - 1));
        EXPECT_EQ(g.priorDimension(), 15u);
      }
      const NavState x = g.newest();
      for (const double* p : {x.p_W.data(), x.v_W.data(), x.b_a.data(), x.b_g.data()}) {
        bytes[run].insert(bytes[run].end(), p, p + 3);
      }
      bytes[run].insert(bytes[run].end(), x.q_WB.coeffs().data(), x.q_WB.coeffs().data() + 4);
    });
    const auto P = g.covariance(g.size() - 1);
    bytes[run].insert(bytes[run].end(), P.data(), P.data() + 225);
  }
  ASSERT_EQ(bytes[0].size(), bytes[1].size());
  EXPECT_EQ(0, std::memcmp(bytes[0].data(), bytes[1].data(), bytes[0].size() * sizeof(double)));
}

TEST(SlidingWindowGraph, WithoutImuFactorsTheWindowIsTheChainedOdometry) {
  // The LOAM-like baseline (imu_factors = false): no IMU information in the window, so the
  // newest pose is the initial pose composed with every relative pose (the weak links from the
  // IMU guesses move it by < 1e-6 of the odometry's weight), and biases stay at the initial
  // estimate however many nodes are marginalised.
  const auto s = test::makeScenario(30, 41);
  WindowOptions wo;
  wo.imu_factors = false;
  SlidingWindowGraph g(wo);
  Eigen::Vector3d p = s.x0_est.p_W;
  Eigen::Quaterniond q = s.x0_est.q_WB;
  double max_dp = 0, max_dth = 0;
  test::runScenario(s, g, true, [&](SlidingWindowGraph& graph, size_t k, const auto& rep) {
    EXPECT_TRUE(rep.usable);
    p += q * s.rel[k - 1].t;
    q = (q * s.rel[k - 1].q).normalized();
    const NavState x = graph.newest();
    max_dp = std::max(max_dp, (x.p_W - p).norm());
    max_dth = std::max(max_dth, rotErr(x.q_WB, q));
    EXPECT_EQ(x.b_a, s.x0_est.b_a);
    EXPECT_EQ(x.b_g, s.x0_est.b_g);
  });
  EXPECT_EQ(g.size(), wo.window_size);
  EXPECT_LT(max_dp, 1e-6);
  EXPECT_LT(max_dth, 1e-6);
  // With IMU factors the same data pull the estimate away from the chained odometry.
  SlidingWindowGraph fused{WindowOptions{}};
  test::runScenario(s, fused, true, [](SlidingWindowGraph&, size_t, const auto&) {});
  EXPECT_GT((fused.newest().p_W - p).norm(), 1e-3);
  // Velocity is the caller's (finite differences in the runtime); the covariance stays SPD with
  // the initial prior's velocity and bias blocks.
  g.setVelocity(g.size() - 1, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(g.newest().v_W, Eigen::Vector3d(1, 2, 3));
  EXPECT_THROW(g.setVelocity(100, Eigen::Vector3d::Zero()), std::out_of_range);
  const auto P = g.covariance(g.size() - 1);
  Eigen::SelfAdjointEigenSolver<Matrix15d> es(P);
  EXPECT_GT(es.eigenvalues().minCoeff(), 0.0);
  EXPECT_NEAR(P(12, 12), s.prior_cov(12, 12), 1e-12);
  // The pose block accumulates the odometry noise of the 29 steps (2 cm each, in 3D).
  EXPECT_GT(std::sqrt(P(0, 0) + P(1, 1) + P(2, 2)), 0.02 * std::sqrt(29.0) * 0.5);
}

TEST(SlidingWindowGraph, GaugeAnchorHoldsOldestPositionAndYawOnly) {
  // With the anchor, a solve leaves the oldest node's position and yaw where they were when it
  // became the oldest (within the anchor's sigmas), while its roll/pitch, velocity and biases
  // still move; the reported covariance does not contain the anchor.
  const auto s = test::makeScenario(25, 51, 0.02, 0.01);
  WindowOptions on, off;
  off.anchor_gauge = false;
  SlidingWindowGraph a(on), b(off);
  double max_dp = 0, max_dyaw = 0, max_dv = 0;
  NavState oldest_before;
  bool have = false;
  test::runScenario(s, a, true, [&](SlidingWindowGraph& g, size_t, const auto&) {
    const NavState x = g.state(0);
    if (have && x.t == oldest_before.t) {
      max_dp = std::max(max_dp, (x.p_W - oldest_before.p_W).norm());
      const Eigen::Vector3d phi =
          so3::Log(Eigen::Quaterniond(oldest_before.q_WB.inverse() * x.q_WB));
      max_dyaw = std::max(max_dyaw, std::abs((oldest_before.q_WB * phi).z()));
      max_dv = std::max(max_dv, (x.v_W - oldest_before.v_W).norm());
    }
    oldest_before = g.state(0);  // after this solve; the next solve starts here
    have = true;
  });
  test::runScenario(s, b, true, [](SlidingWindowGraph&, size_t, const auto&) {});
  EXPECT_LT(max_dp, 0.01);
  EXPECT_LT(max_dyaw, 1e-3);
  EXPECT_GT(max_dv, 1e-4);  // the anchor does not freeze the node
  // Same data, anchored or not: the trajectories agree to the anchor's scale, and the covariance
  // of the newest node is computed without the anchor either way.
  EXPECT_LT((a.newest().p_W - b.newest().p_W).norm(), 0.2);
  const auto Pa = a.covariance(a.size() - 1), Pb = b.covariance(b.size() - 1);
  EXPECT_LT((Pa - Pb).norm(), 0.2 * Pb.norm());
}

TEST(SlidingWindowGraph, CovarianceIsPositiveDefiniteAndShrinksWithData) {
  const auto s = test::makeScenario(15, 31);
  WindowOptions wo;
  SlidingWindowGraph g(wo);
  test::runScenario(s, g, true, [](SlidingWindowGraph&, size_t, const auto&) {});
  const auto P = g.covariance(g.size() - 1);
  Eigen::SelfAdjointEigenSolver<Matrix15d> es(P);
  EXPECT_GT(es.eigenvalues().minCoeff(), 0.0);
  // Gyro bias is observed by the relative rotations: its std-dev drops below the 0.01 rad/s
  // prior.
  EXPECT_LT(std::sqrt(P(12, 12)), 0.01);
  EXPECT_THROW(g.covariance(100), std::out_of_range);
}

TEST(SlidingWindowGraph, EnuAlignmentAndOtherFactors) {
  // GNSS-like positions of an antenna in an ENU frame rotated by 0.6 rad and shifted, plus body
  // velocities (wheel) and one absolute pose; T_E_W must be recovered.
  auto s = test::makeScenario(40, 41);
  const double yaw = 0.6;
  const Eigen::Vector3d t_E(10.0, -5.0, 2.0), lever(0.2, 0.0, 0.1);
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::mt19937 rng(5);
  std::normal_distribution<double> n01(0, 1);
  WindowOptions wo;
  SlidingWindowGraph g(wo);
  g.initialize(s.x0_est, s.prior_cov);
  for (size_t k = 1; k < s.node_t.size(); ++k) {
    const NavState prev = g.newest();
    auto pre = std::make_shared<ImuPreintegration>(ImuPreintegration::fromSamples(
        s.imu.samples, s.node_t[k - 1], s.node_t[k], prev.b_a, prev.b_g, s.noise));
    NavState guess = pre->predict(prev, Eigen::Vector3d(0, 0, -wo.gravity));
    guess.t = s.node_t[k];
    g.addNode(guess, pre);
    g.addRelativePose(s.node_t[k - 1], s.node_t[k], s.rel[k - 1].t, s.rel[k - 1].q, s.rel_cov,
                      RobustLoss::kHuber, 3.0);
    const NavState& x = s.truth[k];
    const Eigen::Vector3d fix =
        Rz * (x.p_W + x.q_WB * lever) + t_E + 0.05 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    g.addAbsolutePosition(s.node_t[k], fix, lever, true, 0.05 * 0.05 * Eigen::Matrix3d::Identity(),
                          RobustLoss::kCauchy, 2.0);
    g.addBodyVelocity(s.node_t[k], x.q_WB.inverse() * x.v_W,
                      0.05 * 0.05 * Eigen::Matrix3d::Identity(), RobustLoss::kNone, 1.0);
    if (k == 20) {
      Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
      g.addAbsolutePose(s.node_t[k], x.p_W, x.q_WB, cov, RobustLoss::kNone, 1.0);
    }
    EXPECT_TRUE(g.solve().usable);
    if (g.size() > wo.window_size) g.marginalizeOldest();
  }
  const auto enu = g.enuAlignment();
  ASSERT_TRUE(enu.has_value());
  EXPECT_NEAR(enu->first, yaw, 0.02);
  EXPECT_LT((enu->second - t_E).norm(), 0.1);
  EXPECT_LT((g.newest().p_W - s.truth.back().p_W).norm(), 0.05);
}

// A node a millisecond after another (a GNSS fix next to a wheel factor) carries ~1e12 of bias
// random-walk information against metre-level position terms. The reported covariance and the
// marginalisation prior must not lose the weak directions to that dynamic range: the newest
// node's position sd must match the run without the extra nodes. (A floor relative to the
// largest eigenvalue gave sd ~1 mm here, against ~0.3 m.)
TEST(SlidingWindowGraph, CloseNodesKeepTheCovarianceOfWeakDirections) {
  const auto s = test::makeScenario(30, 61);
  auto run = [&](bool extra_nodes) {
    WindowOptions wo;
    wo.window_size = 8;
    SlidingWindowGraph g(wo);
    g.initialize(s.x0_est, s.prior_cov);
    auto add_node = [&](int64_t t) {
      const NavState prev = g.newest();
      auto pre = std::make_shared<ImuPreintegration>(
          ImuPreintegration::fromSamples(s.imu.samples, prev.t, t, prev.b_a, prev.b_g, s.noise));
      NavState guess = pre->predict(prev, Eigen::Vector3d(0, 0, -wo.gravity));
      guess.t = t;
      g.addNode(guess, pre);
    };
    for (size_t k = 1; k < s.node_t.size(); ++k) {
      add_node(s.node_t[k]);
      const NavState& x = s.truth[k];
      // Weak W positions (1 m): the directions the test is about.
      g.addAbsolutePosition(s.node_t[k], x.p_W, Eigen::Vector3d::Zero(), false,
                            Eigen::Matrix3d::Identity(), RobustLoss::kNone, 1.0);
      if (extra_nodes) add_node(s.node_t[k] + 1000000);  // 1 ms later, IMU factor only
      EXPECT_TRUE(g.solve().usable);
      while (g.size() > wo.window_size) g.marginalizeOldest();
    }
    const Matrix15d P = g.covariance(extra_nodes ? g.size() - 2 : g.size() - 1);
    return Eigen::Vector3d(P.diagonal().head<3>().cwiseSqrt());
  };
  const Eigen::Vector3d sd_plain = run(false), sd_close = run(true);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GT(sd_plain[i], 0.05) << i;  // the fixes, not the IMU, set it
    EXPECT_NEAR(sd_close[i] / sd_plain[i], 1.0, 0.1)
        << i << ": " << sd_close.transpose() << " vs " << sd_plain.transpose();
  }
}

TEST(SlidingWindowGraph, RejectsBadCalls) {
  const auto s = test::makeScenario(3, 51);
  WindowOptions wo;
  SlidingWindowGraph g(wo);
  EXPECT_THROW(g.marginalizeOldest(), std::logic_error);
  EXPECT_THROW(g.solve(), std::logic_error);
  Matrix15d bad = s.prior_cov;
  bad(0, 0) = -1;
  EXPECT_THROW(g.initialize(s.x0_est, bad), std::invalid_argument);
  g.initialize(s.x0_est, s.prior_cov);
  auto pre = std::make_shared<ImuPreintegration>(ImuPreintegration::fromSamples(
      s.imu.samples, s.node_t[0], s.node_t[1] - 5000000, s.x0_est.b_a, s.x0_est.b_g, s.noise));
  NavState guess = s.truth[1];
  EXPECT_THROW(g.addNode(guess, pre), std::invalid_argument);  // span mismatch
  guess.t = s.node_t[0];
  EXPECT_THROW(g.addNode(guess, pre), std::invalid_argument);  // not after newest
  EXPECT_THROW(
      g.addRelativePose(s.node_t[0], 42, s.rel[0].t, s.rel[0].q, s.rel_cov, RobustLoss::kNone, 1.0),
      std::invalid_argument);
  EXPECT_THROW(g.addBodyVelocity(s.node_t[0], Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(),
                                 RobustLoss::kHuber, -1.0),
               std::invalid_argument);
  EXPECT_THROW(g.marginalizeOldest(), std::logic_error);
  EXPECT_TRUE(g.hasNode(s.node_t[0]));
  EXPECT_FALSE(g.enuAlignment().has_value());
}

// The banded (sparse QR) covariance that takes over beyond kDenseCovarianceMaxNodes agrees with
// the dense reference on every node of a window, with relative poses, weak W positions, close
// nodes (the dynamic range of the test above) and ENU fixes (the T_E_W block), after
// marginalisations (the prior). Its reason to exist: the dense QR of a 100-node window cost
// ~0.3 s per call and made 10 s of LiDAR input take 76 s of CPU.
TEST(SlidingWindowGraph, BandedCovarianceMatchesTheDenseOne) {
  const auto s = test::makeScenario(26, 71);
  WindowOptions wo;
  wo.window_size = 20;
  SlidingWindowGraph g(wo);
  g.initialize(s.x0_est, s.prior_cov);
  auto add_node = [&](int64_t t) {
    const NavState prev = g.newest();
    auto pre = std::make_shared<ImuPreintegration>(
        ImuPreintegration::fromSamples(s.imu.samples, prev.t, t, prev.b_a, prev.b_g, s.noise));
    NavState guess = pre->predict(prev, Eigen::Vector3d(0, 0, -wo.gravity));
    guess.t = t;
    g.addNode(guess, pre);
  };
  for (size_t k = 1; k < s.node_t.size(); ++k) {
    add_node(s.node_t[k]);
    g.addRelativePose(s.node_t[k - 1], s.node_t[k], s.rel[k - 1].t, s.rel[k - 1].q, s.rel_cov,
                      RobustLoss::kNone, 1.0);
    const NavState& x = s.truth[k];
    if (k % 3 == 0)
      g.addAbsolutePosition(s.node_t[k], x.p_W, Eigen::Vector3d::Zero(), true,
                            4.0 * Eigen::Matrix3d::Identity(), RobustLoss::kNone, 1.0);
    if (k % 5 == 0) add_node(s.node_t[k] + 1000000);  // 1 ms later, IMU factor only
    EXPECT_TRUE(g.solve().usable);
    while (g.size() > wo.window_size) g.marginalizeOldest();
  }
  ASSERT_GT(g.size(), SlidingWindowGraph::kDenseCovarianceMaxNodes);
  ASSERT_TRUE(g.enuAlignment().has_value());
  using M = SlidingWindowGraph::CovarianceMethod;
  for (size_t i = 0; i < g.size(); ++i) {
    const Matrix15d A = g.covariance(i, M::kDense), B = g.covariance(i, M::kBanded);
    // Compared in the standard deviations of the dense result (a correlation-like measure that
    // treats well and weakly determined directions alike).
    const Eigen::Matrix<double, 15, 1> sd = A.diagonal().cwiseSqrt();
    const Matrix15d rel = (B - A).cwiseQuotient(sd * sd.transpose());
    EXPECT_LT(rel.cwiseAbs().maxCoeff(), 1e-6) << "node " << i;
  }
  // covariance(i) picks the banded method for this window.
  EXPECT_EQ(g.covariance(g.size() - 1), g.covariance(g.size() - 1, M::kBanded));
}

}  // namespace
}  // namespace superodom
