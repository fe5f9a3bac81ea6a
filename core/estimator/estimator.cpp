#include "core/estimator/estimator.h"

#include "core/graph/sliding_window.h"
#include "core/imu/so3.h"
#include "core/imu/static_initializer.h"

#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/normal.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

namespace superodom {
namespace {

constexpr double kNsToS = 1e-9;

double toSeconds(sod_time_ns t) { return static_cast<double>(t) * kNsToS; }

std::string fmtTime(sod_time_ns t) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << toSeconds(t);
  return os.str();
}

Eigen::Quaterniond quat(const double* xyzw) {
  return Eigen::Quaterniond(xyzw[3], xyzw[0], xyzw[1], xyzw[2]).normalized();
}

int dimensionOf(uint32_t kind) {
  return kind == SOD_FACTOR_RELATIVE_POSE || kind == SOD_FACTOR_ABSOLUTE_POSE ? 6 : 3;
}

RobustLoss lossOf(const Weighting& w) { return w.robust_loss; }

const char* healthName(sod_health_state s) {
  switch (s) {
    case SOD_HEALTH_OK:
      return "ok";
    case SOD_HEALTH_DEGRADED:
      return "degraded";
    default:
      return "failed";
  }
}

}  // namespace

double chiSquareGateBound(int dof, double sigmas) {
  // Through the tail probability q = P(|N(0,1)| > sigmas), not 1 - q: 1 - q rounds to 1 in
  // double beyond ~8 sigmas, and a cap there made every gate_sigmas above 8 act as 8.
  boost::math::normal_distribution<double> n;
  const double q = 2.0 * boost::math::cdf(boost::math::complement(n, sigmas));
  if (!(q > std::numeric_limits<double>::min())) return std::numeric_limits<double>::infinity();
  boost::math::chi_squared_distribution<double> c(dof);
  return boost::math::quantile(boost::math::complement(c, q));
}

uint64_t FactorCounts::rejectedTotal() const {
  uint64_t n = 0;
  for (const auto& [k, v] : rejected) n += v;
  return n;
}

Estimator::Estimator(const Deployment& d)
    : deployment_(d),
      noise_(d.imu.noise),
      gravity_(d.imu.gravity),
      commit_lag_ns_(static_cast<sod_time_ns>(d.estimator.factor_commit_lag_s * 1e9)),
      node_snap_ns_(static_cast<sod_time_ns>(d.estimator.node_snap_s * 1e9)),
      history_span_ns_(static_cast<sod_time_ns>(d.estimator.history_s * 1e9)) {
  WindowOptions wo;
  wo.window_size = static_cast<size_t>(d.estimator.window_size);
  wo.max_iterations = d.estimator.max_iterations;
  wo.max_solve_time_s = d.estimator.max_solve_time_s;
  wo.gravity = d.imu.gravity;
  wo.noise = d.imu.noise;
  wo.estimate_enu_alignment = d.estimator.estimate_enu_alignment;
  wo.enu_freeze_baseline = d.estimator.enu_alignment_baseline_m;
  wo.rebias_threshold_acc = d.estimator.rebias_threshold_acc;
  wo.rebias_threshold_gyro = d.estimator.rebias_threshold_gyro;
  wo.imu_factors = d.estimator.use_imu_for_bias_feedback;
  graph_ = std::make_unique<SlidingWindowGraph>(wo);
  propagator_ = std::make_unique<ImuPropagator>(noise_, gravity_);
}

Estimator::~Estimator() = default;

void Estimator::registerPlugin(const std::string& name, const Weighting& weighting) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  weighting_[name] = weighting;
  counts_[name];
  if (!weighting.shared_information_with.empty())
    reference_factors_[weighting.shared_information_with];
}

void Estimator::addTiming(const std::string& module, double ms) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  timing_[module].add(ms);
}

void Estimator::addEvent(sod_time_ns t, const std::string& module, const std::string& state,
                         const std::string& reason) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  events_.push_back({t, module, state, reason});
}

// ---------------------------------------------------------------------------------------------
// IMU input and IMU odometry.

void Estimator::keyframeLeftLocked(KeyframeRecord k) {
  last_keyframe_ = k;
  new_keyframes_.push_back(std::move(k));
  ++keyframe_count_;
}

std::vector<KeyframeRecord> Estimator::takeKeyframes() {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  std::vector<KeyframeRecord> out;
  out.swap(new_keyframes_);
  return out;
}

std::optional<KeyframeRecord> Estimator::lastKeyframe() const {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  return last_keyframe_;
}

std::map<std::string, FactorCounts> Estimator::factorCountsCopy() const {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  return counts_;
}

std::vector<HealthEvent> Estimator::healthEventsFrom(size_t first) const {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  if (first >= events_.size()) return {};
  return std::vector<HealthEvent>(events_.begin() + static_cast<std::ptrdiff_t>(first),
                                  events_.end());
}

