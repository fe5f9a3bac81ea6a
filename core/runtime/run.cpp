#include "core/runtime/run.h"

#include "core/config/deployment.h"
#include "core/estimator/estimator.h"
#include "core/estimator/outputs.h"
#include "core/host/plugin_host.h"
#include "core/io/atomic_file.h"
#include "core/io/measurement.h"
#include "core/io/source.h"
#include "core/ros2/rosbag2_reader.h"
#include "core/runtime/map_accumulator.h"
#include "core/runtime/pipeline.h"
#include "core/runtime/stop_signals.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <mutex>
#include <thread>

namespace superodom {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

}  // namespace

int runDeployment(const RunOptions& opt, std::ostream& out, std::ostream& err) {
  const auto wall_start = Clock::now();
  Deployment d = loadDeployment(opt.config);
  if (!opt.input.empty()) {
    d.source.path = opt.input;
    // A bag given on the command line may be of the other ROS than the deployment's: the bag
    // decides (the same deployment replays a recording in either form).
    if (d.source.type == "rosbag" || d.source.type == "rosbag2") {
      d.source.type = ros2::isRos2Bag(opt.input) ? "rosbag2" : "rosbag";
    }
  }
  if (!opt.out_dir.empty()) d.output.directory = opt.out_dir;
  if (!opt.mode.empty()) d.estimator.mode = opt.mode;
  checkSourceExists(d);
  const bool realtime = d.estimator.mode == "realtime";

  // Sources apply each sensor's time offset; the IMU's own offset is in imu.time_offset_s.
  std::map<std::string, double> offsets;
  offsets[d.imu.sensor] = d.imu.time_offset_s;
  for (const auto& [name, s] : d.sensors) offsets[name] = s.time_offset_s;
  std::unique_ptr<Source> source = makeSource(d.source, offsets);
  // What the source noticed while opening the input (e.g. EuRoC rows it had to sort) is said
  // now, not only in report.json.
  for (const std::string& e : source->stats().events)
    if (e.rfind("warning: ", 0) == 0) err << "superodom run: " << e << "\n";

  // Plugin logs share the console with the progress line: one mutex for both.
  std::mutex log_mu;
  PipelineOptions popt;
  popt.rate = opt.rate;
  popt.verbose = opt.verbose;
  popt.log = [&](const std::string& line) {
    std::lock_guard<std::mutex> lk(log_mu);
    err << "\r" << line << "\n";
  };
  Pipeline pipeline(d, popt);
  pipeline.requireSensors(source->sensors());
  pipeline.requireStreamKinds(*source);

  // SIGINT/SIGTERM stop the input; the window is flushed and the outputs written as at the end.
  StopSignals stop;
  OutputWriter outputs(d.output.directory, d.output.imu_rate_trajectory, popt.log);
  std::unique_ptr<MapAccumulator> map;
  if (d.output.write_map) map = std::make_unique<MapAccumulator>(d.output.map_voxel_m);
  PipelineCallbacks callbacks;
  callbacks.imu_state = [&](const NavState& x, const Matrix15d& P, const Eigen::Vector3d&,
                            int64_t) {
    outputs.imuState(x, P);
  };
  callbacks.keyframe = [&](const KeyframeRecord& k, uint64_t) {
    outputs.keyframe(k);
    if (map) map->addKeyframe(k);
  };
  if (map) {
    callbacks.wants_product = [](const std::string& name) { return name == "registered_scan"; };
    callbacks.product = [&](const ProductRecord& p) { map->add(p); };
  }
  pipeline.setCallbacks(std::move(callbacks));
  pipeline.start();

  const bool tty = !opt.quiet && isatty(STDERR_FILENO);
  auto last_progress = Clock::now();
  sod_time_ns first_t = 0, last_t = 0;
  const auto rt_start = Clock::now();

  Measurement m;
  bool input_ended = false;
  while (!stop.requested()) {
    if (!source->next(m)) {
      input_ended = true;
      break;
    }
    if (first_t == 0) first_t = m.t;
    last_t = std::max(last_t, m.t);
    if (realtime && opt.rate > 0) {
      // Pace the input to wall time (a stop request ends the wait; this sample still goes in).
      const auto due = rt_start + std::chrono::nanoseconds(static_cast<int64_t>(
                                      static_cast<double>(m.t - first_t) / opt.rate));
      stop.sleepUntil(due);
    }
    pipeline.push(std::move(m));
    m = Measurement();
    if (tty && msSince(last_progress) > 500.0) {
      last_progress = Clock::now();
      const double in_s = static_cast<double>(last_t - first_t) * 1e-9;
      const double wall_s = msSince(wall_start) * 1e-3;
      std::lock_guard<std::mutex> lk(log_mu);
      err << "\r[" << std::setw(3) << static_cast<int>(100.0 * source->progress()) << "%] "
          << std::fixed << std::setprecision(1) << in_s << " s of input, "
          << (wall_s > 0 ? in_s / wall_s : 0.0) << "x real time   " << std::flush;
    }
  }
  const int stop_signal = input_ended ? 0 : stop.signal();
  if (stop_signal != 0) {
    source->stop();
    std::lock_guard<std::mutex> lk(log_mu);
    err << "\rsuperodom run: " << signalName(stop_signal) << ": input stopped at t = " << std::fixed
        << std::setprecision(3) << static_cast<double>(last_t) * 1e-9 << " s ("
        << std::setprecision(1) << static_cast<double>(last_t - first_t) * 1e-9
        << " s of input); flushing the window and writing the outputs (again to abort)\n";
  }
  pipeline.finish();
  if (tty) err << "\r" << std::string(60, ' ') << "\r";
  const Estimator& est = pipeline.estimator();

  const double wall_s = msSince(wall_start) * 1e-3;
  const double input_s = static_cast<double>(last_t - first_t) * 1e-9;
  RunSummary summary;
  summary.deployment = d.name;
  summary.config = opt.config;
  summary.mode = d.estimator.mode;
  summary.input = d.source.path;
  summary.input_duration_s = input_s;
  summary.wall_time_s = wall_s;
  summary.measurements = pipeline.measurements();
  summary.imu_samples = pipeline.imuSamples();
  summary.interrupted = stop_signal != 0;
  if (summary.interrupted) {
    summary.interrupted_by = signalName(stop_signal);
    summary.input_time_reached = last_t;
  }
  summary.source_stats = source->stats();
  summary.plugins = pipeline.provenance();
  summary.extra_report_json = pipeline.pluginCallsJson();
  if (pipeline.realtime()) summary.core = pipeline.coreStats();
  if (map) outputs.addFile("map.pcd", map->pcd());
  outputs.finish(est, summary);

  out << "superodom run: " << (d.name.empty() ? opt.config : d.name) << ": " << std::fixed
      << std::setprecision(1) << input_s << " s of input in " << wall_s << " s ("
      << (wall_s > 0 ? input_s / wall_s : 0.0) << "x real time, " << d.estimator.mode << ")\n";
  out << "  imu: " << pipeline.imuSamples() << " samples, " << est.keyframeCount()
      << " keyframes";
  if (!est.initialized()) out << " (NOT initialised: no usable IMU start)";
  out << "\n";
  for (const auto& [name, c] : est.factorCounts()) {
    // One line per plugin, its rejections by reason (e.g. before_init: expected, and not
    // warned about while running).
    out << "  factors " << name << ": " << c.submitted << " submitted, " << c.accepted
        << " accepted, " << c.rejectedTotal() << " rejected";
    std::string reasons;
    for (const auto& [reason, n] : c.rejected)
      if (n > 0) reasons += (reasons.empty() ? "" : ", ") + reason + " " + std::to_string(n);
    if (!reasons.empty()) out << " (" << reasons << ")";
    out << "\n";
  }
  out << "  health events: " << est.healthEvents().size() << "\n";
  if (const auto last = est.lastKeyframe()) {
    const NavState& x = last->state;
    out << "  final position p_W = (" << std::setprecision(2) << x.p_W.x() << ", " << x.p_W.y()
        << ", " << x.p_W.z() << ") m; b_g = (" << std::setprecision(4) << x.b_g.x() << ", "
        << x.b_g.y() << ", " << x.b_g.z() << ") rad/s; b_a = (" << x.b_a.x() << ", " << x.b_a.y()
        << ", " << x.b_a.z() << ") m/s^2\n";
  }
  if (map)
    out << "  map: " << map->size() << " points (voxel " << d.output.map_voxel_m << " m) from "
        << map->scans() << " registered scans, " << map->scansUnplaced() << " not placed\n";
  out << "  outputs: " << fs::path(d.output.directory).string() << "/{" << outputs.fileList()
      << "}\n";
  if (stop_signal != 0) {
    out << "  interrupted by " << signalName(stop_signal) << " at t = " << std::setprecision(3)
        << static_cast<double>(last_t) * 1e-9 << " s (report.json: \"interrupted\": true)\n";
    return 128 + stop_signal;
  }
  return est.initialized() ? 0 : 2;
}

}  // namespace superodom
