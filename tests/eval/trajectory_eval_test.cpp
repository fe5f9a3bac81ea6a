#include "core/eval/trajectory_eval.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace superodom;
using IdxPair = std::pair<size_t, size_t>;

namespace {

RpeOptions rpeOpts(double delta, RpeUnit unit) {
  RpeOptions o;
  o.delta = delta;
  o.unit = unit;
  return o;
}

// A smooth 3-D test trajectory (a tilted figure-of-eight with varying heading), 10 Hz.
std::vector<StampedPose> makeTrajectory(size_t n) {
  std::vector<StampedPose> out;
  for (size_t i = 0; i < n; ++i) {
    const double s = 0.05 * static_cast<double>(i);
    StampedPose sp;
    sp.t = 1000000000LL + static_cast<sod_time_ns>(i) * 100000000LL;
    sp.p = {5 * std::sin(s), 3 * std::sin(2 * s), 0.5 * std::cos(0.7 * s)};
    sp.q = Eigen::AngleAxisd(s, Eigen::Vector3d::UnitZ()) *
           Eigen::AngleAxisd(0.1 * std::sin(s), Eigen::Vector3d::UnitX());
    out.push_back(sp);
  }
  return out;
}

std::vector<Eigen::Vector3d> positions(const std::vector<StampedPose>& t) {
  std::vector<Eigen::Vector3d> p;
  for (const auto& sp : t) p.push_back(sp.p);
  return p;
}

// est = S^-1 * gt for a known similarity S, so that aligning est onto gt must give S back.
std::vector<StampedPose> transformed(const std::vector<StampedPose>& gt, const Alignment& S) {
  std::vector<StampedPose> est = gt;
  const Eigen::Quaterniond qR(S.R);
  for (auto& sp : est) {
    sp.p = S.R.transpose() * (sp.p - S.t) / S.s;
    sp.q = qR.conjugate() * sp.q;
  }
  return est;
}

Alignment knownSimilarity(double scale) {
  Alignment S;
  S.R = (Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
         Eigen::AngleAxisd(-0.3, Eigen::Vector3d::UnitY()) *
         Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()))
            .matrix();
  S.t = {10.0, -4.0, 2.5};
  S.s = scale;
  return S;
}

}  // namespace

TEST(Umeyama, RecoversKnownSe3AndSim3Exactly) {
  const auto gt = makeTrajectory(300);
  for (double scale : {1.0, 0.37}) {
    const Alignment S = knownSimilarity(scale);
    const auto est = transformed(gt, S);
    const Alignment a = alignUmeyama(positions(est), positions(gt), scale != 1.0);
    EXPECT_LT((a.R - S.R).norm(), 1e-10);
    EXPECT_LT((a.t - S.t).norm(), 1e-9);
    EXPECT_NEAR(a.s, S.s, 1e-12);
    const auto ate = computeAte(applyAlignment(a, est), gt);
    EXPECT_LT(ate.translation.max, 1e-9);
    EXPECT_LT(ate.rotation_deg.max, 1e-6);
  }
}

TEST(Umeyama, NoisyPointsGiveLeastSquaresOptimum) {
  const auto gt = makeTrajectory(400);
  const Alignment S = knownSimilarity(1.0);
  auto est = transformed(gt, S);
  std::mt19937 rng(42);
  std::normal_distribution<double> n(0.0, 0.02);
  for (auto& sp : est) sp.p += Eigen::Vector3d(n(rng), n(rng), n(rng));
  const Alignment a = alignUmeyama(positions(est), positions(gt), false);
  EXPECT_LT(Eigen::AngleAxisd(a.R.transpose() * S.R).angle(), 2e-3);
  EXPECT_LT((a.t - S.t).norm(), 0.01);
  // Optimality: any small perturbation of the solution increases the squared error.
  auto cost = [&](const Alignment& al) {
    double c = 0;
    for (size_t i = 0; i < gt.size(); ++i) c += (gt[i].p - al.apply(est[i].p)).squaredNorm();
    return c;
  };
  const double c0 = cost(a);
  for (int k = 0; k < 6; ++k) {
    for (double sign : {-1.0, 1.0}) {
      Alignment b = a;
      if (k < 3) {
        b.t[k] += sign * 1e-3;
      } else {
        b.R = a.R * Eigen::AngleAxisd(sign * 1e-4, Eigen::Vector3d::Unit(k - 3)).matrix();
      }
      EXPECT_GT(cost(b), c0);
    }
  }
  // Expected ATE of N(0, 0.02^2 I3) noise is about 0.02*sqrt(3) = 0.0346 m.
  const auto ate = computeAte(applyAlignment(a, est), gt);
  EXPECT_NEAR(ate.translation.rmse, 0.02 * std::sqrt(3.0), 0.003);
}

TEST(Umeyama, DegenerateInputThrows) {
  std::vector<Eigen::Vector3d> line, line2;
  for (int i = 0; i < 10; ++i) {
    line.emplace_back(i, 0, 0);
    line2.emplace_back(0, i, 0);
  }
  EXPECT_THROW(alignUmeyama(line, line2, false), std::invalid_argument);
  EXPECT_THROW(alignUmeyama({line[0], line[1]}, {line[0], line[1]}, false), std::invalid_argument);
  EXPECT_THROW(alignUmeyama(line, {line[0]}, false), std::invalid_argument);
}

