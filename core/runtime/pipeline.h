// The pipeline every front end shares: measurements in, plugins and the IMU-centric estimator,
// outputs out. `superodom run` drives it from a file source, the live nodes from their
// subscriptions, and the public embedding API (superodom/runtime.hpp) wraps it.
//
// Threads (docs/architecture.md, "Execution modes"): push() runs on the caller's thread and is
// serialised by one mutex. In replay every plugin call and every solve happens inside push().
// In real time each plugin instance has a worker thread with its own queue; paced (rate > 0),
// push() only integrates the IMU sample and emits its state, and the core thread follows the IMU
// one sample (step) at a time as replay does: it releases the measurements the IMU has passed to
// the workers, waits for them, and solves; with backpressure (rate 0) push() does all of that
// itself.
#pragma once

#include "core/config/deployment.h"
#include "core/estimator/estimator.h"
#include "core/estimator/outputs.h"
#include "core/io/measurement.h"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

namespace superodom {

class PluginHandle;
class ProcessPluginInstance;
class Source;

// A point cloud a plugin published (ABI 1.2 sod_product), copied.
struct ProductRecord {
  std::string plugin, name, frame;
  sod_time_ns t = 0;
  std::vector<float> xyz;        // 3*N [m] in `frame`
  std::vector<float> intensity;  // N or empty
};

struct PipelineOptions {
  double rate = 1.0;     // realtime: 0 = backpressure (the input waits for the plugins)
  bool verbose = false;  // plugin info/debug logs too
  // Where log lines go ("[plugin] warning: ..."); default: nothing is printed.
  std::function<void(const std::string&)> log;
};

struct PipelineCallbacks {
  // Every IMU-rate state the IMU odometry produced, with its covariance, the raw angular rate
  // of the sample that produced it (omega_B [rad/s], bias not removed), and the steady-clock
  // arrival [ns] of the sample passed to push() (0 when the caller gave none).
  std::function<void(const NavState&, const Matrix15d&, const Eigen::Vector3d& gyro_B,
                     int64_t arrival_steady_ns)>
      imu_state;
  // Every keyframe as it leaves the window, in order.
  std::function<void(const KeyframeRecord&, uint64_t index)> keyframe;
  std::function<void(const HealthEvent&)> health;
  std::function<void(const ProductRecord&)> product;
  // Whether anybody consumes products of a name (asked by the plugins through the ABI).
  std::function<bool(const std::string& name)> wants_product;
};

class Pipeline {
 public:
  // Loads and creates every enabled plugin of the deployment. Throws ConfigError or
  // PluginHostError. The deployment's estimator.mode picks replay or realtime.
  Pipeline(const Deployment& deployment, const PipelineOptions& options);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  const Deployment& deployment() const { return deployment_; }
  bool realtime() const { return realtime_; }
  // Every sensor some enabled plugin lists as an input.
  std::vector<std::string> inputSensors() const;
  // Throws ConfigError naming the first input sensor missing from `delivered`.
  void requireSensors(const std::vector<std::string>& delivered) const;
  // Throws ConfigError when a stream of `source` carries what its sensor cannot use: the IMU
  // sensor anything but IMU samples, another sensor a kind none of its plugins consumes (those
  // messages would reach nobody, silently). Names the stream, its type and the expected types.
  void requireStreamKinds(const Source& source) const;

  void setCallbacks(PipelineCallbacks callbacks);  // before start()
  // Real time: the core thread's counters (outputs.h; report.json "core").
  using CoreStats = superodom::CoreStats;
  CoreStats coreStats() const;
  void start();  // starts the plugins
  // One measurement on the host clock. Replay: time-ordered input expected.
  void push(Measurement m, int64_t arrival_steady_ns = 0);
  // End of input: deliver pending, commit, solve, flush the window, stop the plugins.
  void finish();
  // Drops the window and the plugins' state and starts over (new estimator, new plugin
  // instances, started). The reset is recorded as a health event of module "pipeline".
  void reset(const std::string& reason);

  // Valid until the next reset(); push() must not run concurrently with these.
  Estimator& estimator() { return *estimator_; }
  const Estimator& estimator() const { return *estimator_; }
  const std::vector<PluginProvenance>& provenance() const { return provenance_; }
  uint64_t measurements() const { return measurements_; }
  uint64_t imuSamples() const { return imu_count_; }
  sod_time_ns firstTime() const { return first_t_; }
  sod_time_ns lastTime() const { return last_t_; }
  uint64_t resets() const { return resets_; }
  // Health events of earlier segments (before the last reset), kept for the report.
  const std::vector<HealthEvent>& earlierEvents() const { return earlier_events_; }
  // report.json's "plugin_calls" member (a JSON object, for RunSummary::extra_report_json):
  // per plugin instance its isolation, calls, calls over budget per sensor with the budget,
  // longest call, failures and restarts. After finish().
  std::string pluginCallsJson() const;

  struct Services;  // the host services each plugin instance sees (pipeline.cpp)
  class Worker;     // real-time mode: one thread per plugin instance

