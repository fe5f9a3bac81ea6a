// superodom embedding API: run a deployment inside any program (C++17).
//
//   #include <superodom/runtime.hpp>
//   auto pipeline = superodom::runtime::Pipeline::fromFile("configs/sim_lio.json", {});
//   pipeline->onImuState([](const superodom::runtime::ImuState& s) { ... });   // IMU rate
//   pipeline->onKeyframe([](const superodom::runtime::Keyframe& k) { ... });   // left the window
//   pipeline->start();
//   pipeline->pushImu("imu", t_ns, gyro, acc);         // from any thread
//   pipeline->pushPointCloud("lidar", t_ns, cloud);    // ...
//   pipeline->finish();                                // flush the window, stop the plugins
//   pipeline->writeOutputs();                          // the files `superodom run` writes
//
// The pipeline is the one `superodom run` and the live nodes use: the same estimator, plugin
// host and plugins. Linked as superodom::runtime (find_package(superodom COMPONENTS runtime)).
//
// Conventions are the plugin ABI's (superodom/plugin_abi.h): int64 nanoseconds on the host
// clock, SI units, frames W (world, z up) and B (body = IMU), T_A_B maps B into A, quaternions
// (x, y, z, w), covariances row-major with translation first.
//
// Modes (the deployment's estimator.mode, or Options::mode):
//  - "replay": every push is processed to completion on the pushing thread, plugins included;
//    outputs are byte-identical run to run. Pushes must come in non-decreasing time.
//  - "realtime": each plugin runs on its own worker thread. IMU-rate states are emitted from the
//    pushing thread as soon as the sample has been integrated; a core thread follows the IMU
//    sample by sample as replay does (releases the measurements the IMU has passed to the
//    plugins, waits for them, solves), so a push never waits for a solve. With Options::rate 0
//    the pushing thread does that work itself and the input waits for the plugins.
// Callbacks run on the thread that produced the output (IMU states on the pushing thread,
// keyframes and health events on the core thread in real time, products on a plugin's worker);
// they must not call back into the pipeline and should return quickly.
// Every push*() is thread-safe: the pipeline serialises them.
#ifndef SUPERODOM_RUNTIME_HPP
#define SUPERODOM_RUNTIME_HPP

#include <superodom/plugin_abi.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#if defined(_WIN32)
#define SUPERODOM_RUNTIME_API
#else
#define SUPERODOM_RUNTIME_API __attribute__((visibility("default")))
#endif

namespace superodom {
namespace runtime {

// Configuration, plugin or input error, with the one-line message the CLI would print.
class SUPERODOM_RUNTIME_API Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Options {
  std::string mode;             // "replay" | "realtime"; empty: the deployment's estimator.mode
  double rate = 1.0;            // realtime: 0 = the input waits for the plugins (backpressure)
  bool verbose = false;         // forward plugin info/debug logs too (warnings always)
  std::string base_directory;   // fromJson: resolves relative paths; fromFile: the file's folder
  // Plugin log lines and warnings ("[plugin] level: message"); default: standard error.
  std::function<void(const std::string& line)> log;
  // The output files of `superodom run` (trajectory.tum, keyframes.tum/csv, report.json, ...):
  // when true, the IMU-rate trajectory streams into a hidden partial directory inside the
  // output directory from start() on, and writeOutputs() publishes the whole set together
  // (docs/outputs.md); a process that dies first leaves the previous outputs as they were.
  // output_directory "" means the deployment's output.directory.
  bool write_outputs = false;
  std::string output_directory;
};

// The IMU-rate state of the IMU odometry (paper Sec. IV-A), or a keyframe's final estimate.
// covariance is 15x15 row-major over [dp_W(3), dtheta_B(3), dv_W(3), db_a(3), db_g(3)].
struct ImuState {
  sod_time_ns t = 0;
  double p_W[3] = {0, 0, 0};        // position of B in W [m]
  double q_WB[4] = {0, 0, 0, 1};    // orientation of B in W (x, y, z, w)
  double v_W[3] = {0, 0, 0};        // velocity of B in W [m/s]
  double omega_B[3] = {0, 0, 0};    // bias-corrected angular rate in B [rad/s] (IMU states)
  double b_a[3] = {0, 0, 0};        // accelerometer bias [m/s^2]
  double b_g[3] = {0, 0, 0};        // gyroscope bias [rad/s]
  double covariance[225] = {0};
  // Wall-clock arrival of the IMU sample that produced this state (steady clock [ns]);
  // 0 for keyframes. Lets a caller measure arrival-to-publication latency.
  int64_t arrival_steady_ns = 0;
};

// A keyframe as it left the sliding window: final smoothed state and marginal covariance.
struct Keyframe {
  ImuState state;
  uint64_t index = 0;  // 0, 1, 2, ... in the order they left the window
};

struct HealthEvent {
  sod_time_ns t = 0;
  std::string module;  // plugin name, "imu", "estimator", "source", ...
  std::string state;   // "ok" | "degraded" | "failed"
  std::string reason;
};

// Something a plugin hands the host to show or save (plugin ABI 1.2, sod_product).
struct Product {
  std::string plugin;  // the deployment's plugin name
  std::string name;    // e.g. "registered_scan", "local_map", "features"
  std::string frame;   // "W" (world) or "B" (body) or a sensor name
  sod_time_ns t = 0;
  std::vector<float> xyz;        // 3*N [m] in `frame`
  std::vector<float> intensity;  // N or empty
};

// Factor counts of one plugin: submitted = accepted + sum(rejected_by_reason).
struct FactorCounts {
  std::string plugin;
  uint64_t submitted = 0, accepted = 0, rejected = 0;
  std::vector<std::pair<std::string, uint64_t>> rejected_by_reason;
};

// Real time: how the core thread kept up with the IMU (all zero in replay).
struct CoreStats {
  uint64_t steps = 0;         // IMU samples the core has stepped through
  uint64_t merged_steps = 0;  // of them, stepped together because the core was > 0.5 s behind
  double max_lag_s = 0;       // the most IMU time the core was behind the newest sample [s]
  // Measurements a plugin's worker skipped because they reached it more than 2 s after the IMU
  // had passed them (the plugin could not keep up, or they arrived late), by plugin.
  std::vector<std::pair<std::string, uint64_t>> skipped_behind;
};

class SUPERODOM_RUNTIME_API Pipeline {
 public:
  // Builds the pipeline (loads and creates the plugins) from a deployment file or JSON text.
  // The deployment's source block is not used: the caller pushes the measurements.
  // Throws Error.
  static std::unique_ptr<Pipeline> fromFile(const std::string& deployment_path,
                                            const Options& options);
  static std::unique_ptr<Pipeline> fromJson(const std::string& deployment_json,
                                            const Options& options);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  // The deployment's name, the IMU sensor's name, and every sensor a plugin listens to.
  std::string name() const;
  std::string imuSensor() const;
  std::vector<std::string> inputSensors() const;
  // The deployment's output directory ("" when none).
  std::string outputDirectory() const;

