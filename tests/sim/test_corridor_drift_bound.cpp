// What any estimator can reach on the simulated corridor when nothing but the IMU observes the
// corridor axis (x): LiDAR sees flat walls with no end in range (the scenario's description), so
// x is the accelerometer's double integral. An oracle is given everything else exactly -- the
// true orientation at every sample, the true initial position and velocity -- and only its
// accelerometer bias differs:
//   truth:  the true b_a(t) at every sample: only the white noise is left (integrator check);
//   exact:  the true b_a(t0), held: the bias random walk is left;
//   static: b_a from the mean specific force over the first 1 s at rest (what the core's static
//           start sees, "roll/pitch and gyro bias from 1.000 s at rest"): the start's noise too.
// The estimate is the ground truth with x replaced by the oracle's x; ATE after an SE(3) fit, as
// `superodom eval --align se3`. issue #5 asks sim_lio for <= 0.10 m on the default 60 s run; the
// "static" oracle's median over seeds 1..10 is above that (measured: 0.21 m; seed 1: 0.12 m;
// "exact": 0.090 m, "truth": 0.057 m), so no estimator
// with this IMU and a 1 s static start can meet it without another sensor along x.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "core/eval/trajectory_eval.h"
#include "core/sim/simulator.h"

namespace superodom::sim {
namespace {

struct Bound {
  double truth = 0, exact = 0, static_start = 0;  // ATE rmse [m]
};

Bound corridorBound(uint64_t seed, double duration_s, double static_s) {
  SimulateOptions o;
  o.scenario = "corridor";
  o.seed = seed;
  o.duration_s = duration_s;
  o.enable_lidar = o.enable_camera = o.enable_wheel = o.enable_gnss = false;
  const SimulatedRun run = simulateInMemory(o);
  std::vector<Eigen::Vector3d> f;  // specific force a_B [m/s^2] per sample
  for (const auto& m : run.measurements) {
    if (m.kind == SOD_MEAS_IMU) f.emplace_back(m.imu.acc[0], m.imu.acc[1], m.imu.acc[2]);
  }
  const auto& gt = run.ground_truth;
  EXPECT_EQ(f.size(), gt.size());
  const size_t n = std::min(f.size(), gt.size());
  const Eigen::Vector3d g_W(0, 0, -9.81);
  // At rest a_B = -R^T g_W + b_a + noise, so the mean of a_B + R^T g_W estimates b_a.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int count = 0;
  for (size_t k = 0; k < n && 1e-9 * static_cast<double>(gt[k].t - gt[0].t) <= static_s; ++k) {
    sum += f[k] + gt[k].q_W_B.conjugate() * g_W;
    ++count;
  }
  const Eigen::Vector3d b_static = sum / count;

  auto ate = [&](int mode) {
    Eigen::Vector3d p = gt[0].p_W, v = gt[0].v_W;
    std::vector<StampedPose> est, ref;
    for (size_t k = 0; k < n; ++k) {
      if (k > 0) {
        const double dt = 1e-9 * static_cast<double>(gt[k].t - gt[k - 1].t);
        const Eigen::Vector3d b = mode == 0 ? gt[k - 1].b_a : mode == 1 ? gt[0].b_a : b_static;
        const Eigen::Vector3d a_W = gt[k - 1].q_W_B * (f[k - 1] - b) + g_W;
        p += v * dt + 0.5 * a_W * dt * dt;
        v += a_W * dt;
      }
      if (k % 40) continue;  // 10 Hz, like the keyframes
      StampedPose r{gt[k].t, gt[k].p_W, gt[k].q_W_B}, e = r;
      e.p.x() = p.x();
      ref.push_back(r);
      est.push_back(e);
    }
    std::vector<Eigen::Vector3d> pe, pr;
    for (size_t i = 0; i < est.size(); ++i) pe.push_back(est[i].p), pr.push_back(ref[i].p);
    const Alignment a = computeAlignment(pe, pr, AlignmentMode::kSe3);
    return computeAte(applyAlignment(a, est), ref).translation.rmse;
  };
  return {ate(0), ate(1), ate(2)};
}

// The median as `superodom eval` reports it.
double median(const std::vector<double>& v) { return computeErrorStats(v).median; }

TEST(CorridorDriftBound, StaticStartOracleMedianIsAboveTheIssueTarget) {
  std::vector<double> truth, exact, static_start;
  std::printf("seed | truth b_a(t) | exact b_a(t0) | 1 s static mean   (ATE rmse [m], 60 s)\n");
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    const Bound b = corridorBound(seed, 60.0, 1.0);
    std::printf("%4lu | %12.4f | %13.4f | %15.4f\n", static_cast<unsigned long>(seed), b.truth,
                b.exact, b.static_start);
    truth.push_back(b.truth);
    exact.push_back(b.exact);
    static_start.push_back(b.static_start);
  }
  std::printf("median | %10.4f | %13.4f | %15.4f\n", median(truth), median(exact),
              median(static_start));
  // The integrator is right: with the true bias only the white noise is left. Its x error has
  // sd sigma_a T^1.5 / sqrt(3) = 0.16 m at 60 s (sigma_a = 5.9e-4 m/s^2/sqrt(Hz)), about a third
  // of that after the SE(3) fit (measured median 0.057 m); a wrong sign or frame gives metres.
  EXPECT_LT(median(truth), 0.10);
  // Each source of error adds: the random walk, then the start's noise.
  EXPECT_LT(median(truth), median(exact));
  EXPECT_LT(median(exact), median(static_start));
  // The claim in docs and the issue note: the 0.10 m target is below the static-start oracle.
  EXPECT_GT(median(static_start), 0.10);
}

}  // namespace
}  // namespace superodom::sim