 private:
  struct Pending;
  struct PluginRun;  // one plugin instance's containment state (pipeline.cpp)
  void build();         // estimator + plugins + routes (+ workers once started)
  void teardown();      // workers closed, plugins stopped and destroyed
  void stopPlugins();   // each plugin's stop(); a failure becomes a health event
  void startPlugins();  // each plugin's start(), then the real-time workers
  void deliver(const std::shared_ptr<const Measurement>& m);
  // One measurement into plugin i, contained: a dead out-of-process instance is reported
  // FAILED (and restarted when due), a call over the plugin's budget is counted and a plugin
  // persistently over it reported DEGRADED. Runs on the thread that owns the plugin's calls.
  void callPlugin(size_t i, const Measurement& m);
  void pluginDied(size_t i, sod_time_ns t);
  bool restartDue(size_t i, sod_time_ns t);  // true: plugin i is alive again
  void checkBudget(size_t i, const Measurement& m, double ms);
  void emitNewOutputs();
  void releasePending(sod_time_ns up_to);
  void startWorkers();
  // Real time: the newest time the window may commit (just before the oldest measurement still
  // pending, `pending_cap`, or in a plugin's hands), but no further behind the IMU than
  // kMaxCommitHoldNs.
  sod_time_ns commitCap(sod_time_ns pending_cap);
  sod_time_ns pendingCap() const;  // with mu_ held
  // Real time, paced: the core thread's loop; its start and stop (the queued steps are run
  // first).
  bool stepped() const { return realtime_ && options_.rate > 0; }
  void coreLoop();
  void startCore();
  void stopCore();
  // Until no measurement is in a plugin's hands, or the oldest is kMaxCommitHoldNs behind.
  void waitForWorkers();
  void workerDone(sod_time_ns t);
  bool skipBehind(const std::string& plugin, const Measurement& m);  // a worker's check
  // The core steps the queued samples together when it is this far behind the newest one.
  static constexpr sod_time_ns kMaxCoreLagNs = 500'000'000;
  // Real time: how far behind its stamp the core is when a sensor's measurement reaches it (with
  // mu_ held).
  void recordArrivalLag(const std::string& sensor, sod_time_ns t);
  static constexpr sod_time_ns kMaxCommitHoldNs = 2'000'000'000;
  static constexpr sod_time_ns kLagMarginNs = 50'000'000;
  static constexpr size_t kLagMemory = 50;  // measurements per sensor

  Deployment deployment_;
  PipelineOptions options_;
  PipelineCallbacks callbacks_;
  bool realtime_ = false;
  std::mutex mu_;
  struct Step {
    sod_time_ns t;
    std::shared_ptr<const Measurement> imu;  // the sample, when a plugin consumes the IMU
  };
  // Stepped: how far behind the newest IMU sample the core steps [ns], the largest lateness the
  // deployment declares for a plugin's input relative to the IMU (imu.time_offset_s minus the
  // sensor's time_offset_s), as the bag source's reorder horizon does for `superodom run`.
  sod_time_ns hold_ns_ = 0;
  sod_time_ns newest_imu_push_t_ = 0;  // mu_
  // The IMU time the core would step now: the newest sample minus hold_ns_.
  sod_time_ns presentNs() const;
  // The IMU time the plugins and the core work at: the core's step (stepped), else the newest
  // sample.
  sod_time_ns stepTime() const;
  std::atomic<sod_time_ns> step_t_{0};
  std::deque<Step> steps_;  // integrated samples the core has not stepped yet (mu_)
  std::condition_variable core_cv_;
  std::thread core_;
  bool core_stop_ = false;
  mutable std::mutex stats_mu_;
  CoreStats core_stats_;
  std::map<std::string, bool> behind_;  // by plugin: skipping (stats_mu_)
  std::unique_ptr<Services> services_;
  std::unique_ptr<Estimator> estimator_;
  std::vector<std::unique_ptr<PluginHandle>> plugins_;
  std::vector<std::unique_ptr<PluginRun>> runs_;  // parallel to plugins_
  std::vector<std::unique_ptr<Worker>> workers_;
  std::map<std::string, std::vector<size_t>> routes_;  // sensor -> plugin indices
  std::vector<PluginProvenance> provenance_;
  std::vector<Pending> pending_;  // a min-heap on (release, sequence)
  uint64_t sequence_ = 0, imu_count_ = 0, measurements_ = 0, resets_ = 0;
  uint64_t keyframes_emitted_ = 0;
  size_t events_emitted_ = 0;
  std::vector<HealthEvent> earlier_events_;
  sod_time_ns first_t_ = 0, last_t_ = 0;
  bool started_ = false, finished_ = false;
  std::mutex in_flight_mu_;
  std::condition_variable idle_cv_;       // in_flight_ became empty
  std::multiset<sod_time_ns> in_flight_;  // stamps handed to workers, not yet processed
  std::map<std::string, std::deque<sod_time_ns>> arrival_lags_;  // by sensor (in_flight_mu_)
  bool holding_too_long_ = false;
};

}  // namespace superodom