bool Estimator::addImu(sod_time_ns t, const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  if (!acc.allFinite() || !gyro.allFinite()) {
    addEvent(t, "imu", "degraded", "non-finite IMU sample dropped");
    return false;
  }
  if (have_imu_ && t <= last_imu_t_) {
    addEvent(t, "imu", "degraded",
             "IMU time went backwards or repeated (" + fmtTime(t) + " s after " +
                 fmtTime(last_imu_t_) + " s); sample dropped");
    return false;
  }
  if (have_imu_ && t - last_imu_t_ > static_cast<sod_time_ns>(0.5e9)) {
    addEvent(t, "imu", "degraded",
             "IMU gap of " + fmtTime(t - last_imu_t_) + " s; integrating across it");
  }
  if (!have_imu_) first_imu_t_ = t;
  have_imu_ = true;
  last_imu_t_ = t;
  ImuSample s;
  s.t = t;
  s.acc = acc;
  s.gyro = gyro;
  imu_.push_back(s);
  // Keep enough IMU for the window's span plus the history plugins may ask about.
  const sod_time_ns keep_from = std::min(initialized_ ? oldest_node_t_ : t, t - history_span_ns_) -
                                static_cast<sod_time_ns>(0.05e9);
  while (imu_.size() > 2 && imu_[1].t < keep_from) imu_.pop_front();

  if (!initialized_) {
    tryInitialize();
    if (initialized_) init_sample_t_ = t;
    return initialized_;
  }
  const auto t0 = std::chrono::steady_clock::now();
  propagator_->propagate(t, acc, gyro);
  history_.push_back({propagator_->state(), propagator_->covariance()});
  while (history_.size() > 2 && history_[1].state.t < t - history_span_ns_) history_.pop_front();
  ++imu_used_;
  timing_["imu_propagation"].add(
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());

  // Fail-safe bookkeeping: no accepted factor for a while means IMU-only odometry.
  const sod_time_ns silence = t - std::max(last_accepted_t_, newest_node_t_);
  const sod_time_ns limit =
      static_cast<sod_time_ns>(deployment_.estimator.imu_only_warning_s * 1e9);
  if (!imu_only_ && silence > limit) {
    imu_only_ = true;
    addEvent(t, "core", "degraded",
             "no factor accepted for " + fmtTime(silence) +
                 " s: IMU-only propagation, covariance growing");
  }
  return true;
}

void Estimator::tryInitialize() {
  const auto& ec = deployment_.estimator;
  const sod_time_ns span = last_imu_t_ - first_imu_t_;
  if (span < static_cast<sod_time_ns>(ec.static_init_duration_s * 1e9)) return;
  StaticInitOptions so;
  so.min_duration_s = ec.static_init_duration_s;
  so.max_gyro_std = ec.static_init_max_gyro;
  so.max_acc_std = ec.static_init_max_acc_std;
  so.gravity = gravity_;
  StaticInitializer init(so);
  std::vector<ImuSample> samples(imu_.begin(), imu_.end());
  std::string reason;
  const auto r = init.tryInitialize(samples, &reason);
  Matrix15d P = Matrix15d::Zero();
  NavState x0;
  if (r) {
    x0.t = r->t;
    x0.q_WB = r->q_WB;
    x0.b_g = r->b_g;
    // Gauge: position and yaw are unobservable and pinned tightly; roll/pitch from the accel
    // noise over the window; biases: gyro from its sample std, accel from a generic prior.
    // tilt_sigma is 3x the standard error of the mean specific force (batch means, so sway
    // counts), over g, with a floor of 1e-4 rad (1 mg). It is the uncertainty of g*theta + b_a,
    // the only combination a static start observes; an arbitrary larger floor (it was 5 mrad,
    // 0.05 m/s^2) decorrelates tilt from b_a, and along an axis that nothing else observes (the
    // corridor) the window then moves one without the other: sim_lio corridor 20 s, seed 1/2,
    // 0.47/0.93 m with the 5 mrad floor, 0.22/0.37 m without.
    const double n = std::max<double>(1.0, static_cast<double>(samples.size()));
    const double tilt_sigma = std::max(1e-4, 3.0 * r->mean_acc_sigma.norm() / gravity_);
    P.block<3, 3>(0, 0) = Eigen::Matrix3d::Identity() * 1e-6;
    // At rest the accelerometer reads f_B = R^T g_up + b_a, and the start takes R from f_B as
    // if b_a were 0. A bias b_a therefore shows up as a tilt: [u]x dtheta_B = -b_a,perp with
    // u = R^T g_up (|u| = g). The prior says so: dtheta_B = A (b_a - e), A = [u]x / |u|^2,
    // with e the noise of the mean specific force (tilt_sigma * g), and the yaw about u is
    // the gauge. Without the correlation a tilt that is really an accelerometer bias stays a
    // tilt for good and leaks gravity along whatever the odometry cannot observe (the
    // simulated corridor: 0.36 deg, constant for the whole run).
    const Eigen::Vector3d u = x0.q_WB.conjugate() * Eigen::Vector3d(0, 0, gravity_);
    const Eigen::Matrix3d A = so3::hat(u) / u.squaredNorm();
    const double sb2 = ec.initial_acc_bias_sigma * ec.initial_acc_bias_sigma;
    const double se2 = std::pow(tilt_sigma * gravity_, 2);
    const Eigen::Vector3d up = u.normalized();
    P.block<3, 3>(3, 3) = A * (sb2 + se2) * A.transpose() + 1e-6 * up * up.transpose();
    P.block<3, 3>(3, 9) = sb2 * A;
    P.block<3, 3>(9, 3) = sb2 * A.transpose();
    P.block<3, 3>(6, 6) = Eigen::Matrix3d::Identity() * 1e-4;
    P.block<3, 3>(9, 9) = Eigen::Matrix3d::Identity() * sb2;
    const double sg = std::max(1e-3, r->gyro_std.maxCoeff() / std::sqrt(n) * 3.0);
    P.block<3, 3>(12, 12) = Eigen::Matrix3d::Identity() * sg * sg;
    initializeAt(x0, P,
                 "static start: roll/pitch and gyro bias from " +
                     fmtTime(static_cast<sod_time_ns>(r->duration_s * 1e9)) + " s at rest");
    return;
  }
  // Moving start: wait for a longer window, then take gravity's direction from the mean specific
  // force (valid while the motion's accelerations average out) and let the first plugin factors
  // fix velocity through a loose prior.
  if (span < static_cast<sod_time_ns>(ec.moving_init_after_s * 1e9)) return;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), wmean = Eigen::Vector3d::Zero();
  const sod_time_ns from = last_imu_t_ - static_cast<sod_time_ns>(ec.static_init_duration_s * 1e9);
  int count = 0;
  for (const auto& s : imu_) {
    if (s.t < from) continue;
    mean += s.acc;
    wmean += s.gyro;
    ++count;
  }
  mean /= std::max(count, 1);
  x0.t = last_imu_t_;
  x0.q_WB = StaticInitializer::gravityAlignedRotation(mean);
  const double tilt_sigma = 5.0 * M_PI / 180.0;
  P.block<3, 3>(0, 0) = Eigen::Matrix3d::Identity() * 1e-6;
  // Tilt about the world's horizontal axes, yaw (the gauge) about z_W, carried into the body
  // frame of dtheta_B: Sigma_B = R^T Sigma_W R (the body's z need not point up, e.g. an IMU
  // mounted with gravity on its y axis).
  const Eigen::Matrix3d R0 = x0.q_WB.toRotationMatrix();
  P.block<3, 3>(3, 3) =
      R0.transpose() *
      Eigen::Vector3d(tilt_sigma * tilt_sigma, tilt_sigma * tilt_sigma, 1e-6).asDiagonal() * R0;
  P.block<3, 3>(6, 6) =
      Eigen::Matrix3d::Identity() * ec.moving_init_velocity_sigma * ec.moving_init_velocity_sigma;
  P.block<3, 3>(9, 9) =
      Eigen::Matrix3d::Identity() * ec.initial_acc_bias_sigma * ec.initial_acc_bias_sigma;
  P.block<3, 3>(12, 12) = Eigen::Matrix3d::Identity() * 0.01 * 0.01;
  initializeAt(x0, P,
               "moving start (" + reason +
                   "): gravity direction from the mean specific force, velocity from the first "
                   "factors");
}