TEST(PositionYaw, RecoversYawAndTranslationAndLeavesRollPitch) {
  const auto gt = makeTrajectory(300);
  Alignment S;
  S.R = Eigen::AngleAxisd(-2.0, Eigen::Vector3d::UnitZ()).matrix();
  S.t = {1, 2, 3};
  const auto est = transformed(gt, S);
  const Alignment a = alignPositionYaw(positions(est), positions(gt));
  EXPECT_LT((a.R - S.R).norm(), 1e-10);
  EXPECT_LT((a.t - S.t).norm(), 1e-9);
  // A tilt that posyaw must not remove (it is observable for a VIO through gravity).
  Alignment tilt = S;
  tilt.R = S.R * Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()).matrix();
  const Alignment b = alignPositionYaw(positions(transformed(gt, tilt)), positions(gt));
  EXPECT_NEAR(std::abs(b.R(2, 2) - 1.0), 0.0, 1e-12);  // still a pure yaw
  EXPECT_THROW(alignPositionYaw({Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 1)},
                                {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 1)}),
               std::invalid_argument);
}

TEST(ErrorStats, HandComputedValues) {
  const ErrorStats s = computeErrorStats({4.0, 1.0, 3.0, 2.0});
  EXPECT_EQ(s.count, 4u);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(7.5));
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 4.0);
  EXPECT_DOUBLE_EQ(computeErrorStats({3.0, 1.0, 2.0}).median, 2.0);
  EXPECT_EQ(computeErrorStats({}).count, 0u);
}

TEST(Association, NearestWithinToleranceFromShorterTrajectory) {
  std::vector<StampedPose> gt(10), est(4);
  for (size_t i = 0; i < gt.size(); ++i) gt[i].t = static_cast<sod_time_ns>(i) * 100000000LL;
  est[0].t = 4000000;    // 4 ms after gt 0
  est[1].t = 196000000;  // 4 ms before gt 2
  est[2].t = 350000000;  // 50 ms from gt 3 and 4: beyond 10 ms
  est[3].t = 905000000;  // 5 ms after gt 9
  const auto pairs = associateByTime(est, gt, 0.01);
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(pairs[0], IdxPair(0, 0));
  EXPECT_EQ(pairs[1], IdxPair(1, 2));
  EXPECT_EQ(pairs[2], IdxPair(3, 9));
  // Symmetric when the estimate is the longer one: pairs stay (est, gt).
  const auto swapped = associateByTime(gt, est, 0.01);
  ASSERT_EQ(swapped.size(), 3u);
  EXPECT_EQ(swapped[1], IdxPair(2, 1));
}

TEST(Rpe, ConstantPerStepDriftIsMeasuredExactly) {
  // gt moves 1 m/step along its heading; est moves 1.1 m/step and turns 0.01 rad more per step.
  std::vector<StampedPose> gt, est;
  Eigen::Vector3d pg(0, 0, 0), pe(0, 0, 0);
  double yg = 0, ye = 0;
  for (int i = 0; i < 50; ++i) {
    StampedPose a, b;
    a.t = b.t = i * 100000000LL;
    a.p = pg;
    b.p = pe;
    a.q = Eigen::AngleAxisd(yg, Eigen::Vector3d::UnitZ());
    b.q = Eigen::AngleAxisd(ye, Eigen::Vector3d::UnitZ());
    gt.push_back(a);
    est.push_back(b);
    pg += a.q * Eigen::Vector3d(1, 0, 0);
    pe += b.q * Eigen::Vector3d(1.1, 0, 0);
    yg += 0.02;
    ye += 0.03;
  }
  const RpeResult r = computeRpe(est, gt, rpeOpts(1, RpeUnit::kFrames));
  ASSERT_EQ(r.pairs.size(), 49u);
  EXPECT_NEAR(r.translation.max, 0.1, 1e-12);
  EXPECT_NEAR(r.translation.min, 0.1, 1e-12);
  EXPECT_NEAR(r.rotation_deg.rmse, 0.01 * 180 / M_PI, 1e-9);
  // 4.5 m of path is first reached at index 5 (est: 5.5 m; gt: 5 m), then again 5 frames on
  // each time; the first pair starts there, not at 0: (5, 10) ... (40, 45).
  for (const bool from_ref : {false, true}) {
    RpeOptions o = rpeOpts(4.5, RpeUnit::kMeters);
    o.pairs_from_reference = from_ref;
    const RpeResult m = computeRpe(est, gt, o);
    ASSERT_EQ(m.pairs.size(), 8u);
    EXPECT_EQ(m.pairs[0], IdxPair(5, 10));
    EXPECT_EQ(m.pairs[7], IdxPair(40, 45));
    EXPECT_NEAR(m.rotation_deg.max, 0.05 * 180 / M_PI, 1e-9);
  }
  // RPE does not depend on the global frame of the estimate.
  const RpeResult moved =
      computeRpe(transformed(est, knownSimilarity(1.0)), gt, rpeOpts(1, RpeUnit::kFrames));
  EXPECT_NEAR(moved.translation.rmse, r.translation.rmse, 1e-9);
  EXPECT_NEAR(moved.rotation_deg.rmse, r.rotation_deg.rmse, 1e-9);
  EXPECT_THROW(computeRpe(est, gt, rpeOpts(0.5, RpeUnit::kFrames)), std::invalid_argument);
  EXPECT_THROW(computeRpe(est, gt, rpeOpts(0.0, RpeUnit::kMeters)), std::invalid_argument);
  EXPECT_EQ(computeRpe(est, gt, rpeOpts(1000.0, RpeUnit::kMeters)).translation.count, 0u);
}

