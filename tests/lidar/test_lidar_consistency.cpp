// Consistency of the LiDAR odometry's factors against ground truth on the simulator's VLP-16
// sweeps (core/sim, fixed seed): the emitted 6x6 covariance must match the actual error of the
// relative pose, i.e. the normalised estimation error squared (NEES)
//   e = [t_est - t_true; Log(R_true^T R_est)]  (the ABI's [dp_B0, dtheta] tangent)
//   NEES = e^T Sigma^-1 e
// averages to about the number of observed degrees of freedom (6 in a well-constrained scene).
// The prediction that deskews the sweeps and serves as the ICP prior is the ground truth with a
// drifting error (velocity and attitude-rate offsets, like an uncorrected IMU), with a
// consistent absolute covariance growing in time, as the host's IMU odometry reports it.
#include "lidar_odometry.h"
#include "lidar_params.h"

#include "core/sim/simulator.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <cmath>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

namespace superodom {
namespace lidar {
namespace {

Pose toPose(const Eigen::Vector3d& p, const Eigen::Matrix3d& R) {
  Pose T;
  T.t = p;
  T.R = R;
  return T;
}

struct FactorError {
  double t;    // factor end [s since the run start]
  Vec6 error;  // [dp_B0, dtheta] of the estimate against the truth
  Mat6 covariance;
  double nees;
  bool degenerate;
  std::string directions;  // degenerate directions (body frame words)
  Vec3 corridor_axis_B0;   // the world x axis in B0 (the corridor's axis)
};

struct ConsistencyRun {
  std::vector<FactorError> factors;
  int scans = 0;
  int failures = 0;
  // Over the factors ending after t_min [s] (the simulator's walks start after a 2 s rest).
  double meanNees(double t_min = 0.0) const {
    double s = 0;
    int n = 0;
    for (const auto& f : factors)
      if (f.t > t_min) s += f.nees, ++n;
    return n ? s / n : 0.0;
  }
  // Fraction of factors a chi^2(6) gate at `bound` rejects.
  double fractionAbove(double bound) const {
    int n = 0;
    for (const auto& f : factors) n += f.nees > bound;
    return factors.empty() ? 0.0 : static_cast<double>(n) / static_cast<double>(factors.size());
  }
};

// Runs the scenario's LiDAR sweeps through LidarOdometry with a drifting prediction.
ConsistencyRun runScenario(const std::string& scenario, double duration_s, uint64_t seed,
                           const std::string& params_json = "{}") {
  sim::SimulateOptions o;
  o.scenario = scenario;
  o.seed = seed;
  o.duration_s = duration_s;
  o.enable_camera = o.enable_wheel = o.enable_gnss = false;
  const sim::SimulatedRun run = sim::simulateInMemory(o);
  const auto& traj = *run.info.trajectory;
  const sod_time_ns t0 = run.info.t0_ns;
  const auto& e = run.info.rig.lidar.T_B_L;
  const Pose T_B_L = toPose(e.translation, e.rotation.toRotationMatrix());

  // The prediction's error: a constant velocity error [m/s] and attitude-rate error [rad/s]
  // from the first sweep on, so relative motions between sweeps are off by ~1 cm and 0.03 deg.
  const Vec3 v_err(0.08, -0.05, 0.03), w_err(0.004, -0.003, 0.005);
  const PosePredictor predict = [&](sod_time_ns t, PredictedPose* out) {
    const double ts = static_cast<double>(t - t0) * 1e-9;
    if (ts < 0 || ts > run.info.duration_s) return false;
    const sim::TrajectoryState s = traj.evaluate(ts);
    out->T_W_B = toPose(s.p_W + v_err * ts, s.R_W_B * expSO3(w_err * ts));
    out->covariance.setZero();
    out->covariance.diagonal().head<3>().setConstant(1e-4 + 0.01 * ts);
    out->covariance.diagonal().tail<3>().setConstant(1e-6 + 1e-4 * ts);
    out->covariance_valid = true;
    return true;
  };

  ConsistencyRun result;
  LidarOdometry odom(parseLidarParams(params_json), T_B_L);
  const bool verbose = std::getenv("LIDAR_TEST_VERBOSE") != nullptr;
  if (verbose && !run.ground_truth.empty())
    std::cout << scenario << ": true b_a " << run.ground_truth.front().b_a.transpose() << " b_g "
              << run.ground_truth.front().b_g.transpose() << "\n";
  for (const auto& m : run.measurements) {
    if (m.kind != SOD_MEAS_POINT_CLOUD) continue;
    ScanInput scan;
    scan.t = m.t;
    const size_t n = m.cloud.size();
    scan.points.resize(n);
    for (size_t i = 0; i < n; ++i)
      scan.points[i] = Vec3(m.cloud.xyz[3 * i], m.cloud.xyz[3 * i + 1], m.cloud.xyz[3 * i + 2]);
    scan.time_offset = m.cloud.time_offset;
    const ScanOutput out = odom.process(scan, predict);
    ++result.scans;
    if (out.first_scan) continue;
    if (!out.has_factor) {
      ++result.failures;
      continue;
    }
    const auto s0 = traj.evaluate(static_cast<double>(out.t0 - t0) * 1e-9);
    const auto s1 = traj.evaluate(static_cast<double>(out.t1 - t0) * 1e-9);
    const Pose truth = toPose(s0.p_W, s0.R_W_B).inverse() * toPose(s1.p_W, s1.R_W_B);
    FactorError f;
    f.t = static_cast<double>(out.t1 - t0) * 1e-9;
    f.error.head<3>() = out.T_B0_B1.t - truth.t;
    f.error.tail<3>() = logSO3(truth.R.transpose() * out.T_B0_B1.R);
    f.covariance = out.covariance;
    f.nees = f.error.dot(out.covariance.ldlt().solve(f.error));
    f.degenerate = out.degeneracy.isDegenerate();
    f.directions = out.degeneracy.summary();
    f.corridor_axis_B0 = s0.R_W_B.transpose() * Vec3::UnitX();
    result.factors.push_back(f);
    if (verbose)
      std::cout << scenario << " t=" << f.t << " nees=" << f.nees
                << " err_cm=" << (100 * f.error.head<3>()).transpose()
                << " err_mdeg=" << (1e3 * 180 / M_PI * f.error.tail<3>()).transpose()
                << " sd_cm=" << (100 * f.covariance.diagonal().head<3>().cwiseSqrt()).transpose()
                << " sd_mdeg="
                << (1e3 * 180 / M_PI * f.covariance.diagonal().tail<3>().cwiseSqrt()).transpose()
                << " deg=" << out.degeneracy.summary() << " corr=" << out.icp.num_correspondences[0]
                << "/" << out.icp.num_correspondences[1] << "/" << out.icp.num_correspondences[2]
                << " it=" << out.icp.iterations << " conv=" << out.icp.converged
                << " rmse=" << out.icp.rmse << " sig=" << std::sqrt(out.icp.residual_variance)
                << " pts=" << out.points_downsampled
                << " abs_cm=" << (100 * (out.T_M_B.t - s1.p_W)).transpose() << " abs_mdeg="
                << (1e3 * 180 / M_PI * logSO3(s1.R_W_B.transpose() * out.T_M_B.R)).transpose()
                << "\n";
  }
  return result;
}

// chi^2(6) quantile at 8 sigmas' two-sided probability (the core's gate_sigmas = 8 in
// configs/sim_lio.json): P(|N(0,1)| > 8) = 1.24e-15 = P(chi2_6 > 82.2).
constexpr double kGate8Sigma6Dof = 82.2;

// Courtyard (benign): after the 2 s rest the walk's factors have a mean NEES near the 6 degrees
// of freedom and none would fail the core's 8-sigma gate. (During the rest, the single-position
// map has ground rings only, so z and roll are reported degenerate: honest, and small NEES.)
TEST(LidarConsistency, CourtyardFactorsHaveHonestCovariance) {
  const char* pj = std::getenv("LIDAR_TEST_PARAMS");  // for experiments; the test uses defaults
  const ConsistencyRun r = runScenario("courtyard", 6.0, 1, pj ? pj : "{}");
  ASSERT_GE(r.factors.size(), 55u);
  EXPECT_EQ(r.failures, 0);
  const double nees = r.meanNees(2.5);
  std::cout << "courtyard: " << r.factors.size() << " factors, mean NEES " << r.meanNees()
            << " (walking: " << nees << "), above the 8-sigma gate "
            << 100 * r.fractionAbove(kGate8Sigma6Dof) << " %, above chi2(6) 99% (16.8) "
            << 100 * r.fractionAbove(16.8) << " %\n";
  EXPECT_GT(nees, 2.0);   // not grossly pessimistic (which would waste the LiDAR's information)
  EXPECT_LT(nees, 12.0);  // not overconfident (which makes the core's gate reject factors)
  EXPECT_LT(r.fractionAbove(kGate8Sigma6Dof), 0.02);
}

// Corridor: translation along the corridor's axis is reported degenerate in every factor, its
// variance is the inflated one and lies along the axis; the other directions stay consistent.
TEST(LidarConsistency, CorridorAxisIsDegenerateAndCovarianceHonest) {
  const char* pj = std::getenv("LIDAR_TEST_PARAMS");
  const ConsistencyRun r = runScenario("corridor", 5.0, 1, pj ? pj : "{}");
  ASSERT_GE(r.factors.size(), 45u);
  EXPECT_EQ(r.failures, 0);
  int along_x = 0;
  for (const auto& f : r.factors) {
    // The axis lies in the span of the inflated translation directions (variance > 10 m^2;
    // during the rest z is inflated too, so the span can be two-dimensional).
    const Eigen::SelfAdjointEigenSolver<Mat3> es(f.covariance.topLeftCorner<3, 3>());
    Vec3 in_span = Vec3::Zero();
    for (int i = 0; i < 3; ++i)
      if (es.eigenvalues()(i) > 10.0)
        in_span += es.eigenvectors().col(i).dot(f.corridor_axis_B0) * es.eigenvectors().col(i);
    along_x +=
        f.directions.find("translation along x") != std::string::npos && in_span.norm() > 0.95;
  }
  std::cout << "corridor: " << r.factors.size() << " factors, " << along_x
            << " degenerate along the corridor axis, mean NEES " << r.meanNees() << "\n";
  EXPECT_EQ(along_x, static_cast<int>(r.factors.size()));
  EXPECT_LT(r.meanNees(), 12.0);
  EXPECT_EQ(r.fractionAbove(kGate8Sigma6Dof), 0.0);
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