void Estimator::initializeAt(const NavState& x0, const Matrix15d& prior, const std::string& how) {
  graph_->initialize(x0, prior);
  newest_node_t_ = x0.t;
  oldest_node_t_ = x0.t;
  initialized_ = true;
  last_accepted_t_ = x0.t;
  addEvent(x0.t, "core", "ok", "initialised: " + how);
  propagator_->reset(x0, prior);
  history_.clear();
  history_.push_back({x0, prior});
  // Bring the IMU odometry up to the newest sample.
  for (const auto& s : imu_)
    if (s.t > x0.t) {
      propagator_->propagate(s.t, s.acc, s.gyro);
      history_.push_back({propagator_->state(), propagator_->covariance()});
    }
}

NavState Estimator::imuState() const {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  return propagator_->state();
}

Matrix15d Estimator::imuCovariance() const {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  return propagator_->covariance();
}

std::optional<std::pair<double, Eigen::Vector3d>> Estimator::enuAlignment() const {
  std::lock_guard<std::mutex> lk(solve_mu_);
  return graph_->enuAlignment();
}

void Estimator::setSolveHook(std::function<void()> hook) {
  std::lock_guard<std::mutex> lk(solve_mu_);
  solve_hook_ = std::move(hook);
}

// State and covariance at time t from the IMU-odometry history (interpolated between samples,
// extrapolated a little past the newest one).
bool Estimator::predictLocked(sod_time_ns t, NavState* x, Matrix15d* P) const {
  if (!initialized_ || history_.empty()) return false;
  if (t < history_.front().state.t) return false;
  const sod_time_ns max_ahead =
      static_cast<sod_time_ns>(deployment_.estimator.max_prediction_ahead_s * 1e9);
  if (t >= history_.back().state.t) {
    if (t - history_.back().state.t > max_ahead) return false;
    *x = propagator_->predictAt(t);
    *P = history_.back().covariance;
    return true;
  }
  auto it = std::upper_bound(history_.begin(), history_.end(), t,
                             [](sod_time_ns v, const HistoryEntry& e) { return v < e.state.t; });
  const HistoryEntry& b = *it;
  const HistoryEntry& a = *(it - 1);
  const double span = static_cast<double>(b.state.t - a.state.t);
  const double u = span > 0 ? static_cast<double>(t - a.state.t) / span : 0.0;
  x->t = t;
  x->p_W = a.state.p_W + u * (b.state.p_W - a.state.p_W);
  x->v_W = a.state.v_W + u * (b.state.v_W - a.state.v_W);
  x->q_WB = a.state.q_WB.slerp(u, b.state.q_WB);
  x->b_a = a.state.b_a;
  x->b_g = a.state.b_g;
  *P = u < 0.5 ? a.covariance : b.covariance;
  return true;
}

std::vector<ImuSample> Estimator::samplesCovering(sod_time_ns t0, sod_time_ns t1) const {
  auto lo = std::upper_bound(imu_.begin(), imu_.end(), t0,
                             [](sod_time_ns v, const ImuSample& s) { return v < s.t; });
  if (lo != imu_.begin()) --lo;
  auto hi = std::lower_bound(imu_.begin(), imu_.end(), t1,
                             [](const ImuSample& s, sod_time_ns v) { return s.t < v; });
  if (hi != imu_.end()) ++hi;
  return std::vector<ImuSample>(lo, hi);
}

// ---------------------------------------------------------------------------------------------
// Host services.

void Estimator::log(const std::string& plugin, sod_log_level level, const std::string& message) {
  (void)plugin;
  (void)level;
  (void)message;  // the runner's HostServices wrapper prints; the estimator keeps no log
}