// evo/core/filters.py filter_pairs_by_index: consecutive (0,d),(d,2d),... ; all pairs (i,i+d).
TEST(RpePairs, ByFrames) {
  EXPECT_EQ(rpePairsByFrames(10, 3, false), (std::vector<IdxPair>{{0, 3}, {3, 6}, {6, 9}}));
  EXPECT_EQ(rpePairsByFrames(9, 3, false), (std::vector<IdxPair>{{0, 3}, {3, 6}}));
  const auto all = rpePairsByFrames(10, 3, true);
  ASSERT_EQ(all.size(), 7u);
  EXPECT_EQ(all.front(), IdxPair(0, 3));
  EXPECT_EQ(all.back(), IdxPair(6, 9));
  EXPECT_TRUE(rpePairsByFrames(3, 3, false).empty());
}

// Consecutive pairs by path: the sum restarts at 0 at each kept index, and the kept indices are
// paired with each other (the start index 0 is not one of them).
TEST(RpePairs, ByPathConsecutive) {
  // Steps of 1, 2, 1, 1, 3, 0.5, 0.5, 1 m along x.
  const std::vector<double> steps{1, 2, 1, 1, 3, 0.5, 0.5, 1};
  std::vector<Eigen::Vector3d> p{Eigen::Vector3d::Zero()};
  for (double s : steps) p.push_back(p.back() + Eigen::Vector3d(s, 0, 0));
  // delta 2: sums reach 2 at index 2 (1+2=3), then 4 (1+1), then 5 (3), then 8 (0.5+0.5+1).
  EXPECT_EQ(rpePairsByPath(p, 2.0, 0.0, false), (std::vector<IdxPair>{{2, 4}, {4, 5}, {5, 8}}));
  // Exactly reaching delta counts (>=): delta 3 is reached at 2 (1+2) and 5 (1+1+3); the
  // last 2 m do not reach it again.
  EXPECT_EQ(rpePairsByPath(p, 3.0, 0.0, false), (std::vector<IdxPair>{{2, 5}}));
  EXPECT_TRUE(rpePairsByPath(p, 100.0, 0.0, false).empty());
}

// All pairs by path against a brute-force reading of evo's definition: for each i the first j > i
// minimising |D_j - D_i - delta|, kept within the tolerance; with standing-still runs (equal D).
TEST(RpePairs, ByPathAllPairsMatchesBruteForce) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> step(0.0, 1.0);
  std::vector<Eigen::Vector3d> p{Eigen::Vector3d::Zero()};
  for (int k = 0; k < 400; ++k) {
    const double s = (k % 17 < 3) ? 0.0 : step(rng);  // some poses do not move
    p.push_back(p.back() + Eigen::Vector3d(s, 0.3 * s, 0));
  }
  std::vector<double> D(p.size(), 0.0);
  for (size_t k = 1; k < p.size(); ++k) {
    const Eigen::Vector3d d = p[k - 1] - p[k];
    D[k] = D[k - 1] + std::sqrt(d.x() * d.x() + d.y() * d.y() + d.z() * d.z());
  }
  for (const double delta : {0.5, 3.0, 10.0}) {
    const double tol = 0.1 * delta;
    std::vector<IdxPair> expect;
    for (size_t i = 0; i + 1 < p.size(); ++i) {
      size_t best = i + 1;
      for (size_t j = i + 1; j < p.size(); ++j) {
        if (std::abs(D[j] - D[i] - delta) < std::abs(D[best] - D[i] - delta)) best = j;
      }
      if (std::abs(D[best] - D[i] - delta) <= tol) expect.emplace_back(i, best);
    }
    const auto got = rpePairsByPath(p, delta, tol, true);
    EXPECT_EQ(got, expect) << "delta " << delta;
    EXPECT_GT(got.size(), 50u);
  }
}

TEST(Ate, RotationErrorIsAngleOfRelativeRotation) {
  std::vector<StampedPose> gt(1), est(1);
  est[0].q = Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 1, 0).normalized());
  est[0].p = {0, 3, 4};
  const auto ate = computeAte(est, gt);
  EXPECT_NEAR(ate.translation.rmse, 5.0, 1e-12);
  EXPECT_NEAR(ate.rotation_deg.rmse, 0.5 * 180 / M_PI, 1e-9);
  EXPECT_THROW(computeAte({}, {}), std::invalid_argument);
}
