// The IMU-centric estimator at run time (paper section IV-A): IMU odometry at IMU rate, the
// host services plugins call, covariance weighting and Mahalanobis gating of their factors,
// keyframe nodes, the sliding-window solve, initialisation and the fail-safe bookkeeping.
//
// Node policy ("factors whose timestamps do not coincide with a node are handled exactly"):
// every accepted factor's timestamps (t1, and t0 of a relative pose) become graph nodes at
// exactly those times, unless a node already exists within `node_snap_ns`. Nodes are only
// appended in time order, so factors are staged for `commit_lag_ns` of IMU time before their
// nodes are created; a factor that arrives after its time has been committed and does not
// coincide with a node is rejected and counted as "late". The density of nodes is therefore set
// by the plugins' emission rates: the slowest odometry emits least often and so sets how far
// apart its constraints' nodes are; the faster ones fill in between.
#pragma once

#include "core/config/deployment.h"
#include "core/estimator/shared_information.h"
#include "core/estimator/timing_sketch.h"
#include "core/host/plugin_host.h"
#include "core/imu/imu_propagator.h"
#include "core/imu/nav_state.h"
#include "core/imu/preintegration.h"

#include <atomic>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace superodom {

class SlidingWindowGraph;

struct HealthEvent {
  sod_time_ns t = 0;
  std::string module;
  std::string state;  // "ok" | "degraded" | "failed"
  std::string reason;
};

struct FactorCounts {
  uint64_t submitted = 0, accepted = 0;
  std::map<std::string, uint64_t> rejected;  // by reason: invalid, gate, late, before_init, ...
  // weighting.shared_information: factors discounted against the reference's chain over their
  // interval, factors left as they were (no complete chain), and the sum over the discounted of
  // log det(Omega_kept) - log det(Omega_submitted).
  uint64_t shared_discounted = 0, shared_no_reference = 0;
  uint64_t shared_not_flagged = 0;  // left as they were: not SOD_FACTOR_FLAG_SHARED_INPUT
  double shared_kept_logdet = 0.0;
  uint64_t rejectedTotal() const;
};

// A keyframe as it left the window (its final, smoothed estimate) with its marginal covariance.
struct KeyframeRecord {
  NavState state;
  Matrix15d covariance;
};

class Estimator : public HostServices {
 public:
  explicit Estimator(const Deployment& deployment);
  ~Estimator() override;

  // Threads: addImu, the HostServices and the state accessors may run on any threads at once;
  // update()/finish() (the window solve) are serialised among themselves and hold the state lock
  // only while they stage and place factors and while they splice their results in, never during
  // the solve, the marginalisation or the covariance recovery, so IMU propagation, predictions
  // and factor submission go on while the window is being solved.

  // --- input ---------------------------------------------------------------------------------
  // One IMU sample. Out-of-order or non-finite samples are dropped and recorded as events.
  // Returns true when the sample advanced the IMU odometry (after initialisation).
  bool addImu(sod_time_ns t, const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro);
  // Stages submitted factors whose nodes can be committed, solves, slides the window.
  void update();
  // The same, never committing past `horizon_cap` (real time: a measurement still being
  // processed by a plugin may yet produce factors from its stamp on).
  void update(sod_time_ns horizon_cap);
  // End of input: commits every staged factor, solves, and flushes the window (takeKeyframes).
  void finish();

