// Trajectory derivatives against central finite differences, continuity across knots, and the
// scenario routes' coverage (>= 60 s, >= 50 m, fast turns of the walk).
#include <gtest/gtest.h>

#include <cmath>

#include "core/sim/scenario.h"
#include "core/sim/trajectory.h"

using namespace superodom::sim;

namespace {

Eigen::Vector3d logSO3(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

// Central differences: v ~ (p(t+h) - p(t-h)) / 2h, a from v, omega_B ~ Log(R(t-h)^T R(t+h)) / 2h.
void checkDerivatives(const Trajectory& traj, double t) {
  const double h = 1e-5;
  const TrajectoryState s = traj.evaluate(t), sp = traj.evaluate(t + h), sm = traj.evaluate(t - h);
  const Eigen::Vector3d v_fd = (sp.p_W - sm.p_W) / (2 * h);
  const Eigen::Vector3d a_fd = (sp.v_W - sm.v_W) / (2 * h);
  const Eigen::Vector3d w_fd = logSO3(sm.R_W_B.transpose() * sp.R_W_B) / (2 * h);
  EXPECT_LT((v_fd - s.v_W).norm(), 1e-6) << "t=" << t;
  EXPECT_LT((a_fd - s.a_W).norm(), 1e-5) << "t=" << t;
  EXPECT_LT((w_fd - s.omega_B).norm(), 1e-6) << "t=" << t;
}

}  // namespace

TEST(Trajectory, WalkDerivativesMatchFiniteDifferences) {
  const Scenario s = makeScenario("dark_room");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 30.0);
  for (double t = 0.37; t < 29.0; t += 0.731) checkDerivatives(traj, t);
}

TEST(Trajectory, UavDerivativesMatchFiniteDifferences) {
  const Scenario s = makeScenario("dust");
  const Trajectory traj = makeScenarioTrajectory(s, "uav", 30.0);
  for (double t = 0.41; t < 29.0; t += 0.613) checkDerivatives(traj, t);
}

TEST(Trajectory, AccelerationIsContinuousAcrossKnots) {
  const Scenario s = makeScenario("corridor");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 20.0);
  const double dt = traj.spline().knotDt();
  for (int k = 1; k < 38; ++k) {
    const double t = k * dt;
    const TrajectoryState a = traj.evaluate(t - 1e-9), b = traj.evaluate(t + 1e-9);
    EXPECT_LT((a.a_W - b.a_W).norm(), 1e-6) << "knot " << k;
    EXPECT_LT((a.omega_B - b.omega_B).norm(), 1e-6) << "knot " << k;
  }
}

TEST(Trajectory, StartsAndEndsAtRest) {
  const Scenario s = makeScenario("courtyard");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 20.0);
  for (double t : {0.0, 0.5, 1.0, 1.9}) {
    const TrajectoryState st = traj.evaluate(t);
    EXPECT_LT(st.v_W.norm(), 1e-12);
    EXPECT_LT(st.a_W.norm(), 1e-12);
    EXPECT_LT(st.omega_B.norm(), 1e-12);
    EXPECT_LT((st.p_W - s.start_p_W).norm(), 1e-12);
  }
  const TrajectoryState end = traj.evaluate(traj.duration());
  EXPECT_LT(end.v_W.norm(), 1e-9);
}

TEST(Trajectory, ScenarioDefaultsCoverSixtySecondsAndFiftyMetres) {
  for (const auto& name : scenarioNames()) {
    const Scenario s = makeScenario(name);
    EXPECT_GE(s.default_duration_s, 60.0) << name;
    const Trajectory traj = makeScenarioTrajectory(s, s.default_motion, s.default_duration_s);
    EXPECT_GE(traj.duration(), s.default_duration_s) << name;
    double len = 0.0;
    Eigen::Vector3d prev = traj.evaluate(0).p_W;
    for (double t = 0.01; t <= s.default_duration_s; t += 0.01) {
      const Eigen::Vector3d p = traj.evaluate(t).p_W;
      len += (p - prev).norm();
      prev = p;
    }
    EXPECT_GE(len, 50.0) << name;
  }
}

TEST(Trajectory, WalkHasGaitAndFastTurns) {
  const Scenario s = makeScenario("corridor");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 150.0);
  double max_yaw_rate = 0.0, speed_sum = 0.0, max_y = 0.0;
  int n = 0;
  for (double t = 5.0; t < 140.0; t += 0.005) {
    const TrajectoryState st = traj.evaluate(t);
    max_yaw_rate = std::max(max_yaw_rate, std::abs((st.R_W_B * st.omega_B).z()));
    speed_sum += st.v_W.head<2>().norm();
    max_y = std::max(max_y, std::abs(st.p_W.y()));
    ++n;
  }
  const double deg = 180.0 / M_PI;
  EXPECT_GT(max_yaw_rate * deg, 150.0);  // turn-arounds at the corridor ends
  EXPECT_LT(max_yaw_rate * deg, 230.0);
  EXPECT_NEAR(speed_sum / n, 1.1, 0.2);
  EXPECT_LT(max_y, 1.2 - 0.5);  // stays well inside the 2.4 m corridor
}

TEST(Trajectory, RejectsBadInput) {
  EXPECT_THROW(UniformCubicBSpline(0.5, std::vector<Vector6d>(2)), std::invalid_argument);
  EXPECT_THROW(UniformCubicBSpline(0.0, std::vector<Vector6d>(5)), std::invalid_argument);
  const Scenario s = makeScenario("corridor");
  EXPECT_THROW(makeScenarioTrajectory(s, "swim", 10.0), std::invalid_argument);
  EXPECT_THROW(makeScenario("moon"), std::invalid_argument);
}