sod_status Estimator::predictState(const std::string&, sod_time_ns t, sod_imu_state* out) {
  return predictStateAsOf(std::numeric_limits<sod_time_ns>::max(), t, out);
}

sod_status Estimator::predictStateAsOf(sod_time_ns as_of, sod_time_ns t, sod_imu_state* out) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  if (!initializedAsOfLocked(as_of)) return SOD_UNAVAILABLE;
  NavState x;
  Matrix15d P;
  if (!predictLocked(t, &x, &P)) return SOD_UNAVAILABLE;
  out->t = t;
  for (int i = 0; i < 3; ++i) {
    out->p_W[i] = x.p_W[i];
    out->v_W[i] = x.v_W[i];
    out->b_a[i] = x.b_a[i];
    out->b_g[i] = x.b_g[i];
  }
  out->q_WB[0] = x.q_WB.x();
  out->q_WB[1] = x.q_WB.y();
  out->q_WB[2] = x.q_WB.z();
  out->q_WB[3] = x.q_WB.w();
  for (int r = 0; r < 15; ++r)
    for (int c = 0; c < 15; ++c) out->covariance[r * 15 + c] = P(r, c);
  return SOD_OK;
}

sod_status Estimator::preintegrate(const std::string&, sod_time_ns t0, sod_time_ns t1,
                                   sod_imu_delta* out) {
  return preintegrateAsOf(std::numeric_limits<sod_time_ns>::max(), t0, t1, out);
}

sod_status Estimator::preintegrateAsOf(sod_time_ns as_of, sod_time_ns t0, sod_time_ns t1,
                                       sod_imu_delta* out) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  if (!(t0 < t1)) return SOD_INVALID_ARGUMENT;
  if (imu_.empty() || t0 < imu_.front().t || t1 > imu_.back().t) return SOD_UNAVAILABLE;
  const NavState x = propagator_->state();
  const bool init = initializedAsOfLocked(as_of);
  const Eigen::Vector3d ba = init ? x.b_a : Eigen::Vector3d::Zero();
  const Eigen::Vector3d bg = init ? x.b_g : Eigen::Vector3d::Zero();
  try {
    const ImuPreintegration pre =
        ImuPreintegration::fromSamples(samplesCovering(t0, t1), t0, t1, ba, bg, noise_);
    out->t0 = t0;
    out->t1 = t1;
    for (int i = 0; i < 3; ++i) {
      out->alpha[i] = pre.alpha()[i];
      out->beta[i] = pre.beta()[i];
      out->bias_a[i] = ba[i];
      out->bias_g[i] = bg[i];
    }
    out->gravity_W[0] = out->gravity_W[1] = 0.0;
    out->gravity_W[2] = -gravity_;
    out->gamma[0] = pre.gamma().x();
    out->gamma[1] = pre.gamma().y();
    out->gamma[2] = pre.gamma().z();
    out->gamma[3] = pre.gamma().w();
    for (int r = 0; r < 9; ++r)
      for (int c = 0; c < 9; ++c) out->covariance[r * 9 + c] = pre.covariance()(r, c);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        out->d_alpha_d_ba[r * 3 + c] = pre.dAlphaDba()(r, c);
        out->d_alpha_d_bg[r * 3 + c] = pre.dAlphaDbg()(r, c);
        out->d_beta_d_ba[r * 3 + c] = pre.dBetaDba()(r, c);
        out->d_beta_d_bg[r * 3 + c] = pre.dBetaDbg()(r, c);
        out->d_gamma_d_bg[r * 3 + c] = pre.dGammaDbg()(r, c);
      }
  } catch (const std::exception&) {
    return SOD_UNAVAILABLE;
  }
  return SOD_OK;
}

sod_status Estimator::submitFactor(const std::string& plugin, const sod_factor& factor) {
  return submitFactorAsOf(std::numeric_limits<sod_time_ns>::max(), plugin, factor);
}

sod_status Estimator::submitFactorAsOf(sod_time_ns as_of, const std::string& plugin,
                                       const sod_factor& factor) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  auto& c = counts_[plugin];
  ++c.submitted;
  if (finished_) {
    rejectLocked(plugin, "after_input_end", factor.t1, "submitted after the end of the run");
    return SOD_UNAVAILABLE;
  }
  if (!initializedAsOfLocked(as_of)) {
    rejectLocked(plugin, "before_init", factor.t1, "");
    return SOD_UNAVAILABLE;
  }
  staged_.push_back({plugin, factor, sequence_++});
  return SOD_OK;
}

void Estimator::factorRejected(const std::string& plugin, const sod_factor& factor,
                               const std::string& reason) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  ++counts_[plugin].submitted;
  rejectLocked(plugin, "invalid", factor.t1, reason);
}

void Estimator::rejectLocked(const std::string& plugin, const std::string& reason, sod_time_ns t,
                             const std::string& detail) {
  auto& c = counts_[plugin];
  const uint64_t n = ++c.rejected[reason];
  // The first rejection of each kind, and then every 100th, goes into the event log. They are
  // the core's decisions, not the plugin's health, so the module is "core" and the plugin is
  // named in the reason.
  if (n == 1 || n % 100 == 0)
    addEvent(t, "core", "degraded",
             "factor from " + plugin + " rejected (" + reason +
                 (n > 1 ? ", " + std::to_string(n) + " so far" : "") + ")" +
                 (detail.empty() ? "" : ": " + detail));
}

