#include "core/sim/trajectory.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace superodom::sim {
namespace {
constexpr double kPi = 3.14159265358979323846;
}

double unwrapNear(double angle, double reference) {
  return angle + 2.0 * kPi * std::round((reference - angle) / (2.0 * kPi));
}

UniformCubicBSpline::UniformCubicBSpline(double knot_dt, std::vector<Vector6d> control_points)
    : dt_(knot_dt), c_(std::move(control_points)) {
  if (!(dt_ > 0.0)) throw std::invalid_argument("UniformCubicBSpline: knot_dt must be > 0");
  if (c_.size() < 4) {
    throw std::invalid_argument("UniformCubicBSpline: needs at least 4 control points, got " +
                                std::to_string(c_.size()));
  }
}

double UniformCubicBSpline::duration() const {
  return c_.size() < 4 ? 0.0 : dt_ * static_cast<double>(c_.size() - 3);
}

void UniformCubicBSpline::evaluate(double t, Vector6d& f, Vector6d& df, Vector6d& ddf) const {
  const double tc = std::clamp(t, 0.0, duration());
  const int n_seg = static_cast<int>(c_.size()) - 3;
  int i = static_cast<int>(std::floor(tc / dt_));
  i = std::clamp(i, 0, n_seg - 1);
  const double u = tc / dt_ - i;
  // Uniform cubic B-spline basis and its u-derivatives (de Boor; matrix form).
  const double u2 = u * u, u3 = u2 * u, omu = 1.0 - u;
  const double b[4] = {omu * omu * omu / 6.0, (3 * u3 - 6 * u2 + 4) / 6.0,
                       (-3 * u3 + 3 * u2 + 3 * u + 1) / 6.0, u3 / 6.0};
  const double db[4] = {-omu * omu / 2.0, (3 * u2 - 4 * u) / 2.0, (-3 * u2 + 2 * u + 1) / 2.0,
                        u2 / 2.0};
  const double ddb[4] = {omu, 3 * u - 2, -3 * u + 1, u};
  f.setZero();
  df.setZero();
  ddf.setZero();
  for (int k = 0; k < 4; ++k) {
    f += b[k] * c_[i + k];
    df += db[k] * c_[i + k];
    ddf += ddb[k] * c_[i + k];
  }
  df /= dt_;
  ddf /= dt_ * dt_;
  if (t < 0.0 || t > duration()) {  // held at the end point: at rest outside the interval
    df.setZero();
    ddf.setZero();
  }
}

Jet2 smoothEnvelope(double t, double t0, double ramp) {
  Jet2 e;
  if (t <= t0) return e;
  if (t >= t0 + ramp) {
    e.f = 1.0;
    return e;
  }
  const double x = (t - t0) / ramp;
  // s(x) = 10x^3 - 15x^4 + 6x^5: s'(0)=s'(1)=s''(0)=s''(1)=0.
  e.f = x * x * x * (10 - 15 * x + 6 * x * x);
  e.df = 30 * x * x * (1 - x) * (1 - x) / ramp;
  e.ddf = 60 * x * (1 - x) * (1 - 2 * x) / (ramp * ramp);
  return e;
}

Trajectory::Trajectory(UniformCubicBSpline spline, std::vector<Modulation> modulations,
                       double modulation_start_s, double modulation_ramp_s)
    : spline_(std::move(spline)),
      mods_(std::move(modulations)),
      mod_start_(modulation_start_s),
      mod_ramp_(modulation_ramp_s) {
  for (const auto& m : mods_) {
    if (m.channel < 0 || m.channel > 6) {
      throw std::invalid_argument("Trajectory: modulation channel must be 0..6, got " +
                                  std::to_string(m.channel));
    }
  }
}