  // --- state and outputs -----------------------------------------------------------------------
  bool initialized() const { return initialized_; }
  sod_time_ns imuTime() const { return last_imu_t_; }  // newest integrated sample (any thread)
  sod_time_ns commitLagNs() const { return commit_lag_ns_; }
  NavState imuState() const;        // newest IMU-rate state
  Matrix15d imuCovariance() const;  // its covariance
  // The keyframes that left the window since the last call, in order (any thread). The estimator
  // keeps no other copy: whoever writes or publishes them takes them as they come, so a run of
  // any length holds only the window.
  std::vector<KeyframeRecord> takeKeyframes();
  uint64_t keyframeCount() const { return keyframe_count_; }  // every keyframe so far
  std::optional<KeyframeRecord> lastKeyframe() const;
  std::optional<std::pair<double, Eigen::Vector3d>> enuAlignment() const;  // yaw, t of T_E_W
  const std::vector<HealthEvent>& healthEvents() const { return events_; }
  // Copy of the events from index `first` on (thread-safe: plugins report from their threads).
  std::vector<HealthEvent> healthEventsFrom(size_t first) const;
  // The reference: while no other thread uses the estimator (the end of a run, replay).
  const std::map<std::string, FactorCounts>& factorCounts() const { return counts_; }
  std::map<std::string, FactorCounts> factorCountsCopy() const;  // any thread
  // Wall-clock durations by module (bounded: timing_sketch.h); the reference, while no other
  // thread uses the estimator.
  const std::map<std::string, TimingSketch>& timing() const { return timing_; }
  void addTiming(const std::string& module, double ms);
  void addEvent(sod_time_ns t, const std::string& module, const std::string& state,
                const std::string& reason);
  uint64_t imuSamplesUsed() const { return imu_used_; }
  // Tests: called on the solving thread just before each window solve, with no lock of the
  // estimator's state held (a test holds a solve open to show what keeps running meanwhile).
  void setSolveHook(std::function<void()> hook);

  // --- HostServices (any thread) --------------------------------------------------------------
  void log(const std::string& plugin, sod_log_level level, const std::string& message) override;
  sod_status predictState(const std::string& plugin, sod_time_ns t, sod_imu_state* out) override;
  sod_status preintegrate(const std::string& plugin, sod_time_ns t0, sod_time_ns t1,
                          sod_imu_delta* out) override;
  sod_status submitFactor(const std::string& plugin, const sod_factor& factor) override;
  void factorRejected(const std::string& plugin, const sod_factor& factor,
                      const std::string& reason) override;
  void reportHealth(const std::string& plugin, sod_health_state state, sod_time_ns t,
                    const std::string& reason) override;
  sod_status getExtrinsic(const std::string& plugin, const std::string& sensor,
                          sod_pose* T_B_S) override;

  // The same three for a caller that works at IMU time `as_of` while the IMU odometry may be
  // ahead of it (the real-time core's step): the estimator counts as initialised only from the
  // sample it was initialised at on, as in replay at that step.
  sod_status predictStateAsOf(sod_time_ns as_of, sod_time_ns t, sod_imu_state* out);
  sod_status preintegrateAsOf(sod_time_ns as_of, sod_time_ns t0, sod_time_ns t1,
                              sod_imu_delta* out);
  sod_status submitFactorAsOf(sod_time_ns as_of, const std::string& plugin,
                              const sod_factor& factor);

  // Registers a plugin instance name with its weighting (before any factor arrives).
  void registerPlugin(const std::string& name, const Weighting& weighting);

 private:
  struct Staged {
    std::string plugin;
    sod_factor factor;
    uint64_t sequence;
  };
  struct HistoryEntry {
    NavState state;
    Matrix15d covariance;
  };

  void tryInitialize();
  void initializeAt(const NavState& x0, const Matrix15d& prior, const std::string& how);
  bool predictLocked(sod_time_ns t, NavState* x, Matrix15d* P) const;
  std::vector<ImuSample> samplesCovering(sod_time_ns t0, sod_time_ns t1) const;
  // Applies scale and floor; returns the weighted covariance (dim x dim).
  Eigen::MatrixXd weightedCovariance(const std::string& plugin, const sod_factor& f) const;
  // Mahalanobis test against the IMU prediction. Returns false with the distance when gated.
  bool passesGate(const std::string& plugin, const sod_factor& f, const Eigen::MatrixXd& cov,
                  double* d2, double* bound);
  // Stages -> graph up to `horizon`; called with solve_mu_ and `lk` (on mu_) held. Solves when a
  // factor went in, and then returns with `lk` released.
  void commitStaged(sod_time_ns horizon, std::unique_lock<std::recursive_mutex>& lk);
  // weighting.shared_information: `cov` of `plugin`'s relative pose f discounted against the
  // reference plugin's accepted relative poses chained over [f.t0, f.t1] (within node_snap_ns
  // at every joint). Unchanged when no complete chain exists.
  Eigen::MatrixXd sharedInformationDiscount(const std::string& plugin, const sod_factor& f,
                                            const Eigen::MatrixXd& cov);
  sod_time_ns nodeFor(sod_time_ns t, bool* created);
  void addToGraph(const std::string& plugin, const sod_factor& f, const Eigen::MatrixXd& cov);
  // With solve_mu_ held and mu_ not held.
  void solveAndSlide();
  void repropagateFromNewestNode();
  Matrix15d timedCovariance(size_t i);  // graph_->covariance(i), timed as "covariance"
  void rejectLocked(const std::string& plugin, const std::string& reason, sod_time_ns t,
                    const std::string& detail);

