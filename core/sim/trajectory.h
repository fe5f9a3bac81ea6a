// Smooth ground-truth trajectories for the simulator: T_W_B(t) with analytic velocity,
// acceleration and body angular rate, so the IMU can be generated exactly from the derivatives.
//
// Model: six scalar channels q = (x, y, z, yaw, pitch, roll) [m, rad], each a uniform cubic
// B-spline (C2: position, velocity and acceleration are continuous) plus gait / hover
// modulations (sinusoids faded in by a C2 quintic smoothstep), plus a lateral sway s(t) along the
// heading's left vector n(yaw) = (-sin yaw, cos yaw, 0):
//   p_W(t) = q_xyz(t) + s(t) n(yaw(t)),   R_W_B(t) = Rz(yaw) Ry(pitch) Rx(roll)  (ZYX Euler).
// A B-spline stays inside the convex hull of its control points, so a route drawn through free
// space (corridor centre line, stair flights) never cuts into walls.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace superodom::sim {

using Vector6d = Eigen::Matrix<double, 6, 1>;

// Ground truth of the body (= IMU) frame B at time t [s since the start of the run].
struct TrajectoryState {
  double t = 0.0;
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();  // position of B in W [m]
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();  // velocity [m/s]
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();  // acceleration (no gravity) [m/s^2]
  Eigen::Matrix3d R_W_B = Eigen::Matrix3d::Identity();
  Eigen::Vector3d omega_B = Eigen::Vector3d::Zero();  // angular rate of B in B [rad/s]
  Eigen::Quaterniond q_W_B() const { return Eigen::Quaterniond(R_W_B); }
};

// Value and first two time derivatives of a scalar.
struct Jet2 {
  double f = 0.0, df = 0.0, ddf = 0.0;
};

// Uniform cubic B-spline over knots spaced dt, valid on [0, (N-3) dt] for N control points.
class UniformCubicBSpline {
 public:
  UniformCubicBSpline() = default;
  UniformCubicBSpline(double knot_dt, std::vector<Vector6d> control_points);
  double duration() const;
  double knotDt() const { return dt_; }
  const std::vector<Vector6d>& controlPoints() const { return c_; }
  // Channel values and derivatives at t (clamped to [0, duration]).
  void evaluate(double t, Vector6d& f, Vector6d& df, Vector6d& ddf) const;

 private:
  double dt_ = 1.0;
  std::vector<Vector6d> c_;
};

// channel: 0..5 = x, y, z, yaw, pitch, roll; 6 = lateral sway s(t) [m].
struct Modulation {
  int channel = 2;
  double amplitude = 0.0;  // [m] or [rad]
  double frequency_hz = 1.0;
  double phase = 0.0;  // [rad]
};

// Quintic smoothstep from t0 to t0 + ramp: C2 so the IMU sees no acceleration step.
Jet2 smoothEnvelope(double t, double t0, double ramp);

class Trajectory {
 public:
  Trajectory() = default;
  Trajectory(UniformCubicBSpline spline, std::vector<Modulation> modulations,
             double modulation_start_s, double modulation_ramp_s);
  double duration() const { return spline_.duration(); }
  TrajectoryState evaluate(double t) const;
  const UniformCubicBSpline& spline() const { return spline_; }
  // Length of the path of p_W over [0, duration] [m] (sampled at 100 Hz).
  double pathLength() const;

 private:
  UniformCubicBSpline spline_;
  std::vector<Modulation> mods_;
  double mod_start_ = 0.0, mod_ramp_ = 1.0;
};

// Draws control points on a uniform knot grid by moving a point along legs at a given speed.
// The first pose is repeated so the trajectory starts exactly at rest (static IMU initialisation).
class RouteBuilder {
 public:
  RouteBuilder(double knot_dt, const Eigen::Vector3d& start, double start_yaw,
               double static_start_s);
  // Straight leg to `p` at `speed` [m/s]. Heading follows the leg direction (turning at the
  // leg's start) unless `fixed_yaw` is given, then the body keeps that heading (strafing).
  RouteBuilder& moveTo(const Eigen::Vector3d& p, double speed, const double* fixed_yaw = nullptr);
  RouteBuilder& moveToFacing(const Eigen::Vector3d& p, double speed, double yaw) {
    return moveTo(p, speed, &yaw);
  }
  // Turn in place to the heading `yaw` (nearest branch) at `rate` [rad/s].
  RouteBuilder& turnTo(double yaw, double rate);
  RouteBuilder& turnBy(double dyaw, double rate);
  RouteBuilder& hold(double seconds);
  double elapsed() const;  // trajectory time covered so far [s]
  Eigen::Vector3d position() const { return pos_; }
  double yaw() const { return yaw_; }
  // Control points as built (x, y, z, yaw, 0, 0), with 3 copies of the end pose appended.
  std::vector<Vector6d> finish() const;
  double knotDt() const { return dt_; }

 private:
  void push();
  double dt_;
  Eigen::Vector3d pos_;
  double yaw_;
  std::vector<Vector6d> c_;
};

// A hand-carried walk: gait bob ~2 Hz, lateral sway, hand wobble in roll/pitch/yaw.
Trajectory makeWalkTrajectory(const RouteBuilder& route, double static_start_s);
// A multirotor flight: roll/pitch follow the thrust direction needed for the route's
// acceleration (a small-angle-free atan2 form), plus hover jitter.
Trajectory makeUavTrajectory(const RouteBuilder& route, double static_start_s, double gravity);

// Stationary trajectory at one pose (tests: IMU at rest).
Trajectory makeStaticTrajectory(const Eigen::Vector3d& p_W, double yaw, double pitch, double roll,
                                double duration_s);

// Unwraps `angle` to the branch nearest `reference` [rad].
double unwrapNear(double angle, double reference);

}  // namespace superodom::sim