TrajectoryState Trajectory::evaluate(double t) const {
  Vector6d q, dq, ddq;
  spline_.evaluate(t, q, dq, ddq);
  Jet2 sway;
  // Modulations end with the trajectory too (the walker stops), faded out over the same ramp.
  const Jet2 on = smoothEnvelope(t, mod_start_, mod_ramp_);
  const Jet2 off = smoothEnvelope(t, duration() - mod_ramp_, mod_ramp_);
  const Jet2 env{on.f * (1 - off.f), on.df * (1 - off.f) - on.f * off.df,
                 on.ddf * (1 - off.f) - 2 * on.df * off.df - on.f * off.ddf};
  if (env.f != 0.0 || env.df != 0.0) {
    for (const auto& m : mods_) {
      const double w = 2.0 * kPi * m.frequency_hz;
      const double s = m.amplitude * std::sin(w * t + m.phase);
      const double ds = m.amplitude * w * std::cos(w * t + m.phase);
      const double dds = -w * w * s;
      // Product rule: (e s)' = e' s + e s',  (e s)'' = e'' s + 2 e' s' + e s''.
      const double f = env.f * s;
      const double df = env.df * s + env.f * ds;
      const double ddf = env.ddf * s + 2 * env.df * ds + env.f * dds;
      if (m.channel == 6) {
        sway.f += f;
        sway.df += df;
        sway.ddf += ddf;
      } else {
        q[m.channel] += f;
        dq[m.channel] += df;
        ddq[m.channel] += ddf;
      }
    }
  }
  TrajectoryState st;
  st.t = t;
  const double yaw = q[3], pitch = q[4], roll = q[5];
  const double dyaw = dq[3], dpitch = dq[4], droll = dq[5];
  // Lateral sway along n(yaw) = (-sin, cos, 0); n_yaw = dn/dyaw = (-cos, -sin, 0), n_yaw' = -n.
  const Eigen::Vector3d n(-std::sin(yaw), std::cos(yaw), 0.0);
  const Eigen::Vector3d n_y(-std::cos(yaw), -std::sin(yaw), 0.0);
  st.p_W = q.head<3>() + sway.f * n;
  st.v_W = dq.head<3>() + sway.df * n + sway.f * dyaw * n_y;
  st.a_W = ddq.head<3>() + sway.ddf * n + 2 * sway.df * dyaw * n_y +
           sway.f * (ddq[3] * n_y - dyaw * dyaw * n);
  st.R_W_B = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
              Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
              Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                 .toRotationMatrix();
  // ZYX Euler rates to body rate: omega_B = Rx^T Ry^T (0,0,yaw') + Rx^T (0,pitch',0) + (roll',0,0).
  const double sr = std::sin(roll), cr = std::cos(roll), sp = std::sin(pitch), cp = std::cos(pitch);
  st.omega_B = Eigen::Vector3d(droll - dyaw * sp, dpitch * cr + dyaw * cp * sr,
                               -dpitch * sr + dyaw * cp * cr);
  return st;
}

double Trajectory::pathLength() const {
  double len = 0.0;
  Eigen::Vector3d prev = evaluate(0.0).p_W;
  const int n = static_cast<int>(std::ceil(duration() * 100.0));
  for (int k = 1; k <= n; ++k) {
    const Eigen::Vector3d p = evaluate(duration() * k / n).p_W;
    len += (p - prev).norm();
    prev = p;
  }
  return len;
}

RouteBuilder::RouteBuilder(double knot_dt, const Eigen::Vector3d& start, double start_yaw,
                           double static_start_s)
    : dt_(knot_dt), pos_(start), yaw_(start_yaw) {
  if (!(knot_dt > 0.0)) throw std::invalid_argument("RouteBuilder: knot_dt must be > 0");
  // k identical control points give (k - 3) knot intervals exactly at rest.
  const int k = 3 + static_cast<int>(std::ceil(std::max(0.0, static_start_s) / dt_));
  for (int i = 0; i < k; ++i) push();
}

void RouteBuilder::push() {
  Vector6d c;
  c << pos_, yaw_, 0.0, 0.0;
  c_.push_back(c);
}

double RouteBuilder::elapsed() const { return dt_ * static_cast<double>(c_.size() - 3); }

RouteBuilder& RouteBuilder::moveTo(const Eigen::Vector3d& p, double speed,
                                   const double* fixed_yaw) {
  if (!(speed > 0.0)) throw std::invalid_argument("RouteBuilder::moveTo: speed must be > 0");
  const Eigen::Vector3d d = p - pos_;
  const double dist = d.norm();
  if (dist < 1e-9) return *this;
  if (fixed_yaw) {
    yaw_ = unwrapNear(*fixed_yaw, yaw_);
  } else if (d.head<2>().norm() > 1e-6) {
    yaw_ = unwrapNear(std::atan2(d.y(), d.x()), yaw_);
  }
  const Eigen::Vector3d start = pos_;
  const int steps = std::max(1, static_cast<int>(std::ceil(dist / (speed * dt_))));
  for (int s = 1; s <= steps; ++s) {
    pos_ = start + d * (static_cast<double>(s) / steps);
    push();
  }
  return *this;
}