void Estimator::reportHealth(const std::string& plugin, sod_health_state state, sod_time_ns t,
                             const std::string& reason) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  auto it = health_state_.find(plugin);
  const int prev = it == health_state_.end() ? SOD_HEALTH_OK : it->second;
  // Record changes of state (and the first report); repeats of the same state are not events.
  if (it != health_state_.end() && prev == state) return;
  health_state_[plugin] = state;
  if (it == health_state_.end() && state == SOD_HEALTH_OK) return;
  events_.push_back({t, plugin, healthName(state), reason});
}

sod_status Estimator::getExtrinsic(const std::string&, const std::string& sensor, sod_pose* T_B_S) {
  std::lock_guard<std::recursive_mutex> lk(mu_);
  const Extrinsic* e = nullptr;
  static const Extrinsic identity;
  std::string name = sensor;
  // "<left>/1" names the second view of a stereo pair.
  if (name.size() > 2 && name.compare(name.size() - 2, 2, "/1") == 0) {
    auto sp = deployment_.source.stereo_pairs.find(name.substr(0, name.size() - 2));
    if (sp != deployment_.source.stereo_pairs.end()) name = sp->second;
  }
  if (name == deployment_.imu.sensor) {
    e = &identity;
  } else {
    auto it = deployment_.sensors.find(name);
    if (it == deployment_.sensors.end()) return SOD_INVALID_ARGUMENT;
    e = &it->second.T_B_S;
  }
  for (int i = 0; i < 3; ++i) T_B_S->translation[i] = e->translation[i];
  T_B_S->rotation[0] = e->rotation.x();
  T_B_S->rotation[1] = e->rotation.y();
  T_B_S->rotation[2] = e->rotation.z();
  T_B_S->rotation[3] = e->rotation.w();
  return SOD_OK;
}

// ---------------------------------------------------------------------------------------------
// Weighting, gating, nodes, solving.

Eigen::MatrixXd Estimator::weightedCovariance(const std::string& plugin,
                                              const sod_factor& f) const {
  const int dim = dimensionOf(f.kind);
  Eigen::MatrixXd cov(dim, dim);
  for (int r = 0; r < dim; ++r)
    for (int c = 0; c < dim; ++c) cov(r, c) = f.covariance[r * 6 + c];
  auto it = weighting_.find(plugin);
  const Weighting w = it == weighting_.end() ? Weighting{} : it->second;
  cov *= w.covariance_scale;
  // Floor per axis: the variance of each tangent axis is at least floor^2 (translation axes
  // first, then rotation axes, as in the ABI's layout).
  for (int i = 0; i < dim; ++i) {
    const double floor = i < 3 ? w.covariance_floor_translation : w.covariance_floor_rotation;
    cov(i, i) = std::max(cov(i, i), floor * floor);
  }
  return cov;
}

bool Estimator::passesGate(const std::string& plugin, const sod_factor& f,
                           const Eigen::MatrixXd& cov, double* d2, double* bound) {
  auto it = weighting_.find(plugin);
  const double sigmas = it == weighting_.end() ? 0.0 : it->second.gate_sigmas;
  if (sigmas <= 0.0) return true;
  NavState x1;
  Matrix15d P1;
  if (!predictLocked(f.t1, &x1, &P1)) return true;  // no prediction: nothing to gate against
  const Eigen::Matrix3d R1 = x1.q_WB.toRotationMatrix();
  Eigen::VectorXd r;
  Eigen::MatrixXd S;
  const Eigen::Vector3d meas_t(f.translation[0], f.translation[1], f.translation[2]);
  switch (f.kind) {
    case SOD_FACTOR_RELATIVE_POSE: {
      NavState x0;
      Matrix15d P0;
      if (!predictLocked(f.t0, &x0, &P0)) return true;
      const Eigen::Matrix3d R0 = x0.q_WB.toRotationMatrix();
      const double dt = toSeconds(f.t1 - f.t0);
      const Eigen::Vector3d p_pred = R0.transpose() * (x1.p_W - x0.p_W);
      const Eigen::Quaterniond q_pred = x0.q_WB.conjugate() * x1.q_WB;
      r.resize(6);
      r.head<3>() = meas_t - p_pred;
      r.tail<3>() = so3::Log((q_pred.conjugate() * quat(f.rotation)).toRotationMatrix());
      // Prediction uncertainty: the IMU delta over [t0, t1] plus what the state at t0 carries
      // into a relative motion (velocity over dt, and attitude through gravity's lever).
      Eigen::Matrix<double, 6, 6> Sp = Eigen::Matrix<double, 6, 6>::Zero();
      try {
        const ImuPreintegration pre = ImuPreintegration::fromSamples(
            samplesCovering(f.t0, f.t1), f.t0, f.t1, x0.b_a, x0.b_g, noise_);
        Sp = pre.covariance().topLeftCorner<6, 6>();
      } catch (const std::exception&) {
      }
      Eigen::Matrix<double, 3, 15> J = Eigen::Matrix<double, 3, 15>::Zero();
      const Eigen::Vector3d g_B0 = R0.transpose() * Eigen::Vector3d(0, 0, -gravity_);
      J.block<3, 3>(0, 3) = 0.5 * dt * dt * so3::hat(g_B0);
      J.block<3, 3>(0, 6) = R0.transpose() * dt;
      Sp.topLeftCorner<3, 3>() += J * P0 * J.transpose();
      S = cov + Sp;
      break;
    }
    case SOD_FACTOR_ABSOLUTE_POSITION: {
      const Eigen::Vector3d lever(f.point_B[0], f.point_B[1], f.point_B[2]);
      Eigen::Vector3d pred = x1.p_W + R1 * lever;
      Eigen::Matrix3d extra = Eigen::Matrix3d::Zero();
      if (f.frame == SOD_FRAME_ENU) {
        const auto a = graph_->enuAlignment();
        if (!a) return true;  // the first fixes define the alignment
        pred = Eigen::AngleAxisd(a->first, Eigen::Vector3d::UnitZ()) * pred + a->second;
        extra = Eigen::Matrix3d::Identity() * 0.25;  // alignment uncertainty (0.5 m)
      }
      r = meas_t - pred;
      Eigen::Matrix<double, 3, 15> J = Eigen::Matrix<double, 3, 15>::Zero();
      J.block<3, 3>(0, 0).setIdentity();
      J.block<3, 3>(0, 3) = -R1 * so3::hat(lever);
      S = cov + J * P1 * J.transpose() + extra;
      break;
    }
    case SOD_FACTOR_ABSOLUTE_POSE: {
      r.resize(6);
      r.head<3>() = meas_t - x1.p_W;
      r.tail<3>() = so3::Log((x1.q_WB.conjugate() * quat(f.rotation)).toRotationMatrix());
      S = cov + P1.topLeftCorner<6, 6>();
      break;
    }
    case SOD_FACTOR_BODY_VELOCITY: {
      const Eigen::Vector3d v_B = R1.transpose() * x1.v_W;
      r = meas_t - v_B;
      Eigen::Matrix<double, 3, 15> J = Eigen::Matrix<double, 3, 15>::Zero();
      J.block<3, 3>(0, 3) = so3::hat(v_B);
      J.block<3, 3>(0, 6) = R1.transpose();
      S = cov + J * P1 * J.transpose();
      break;
    }
    default:
      return true;
  }
  Eigen::LDLT<Eigen::MatrixXd> ldlt(S);
  *d2 = r.dot(ldlt.solve(r));
  *bound = chiSquareGateBound(static_cast<int>(r.size()), sigmas);
  return std::isfinite(*d2) && *d2 <= *bound;
}