  Deployment deployment_;
  ImuNoise noise_;
  double gravity_;
  // mu_ guards everything below except what only the solving thread touches (graph_,
  // reference_factors_), which solve_mu_ guards. Order: solve_mu_ before mu_.
  mutable std::recursive_mutex mu_;
  mutable std::mutex solve_mu_;
  std::function<void()> solve_hook_;

  // IMU buffer (for preintegration between arbitrary times) and IMU-odometry history.
  std::deque<ImuSample> imu_;
  std::deque<HistoryEntry> history_;
  std::unique_ptr<ImuPropagator> propagator_;
  std::atomic<sod_time_ns> last_imu_t_{0};  // atomic: imuTime() is read without the lock
  bool have_imu_ = false;
  uint64_t imu_used_ = 0;

  std::atomic<bool> initialized_{false};
  sod_time_ns init_sample_t_ = 0;  // the IMU sample whose arrival initialised the estimator
  bool initializedAsOfLocked(sod_time_ns as_of) const {
    return initialized_ && as_of >= init_sample_t_;
  }
  bool finished_ = false;  // finish() ran: later factors cannot be placed
  sod_time_ns first_imu_t_ = 0;
  std::unique_ptr<SlidingWindowGraph> graph_;
  sod_time_ns newest_node_t_ = 0;
  sod_time_ns oldest_node_t_ = 0;  // graph_->nodeTimes().front(), for addImu's IMU buffer
  std::map<std::string, sod_time_ns> last_node_by_plugin_;

  std::vector<Staged> staged_;
  // Accepted relative poses (weighted covariance) of the plugins some shared_information names,
  // in commit order; entries older than the window's oldest node are dropped.
  struct ReferenceFactor {
    sod_time_ns t0, t1;
    RelativePoseEstimate estimate;
  };
  std::map<std::string, std::deque<ReferenceFactor>> reference_factors_;
  uint64_t sequence_ = 0;
  std::map<std::string, Weighting> weighting_;
  std::map<std::string, FactorCounts> counts_;
  std::map<std::string, int> consecutive_gated_;  // per plugin, for gate_reset_after
  std::vector<HealthEvent> events_;
  std::map<std::string, int> health_state_;
  std::map<std::string, TimingSketch> timing_;
  std::vector<KeyframeRecord> new_keyframes_;  // not taken yet
  std::atomic<uint64_t> keyframe_count_{0};
  std::optional<KeyframeRecord> last_keyframe_;
  void keyframeLeftLocked(KeyframeRecord k);

  sod_time_ns last_accepted_t_ = 0;
  bool imu_only_ = false;
  sod_time_ns commit_lag_ns_;
  sod_time_ns node_snap_ns_;
  sod_time_ns history_span_ns_;
};

// chi^2 bound of a `dof`-dimensional residual with the two-sided probability of a `sigmas`-sigma
// scalar gate: P(chi2_dof <= bound) = P(|N(0,1)| <= sigmas). Infinite when that tail probability
// underflows (beyond ~37 sigmas): the gate is then open.
double chiSquareGateBound(int dof, double sigmas);

}  // namespace superodom