  // Output callbacks; set them before start(). Each may be empty.
  void onImuState(std::function<void(const ImuState&)> callback);
  void onKeyframe(std::function<void(const Keyframe&)> callback);
  void onHealth(std::function<void(const HealthEvent&)> callback);
  void onProduct(std::function<void(const Product&)> callback);

  // Starts the plugins. Throws Error.
  void start();

  // Input, from any thread. t is the host clock [ns] (the sensor's deployment time offset is
  // applied by the pipeline). A measurement of a sensor no plugin listens to is ignored.
  void push(const sod_measurement& measurement);  // any kind; payload copied
  void pushImu(const std::string& sensor, sod_time_ns t, const double gyro[3],
               const double acc[3]);
  void pushPointCloud(const std::string& sensor, const sod_point_cloud& cloud);
  void pushImage(const std::string& sensor, const sod_image_frame& frame);
  void pushWheel(const std::string& sensor, const sod_wheel_odometry& wheel);
  void pushGnss(const std::string& sensor, const sod_gnss_fix& fix);

  // Pull instead of callbacks: outputs are also queued (bounded, oldest dropped and counted)
  // when enablePolling(true) was called before start().
  void enablePolling(bool on);
  bool pollImuState(ImuState* out);
  bool pollKeyframe(Keyframe* out);
  bool pollHealth(HealthEvent* out);
  bool pollProduct(Product* out);

  // End of input: delivers what is pending, commits every factor, solves, flushes the window
  // (the remaining keyframes are emitted), stops the plugins. Idempotent.
  void finish();

  // Discards the window and the plugins' state and starts over (e.g. a bag restarted: the
  // clock jumped back). Keyframes already emitted stay emitted. Throws Error.
  void reset(const std::string& reason);

  // State.
  bool initialized() const;
  uint64_t imuSamples() const;
  uint64_t keyframeCount() const;
  std::vector<FactorCounts> factorCounts() const;
  std::vector<HealthEvent> healthEvents() const;
  CoreStats coreStats() const;

  // With Options::write_outputs: publishes trajectory.tum, trajectory_sd.csv, keyframes.tum,
  // keyframes.csv, report.json (and map.pcd with output.write_map) into the output directory
  // as one set (all or none, report.json last); calls finish() first. `extra_report_json` is a JSON
  // object merged into report.json's top level (e.g. a live node's latency figures). Throws Error.
  void writeOutputs(const std::string& extra_report_json = "{}");

  struct Impl;

 private:
  explicit Pipeline(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// "major.minor" of the plugin ABI the runtime was built with.
SUPERODOM_RUNTIME_API std::string abiVersion();

// Async-signal-safe: removes the unpublished output files of every pipeline of this process
// that is not publishing them right now, and the process's other uncommitted temporary files
// ("<file>.tmp.<pid>"), for a signal handler that then ends the process (e.g. on a second
// SIGINT). A set being published is completed by the next run instead.
SUPERODOM_RUNTIME_API void discardUnpublishedOutputs() noexcept;

}  // namespace runtime
}  // namespace superodom

#endif  // SUPERODOM_RUNTIME_HPP