sod_time_ns Estimator::nodeFor(sod_time_ns t, bool* created) {
  *created = false;
  const auto times = graph_->nodeTimes();
  auto it = std::lower_bound(times.begin(), times.end(), t);
  if (it != times.end() && *it - t <= node_snap_ns_) return *it;
  if (it != times.begin() && t - *(it - 1) <= node_snap_ns_) return *(it - 1);
  if (t <= newest_node_t_) return -1;  // between committed nodes: cannot be inserted
  // A new node at exactly t, with the IMU odometry's prediction as its initial guess.
  NavState guess;
  Matrix15d P;
  if (!predictLocked(t, &guess, &P)) return -1;
  guess.t = t;
  std::shared_ptr<ImuPreintegration> pre;
  if (deployment_.estimator.use_imu_for_bias_feedback) {
    const NavState newest = graph_->newest();
    pre = std::make_shared<ImuPreintegration>(ImuPreintegration::fromSamples(
        samplesCovering(newest_node_t_, t), newest_node_t_, t, newest.b_a, newest.b_g, noise_));
  }
  graph_->addNode(guess, pre);
  newest_node_t_ = t;
  *created = true;
  return t;
}

void Estimator::addToGraph(const std::string& plugin, const sod_factor& f,
                           const Eigen::MatrixXd& cov) {
  const Weighting& w = weighting_[plugin];
  const RobustLoss loss = lossOf(w);
  const Eigen::Vector3d t(f.translation[0], f.translation[1], f.translation[2]);
  switch (f.kind) {
    case SOD_FACTOR_RELATIVE_POSE:
      graph_->addRelativePose(f.t0, f.t1, t, quat(f.rotation), cov, loss, w.robust_loss_param);
      break;
    case SOD_FACTOR_ABSOLUTE_POSITION:
      graph_->addAbsolutePosition(f.t1, t,
                                  Eigen::Vector3d(f.point_B[0], f.point_B[1], f.point_B[2]),
                                  f.frame == SOD_FRAME_ENU, cov, loss, w.robust_loss_param);
      break;
    case SOD_FACTOR_ABSOLUTE_POSE:
      graph_->addAbsolutePose(f.t1, t, quat(f.rotation), cov, loss, w.robust_loss_param);
      break;
    case SOD_FACTOR_BODY_VELOCITY:
      graph_->addBodyVelocity(f.t1, t, cov, loss, w.robust_loss_param);
      break;
    default:
      break;
  }
}