RouteBuilder& RouteBuilder::turnTo(double yaw, double rate) {
  return turnBy(unwrapNear(yaw, yaw_) - yaw_, rate);
}

RouteBuilder& RouteBuilder::turnBy(double dyaw, double rate) {
  if (!(rate > 0.0)) throw std::invalid_argument("RouteBuilder::turnBy: rate must be > 0");
  const double y0 = yaw_;
  const int steps = std::max(1, static_cast<int>(std::ceil(std::abs(dyaw) / (rate * dt_))));
  for (int s = 1; s <= steps; ++s) {
    yaw_ = y0 + dyaw * (static_cast<double>(s) / steps);
    push();
  }
  return *this;
}

RouteBuilder& RouteBuilder::hold(double seconds) {
  const int steps = static_cast<int>(std::ceil(seconds / dt_));
  for (int s = 0; s < steps; ++s) push();
  return *this;
}

std::vector<Vector6d> RouteBuilder::finish() const {
  std::vector<Vector6d> c = c_;
  for (int i = 0; i < 3; ++i) c.push_back(c_.back());
  return c;
}

Trajectory makeWalkTrajectory(const RouteBuilder& route, double static_start_s) {
  // Hand-carried gait: the device bobs at the step frequency (~2 Hz) and sways left/right and
  // rolls at half of it (one period per stride); the hand adds small faster wobble.
  std::vector<Modulation> mods = {
      {2, 0.025, 2.0, 0.0},  // vertical bob [m]
      {6, 0.02, 1.0, 0.3},   // lateral sway [m]
      {5, 0.035, 1.0, 1.1},  // roll [rad]
      {4, 0.02, 2.0, 0.7},   // pitch [rad]
      {3, 0.03, 1.0, 2.0},   // yaw wobble [rad]
      {5, 0.006, 4.7, 0.2},  // hand jitter
      {4, 0.006, 6.1, 1.9}, {2, 0.003, 4.3, 0.5},
  };
  return Trajectory(UniformCubicBSpline(route.knotDt(), route.finish()), std::move(mods),
                    static_start_s, 1.0);
}

Trajectory makeUavTrajectory(const RouteBuilder& route, double static_start_s, double gravity) {
  std::vector<Vector6d> c = route.finish();
  const double dt = route.knotDt();
  // The spline's acceleration at a control point's knot is the control polygon's second
  // difference / dt^2; tilt the thrust axis (body z) along a_W + g e_z there.
  std::vector<Vector6d> tilted = c;
  for (size_t j = 1; j + 1 < c.size(); ++j) {
    const Eigen::Vector3d a =
        (c[j - 1].head<3>() - 2.0 * c[j].head<3>() + c[j + 1].head<3>()) / (dt * dt);
    const double yaw = c[j][3];
    const double a_f = a.x() * std::cos(yaw) + a.y() * std::sin(yaw);
    const double a_l = -a.x() * std::sin(yaw) + a.y() * std::cos(yaw);
    const double up = gravity + a.z();
    tilted[j][4] = std::atan2(a_f, up);
    tilted[j][5] = std::atan2(-a_l, std::hypot(a_f, up));
  }
  std::vector<Modulation> mods = {
      {2, 0.01, 1.3, 0.0},   // altitude hold ripple [m]
      {6, 0.01, 0.9, 0.4},   // lateral drift [m]
      {5, 0.008, 3.1, 0.9},  // attitude-loop jitter [rad]
      {4, 0.008, 2.7, 2.2}, {3, 0.01, 0.7, 1.3},
  };
  return Trajectory(UniformCubicBSpline(dt, std::move(tilted)), std::move(mods), static_start_s,
                    1.5);
}

Trajectory makeStaticTrajectory(const Eigen::Vector3d& p_W, double yaw, double pitch, double roll,
                                double duration_s) {
  Vector6d c;
  c << p_W, yaw, pitch, roll;
  const double dt = 0.5;
  const int n = 3 + std::max(1, static_cast<int>(std::ceil(duration_s / dt)));
  return Trajectory(UniformCubicBSpline(dt, std::vector<Vector6d>(n, c)), {}, 0.0, 1.0);
}

}  // namespace superodom::sim