void Estimator::commitStaged(sod_time_ns horizon, std::unique_lock<std::recursive_mutex>& lk) {
  // Stage -> graph in time order of the factors' newest timestamp; ties keep submission order,
  // so replay is deterministic whatever order plugins ran in.
  std::vector<Staged> ready, later;
  for (auto& s : staged_) (s.factor.t1 <= horizon ? ready : later).push_back(s);
  staged_.swap(later);
  if (ready.empty()) return;
  std::stable_sort(ready.begin(), ready.end(), [](const Staged& a, const Staged& b) {
    return a.factor.t1 != b.factor.t1 ? a.factor.t1 < b.factor.t1 : a.sequence < b.sequence;
  });
  // Gate against the IMU prediction first, so rejected factors create no nodes.
  struct Accepted {
    const Staged* staged;
    Eigen::MatrixXd cov;
  };
  std::vector<Accepted> accepted;
  for (const auto& s : ready) {
    const Eigen::MatrixXd cov = weightedCovariance(s.plugin, s.factor);
    double d2 = 0, bound = 0;
    if (!passesGate(s.plugin, s.factor, cov, &d2, &bound)) {
      std::ostringstream os;
      os.precision(3);
      os << "Mahalanobis d^2 " << d2 << " > " << bound << " at t=" << fmtTime(s.factor.t1) << " s";
      const int reset_after = deployment_.estimator.gate_reset_after;
      int& run = consecutive_gated_[s.plugin];
      if (reset_after <= 0 || run < reset_after) {
        ++run;
        rejectLocked(s.plugin, "gate", s.factor.t1, os.str());
        continue;
      }
      addEvent(s.factor.t1, "core", "degraded",
               "gate reset for " + s.plugin + " after " + std::to_string(run) +
                   " consecutive rejections: " + os.str() +
                   " accepted to re-anchor the IMU prediction");
    }
    consecutive_gated_[s.plugin] = 0;
    accepted.push_back({&s, cov});
  }
  // Cross-source discount (weighting.shared_information), after gating: the gate tests the
  // factor with its own covariance. The batch's reference factors are recorded first, so a
  // factor whose last reference link has the same t1 (committed later in this order) sees it.
  if (!reference_factors_.empty()) {
    for (const auto& a : accepted) {
      const sod_factor& f = a.staged->factor;
      auto ref = reference_factors_.find(a.staged->plugin);
      if (ref == reference_factors_.end() || f.kind != SOD_FACTOR_RELATIVE_POSE) continue;
      ReferenceFactor rf{f.t0, f.t1, {}};
      rf.estimate.t = Eigen::Vector3d(f.translation[0], f.translation[1], f.translation[2]);
      rf.estimate.q = quat(f.rotation);
      rf.estimate.covariance = a.cov;
      ref->second.push_back(rf);
    }
    for (auto& a : accepted) {
      if (!weighting_[a.staged->plugin].shared_information_with.empty())
        a.cov = sharedInformationDiscount(a.staged->plugin, a.staged->factor, a.cov);
    }
  }
  // Nodes at the accepted factors' exact times (both ends of relative poses), appended in
  // increasing time.
  std::vector<sod_time_ns> wanted;
  for (const auto& a : accepted) {
    wanted.push_back(a.staged->factor.t1);
    if (a.staged->factor.kind == SOD_FACTOR_RELATIVE_POSE) wanted.push_back(a.staged->factor.t0);
  }
  std::sort(wanted.begin(), wanted.end());
  for (sod_time_ns t : wanted) {
    if (t <= newest_node_t_) continue;
    bool created = false;
    nodeFor(t, &created);
  }
  size_t added = 0;
  for (const auto& a : accepted) {
    const Staged& s = *a.staged;
    const sod_factor& f = s.factor;
    bool created = false;
    const sod_time_ns n1 = nodeFor(f.t1, &created);
    const sod_time_ns n0 = f.kind == SOD_FACTOR_RELATIVE_POSE ? nodeFor(f.t0, &created) : 0;
    if (n1 < 0 || n0 < 0) {
      const auto times = graph_->nodeTimes();
      const bool outside =
          f.kind == SOD_FACTOR_RELATIVE_POSE && !times.empty() && f.t0 < times.front();
      rejectLocked(s.plugin, outside ? "outside_window" : "late", f.t1,
                   outside ? "t0 is older than the sliding window"
                           : "its time falls between nodes already committed");
      continue;
    }
    sod_factor g = f;
    g.t0 = n0;
    g.t1 = n1;
    try {
      addToGraph(s.plugin, g, a.cov);
    } catch (const std::exception& e) {
      rejectLocked(s.plugin, "graph", f.t1, e.what());
      continue;
    }
    ++added;
    ++counts_[s.plugin].accepted;
    last_accepted_t_ = std::max(last_accepted_t_, f.t1);
    if (imu_only_) {
      imu_only_ = false;
      addEvent(f.t1, "core", "ok", "factors resumed (" + s.plugin + "): leaving IMU-only mode");
    }
  }
  if (added == 0) return;
  lk.unlock();
  solveAndSlide();
}

Eigen::MatrixXd Estimator::sharedInformationDiscount(const std::string& plugin, const sod_factor& f,
                                                     const Eigen::MatrixXd& cov) {
  const Weighting& w = weighting_[plugin];
  if (f.kind != SOD_FACTOR_RELATIVE_POSE) return cov;
  auto& c = counts_[plugin];
  if (w.shared_information_factors == "flagged" && !(f.flags & SOD_FACTOR_FLAG_SHARED_INPUT)) {
    ++c.shared_not_flagged;
    return cov;
  }
  const auto& refs = reference_factors_[w.shared_information_with];
  // The reference's chain T(t0, t1) = T(t0, s1) T(s1, s2) ... T(sk, t1), composed as independent
  // links (composeRelativePoses). A gap or a link across t1 means the reference does not
  // constrain the interval by itself: the factor keeps its information.
  std::optional<RelativePoseEstimate> chain;
  sod_time_ns at = f.t0;
  auto near = [&](sod_time_ns a, sod_time_ns b) { return std::llabs(a - b) <= node_snap_ns_; };
  auto it = std::find_if(refs.begin(), refs.end(),
                         [&](const ReferenceFactor& r) { return near(r.t0, at); });
  for (; it != refs.end() && !near(at, f.t1) && at < f.t1; ++it) {
    if (!near(it->t0, at)) continue;
    chain = chain ? composeRelativePoses(*chain, it->estimate) : it->estimate;
    at = it->t1;
  }
  if (!chain || !near(at, f.t1)) {
    ++c.shared_no_reference;
    return cov;
  }
  const SharedInformationRule rule = w.shared_information_rule == "covariance_intersection"
                                         ? SharedInformationRule::kCovarianceIntersection
                                         : SharedInformationRule::kEllipsoidalIntersection;
  const SharedInformationResult r =
      discountSharedInformation(Matrix6d(cov), chain->covariance, rule);
  ++c.shared_discounted;
  c.shared_kept_logdet += r.kept_logdet;
  return r.covariance;
}

void Estimator::solveAndSlide() {
  // The graph belongs to the thread holding solve_mu_: the solve, the marginalisation and the
  // covariance recovery run without mu_, and only their results are spliced in under it.
  if (graph_->size() < 2) return;
  if (solve_hook_) solve_hook_();
  auto t0 = std::chrono::steady_clock::now();
  const auto report = graph_->solve();
  addTiming(
      "window_solve",
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  if (!report.usable) addEvent(newest_node_t_, "core", "degraded", "window solve not usable");
  if (!deployment_.estimator.use_imu_for_bias_feedback) {
    // LOAM-like baseline: the window does not estimate velocity, so each node takes the
    // finite-difference velocity of the odometry poses, v_i = (p_i - p_{i-1}) / dt [m/s, W],
    // which then seeds the IMU prediction (with the biases of the initialisation).
    for (size_t i = 1; i < graph_->size(); ++i) {
      const NavState a = graph_->state(i - 1), b = graph_->state(i);
      const double dt = toSeconds(b.t - a.t);
      if (dt > 1e-3) graph_->setVelocity(i, (b.p_W - a.p_W) / dt);
    }
  }
  const size_t window = static_cast<size_t>(deployment_.estimator.window_size);
  while (graph_->size() > window) {
    t0 = std::chrono::steady_clock::now();
    KeyframeRecord k{graph_->state(0), timedCovariance(0)};
    t0 = std::chrono::steady_clock::now();
    graph_->marginalizeOldest();
    // Reference links older than the window cannot be part of a new factor's chain.
    const sod_time_ns oldest = graph_->nodeTimes().front();
    for (auto& [name, refs] : reference_factors_)
      while (!refs.empty() && refs.front().t1 < oldest - node_snap_ns_) refs.pop_front();
    std::lock_guard<std::recursive_mutex> lk(mu_);
    keyframeLeftLocked(std::move(k));
    oldest_node_t_ = oldest;
    timing_["marginalization"].add(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  repropagateFromNewestNode();
}

// A node's marginal covariance (the cost grows with the window: docs/deployment.md,
// estimator.window_size), timed as "covariance" in report.json's timing_ms.
Matrix15d Estimator::timedCovariance(size_t i) {
  const auto t0 = std::chrono::steady_clock::now();
  Matrix15d P = graph_->covariance(i);
  // addTiming takes mu_: this runs during the solve, without it.
  addTiming("covariance",
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  return P;
}

void Estimator::repropagateFromNewestNode() {
  // IMU odometry restarts from the newest optimised node and re-integrates every buffered
  // sample after it, so predictions use the freshest bias and pose. The samples buffered when
  // the solve ended are integrated without the lock; the few that arrived meanwhile (already
  // integrated from the previous estimate and published) are integrated again under it. In
  // replay nothing arrives meanwhile, and the sequence of operations is the one of a single
  // pass: the same bytes.
  const NavState x = graph_->newest();
  const Matrix15d P = timedCovariance(graph_->size() - 1);
  std::vector<ImuSample> samples;
  {
    std::lock_guard<std::recursive_mutex> lk(mu_);
    for (const auto& s : imu_)
      if (s.t > x.t) samples.push_back(s);
  }
  ImuPropagator prop(noise_, gravity_);
  prop.reset(x, P);
  std::vector<HistoryEntry> fresh;
  fresh.reserve(samples.size() + 1);
  fresh.push_back({x, P});
  for (const auto& s : samples) {
    prop.propagate(s.t, s.acc, s.gyro);
    fresh.push_back({prop.state(), prop.covariance()});
  }
  const sod_time_ns done = samples.empty() ? x.t : samples.back().t;
  std::lock_guard<std::recursive_mutex> lk(mu_);
  while (!history_.empty() && history_.back().state.t >= x.t) history_.pop_back();
  history_.insert(history_.end(), fresh.begin(), fresh.end());
  for (const auto& s : imu_) {
    if (s.t <= done) continue;
    prop.propagate(s.t, s.acc, s.gyro);
    history_.push_back({prop.state(), prop.covariance()});
  }
  *propagator_ = prop;
}

void Estimator::update() { update(std::numeric_limits<sod_time_ns>::max()); }

void Estimator::update(sod_time_ns horizon_cap) {
  std::lock_guard<std::mutex> solving(solve_mu_);
  std::unique_lock<std::recursive_mutex> lk(mu_);
  if (!initialized_ || staged_.empty()) return;
  commitStaged(std::min(last_imu_t_ - commit_lag_ns_, horizon_cap), lk);
}

void Estimator::finish() {
  std::lock_guard<std::mutex> solving(solve_mu_);
  std::unique_lock<std::recursive_mutex> lk(mu_);
  finished_ = true;
  if (!initialized_) return;
  commitStaged(last_imu_t_, lk);
  if (!lk.owns_lock()) lk.lock();
  // What is still staged ends after the last IMU sample: no node can be predicted there. Each
  // such factor is counted as rejected, so submitted = accepted + rejected holds per plugin.
  for (const Staged& s : staged_)
    rejectLocked(s.plugin, "after_input_end", s.factor.t1,
                 "t1=" + fmtTime(s.factor.t1) + " s is after the last IMU sample at " +
                     fmtTime(last_imu_t_) + " s");
  staged_.clear();
  for (size_t i = 0; i < graph_->size(); ++i)
    keyframeLeftLocked({graph_->state(i), graph_->covariance(i)});
}

}  // namespace superodom
