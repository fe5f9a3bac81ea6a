#include "core/estimator/run.h"

#include "core/config/deployment.h"
#include "core/estimator/estimator.h"
#include "core/estimator/outputs.h"
#include "core/host/plugin_host.h"
#include "core/io/atomic_file.h"
#include "core/io/measurement.h"
#include "core/io/source.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <mutex>
#include <queue>
#include <sstream>
#include <thread>

namespace superodom {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The services each plugin instance sees: the estimator's, plus log printing.
class PluginServices : public HostServices {
 public:
  PluginServices(Estimator* est, std::ostream& err, bool verbose, std::mutex* log_mu)
      : est_(est), err_(err), verbose_(verbose), log_mu_(log_mu) {}
  void log(const std::string& plugin, sod_log_level level, const std::string& message) override {
    if (level < SOD_LOG_WARN && !verbose_) return;
    static const char* names[] = {"debug", "info", "warning", "error"};
    std::lock_guard<std::mutex> lk(*log_mu_);
    err_ << "\r[" << plugin << "] " << names[level] << ": " << message << "\n";
  }
  sod_status predictState(const std::string& p, sod_time_ns t, sod_imu_state* out) override {
    return est_->predictState(p, t, out);
  }
  sod_status preintegrate(const std::string& p, sod_time_ns t0, sod_time_ns t1,
                          sod_imu_delta* out) override {
    return est_->preintegrate(p, t0, t1, out);
  }
  sod_status submitFactor(const std::string& p, const sod_factor& f) override {
    return est_->submitFactor(p, f);
  }
  void factorRejected(const std::string& p, const sod_factor& f, const std::string& why) override {
    log(p, SOD_LOG_WARN, "factor rejected: " + why);
    est_->factorRejected(p, f, why);
  }
  void reportHealth(const std::string& p, sod_health_state s, sod_time_ns t,
                    const std::string& reason) override {
    est_->reportHealth(p, s, t, reason);
  }
  sod_status getExtrinsic(const std::string& p, const std::string& sensor, sod_pose* T) override {
    return est_->getExtrinsic(p, sensor, T);
  }

 private:
  Estimator* est_;
  std::ostream& err_;
  bool verbose_;
  std::mutex* log_mu_;
};

// A measurement waiting until the IMU has caught up with it.
struct Pending {
  sod_time_ns release;
  uint64_t sequence;
  std::shared_ptr<const Measurement> m;
  bool operator>(const Pending& o) const {
    return release != o.release ? release > o.release : sequence > o.sequence;
  }
};

// Real-time mode: one worker thread per plugin with its own queue.
class PluginWorker {
 public:
  PluginWorker(PluginInstance* inst, Estimator* est) : inst_(inst), est_(est) {
    thread_ = std::thread([this] { loop(); });
  }
  ~PluginWorker() { close(); }
  void push(std::shared_ptr<const Measurement> m) {
    {
      std::lock_guard<std::mutex> lk(mu_);
      queue_.push_back(std::move(m));
    }
    cv_.notify_one();
  }
  void close() {
    {
      std::lock_guard<std::mutex> lk(mu_);
      closed_ = true;
    }
    cv_.notify_one();
    if (thread_.joinable()) thread_.join();
  }
  size_t backlog() {
    std::lock_guard<std::mutex> lk(mu_);
    return queue_.size();
  }
  std::string error() {
    std::lock_guard<std::mutex> lk(mu_);
    return error_;
  }

 private:
  void loop() {
    for (;;) {
      std::shared_ptr<const Measurement> m;
      {
        std::unique_lock<std::mutex> lk(mu_);
        cv_.wait(lk, [&] { return closed_ || !queue_.empty(); });
        if (queue_.empty()) return;
        m = queue_.front();
        queue_.pop_front();
      }
      MeasurementView view(*m);
      std::string err;
      const auto t0 = Clock::now();
      if (inst_->process(*view.get(), &err) != SOD_OK)
        est_->addEvent(m->t, inst_->name(), "degraded", "measurement failed: " + err);
      est_->addTiming("plugin/" + inst_->name(), msSince(t0));
    }
  }
  PluginInstance* inst_;
  Estimator* est_;
  std::thread thread_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<const Measurement>> queue_;
  bool closed_ = false;
  std::string error_;
};

}  // namespace

int runDeployment(const RunOptions& opt, std::ostream& out, std::ostream& err) {
  const auto wall_start = Clock::now();
  Deployment d = loadDeployment(opt.config);
  if (!opt.input.empty()) d.source.path = opt.input;
  if (!opt.out_dir.empty()) d.output.directory = opt.out_dir;
  if (!opt.mode.empty()) d.estimator.mode = opt.mode;
  checkSourceExists(d);
  const bool realtime = d.estimator.mode == "realtime";

  // Sources apply each sensor's time offset; the IMU's own offset is in imu.time_offset_s.
  std::map<std::string, double> offsets;
  offsets[d.imu.sensor] = d.imu.time_offset_s;
  for (const auto& [name, s] : d.sensors) offsets[name] = s.time_offset_s;
  std::unique_ptr<Source> source = makeSource(d.source, offsets);

  Estimator est(d);
  std::mutex log_mu;
  PluginServices services(&est, err, opt.verbose, &log_mu);
  std::vector<std::unique_ptr<PluginInstance>> plugins;
  std::map<std::string, std::vector<size_t>> routes;  // sensor -> plugin indices
  std::vector<PluginProvenance> provenance;
  for (const auto& p : d.plugins) {
    if (!p.enabled) continue;
    auto lib = PluginLibrary::load(resolvePlugin(p.library, d.plugin_paths));
    const sod_plugin_descriptor& desc = lib->descriptor();
    provenance.push_back(pluginProvenance(p.name, desc.id ? desc.id : "",
                                          desc.version ? desc.version : "", lib->abiVersion(),
                                          lib->path()));
    est.registerPlugin(p.name, p.weighting);
    plugins.push_back(std::make_unique<PluginInstance>(lib, p.name, p.params_json, &services));
    for (const auto& in : p.inputs) routes[in].push_back(plugins.size() - 1);
  }
  {
    // Every sensor a plugin listens to must be delivered by the source.
    const auto have = source->sensors();
    for (const auto& [sensor, idx] : routes)
      if (std::find(have.begin(), have.end(), sensor) == have.end())
        throw std::runtime_error("sensor '" + sensor + "' (input of plugin '" +
                                 plugins[idx.front()]->name() +
                                 "') is not delivered by the source; it delivers: " + [&] {
                                   std::string s;
                                   for (const auto& h : have) s += (s.empty() ? "" : ", ") + h;
                                   return s;
                                 }());
  }
  for (auto& p : plugins) p->start();

  OutputWriter outputs(d.output.directory, d.output.imu_rate_trajectory);

  std::vector<std::unique_ptr<PluginWorker>> workers;
  if (realtime)
    for (auto& p : plugins) workers.push_back(std::make_unique<PluginWorker>(p.get(), &est));

  auto deliver = [&](const std::shared_ptr<const Measurement>& m) {
    auto r = routes.find(m->sensor);
    if (r == routes.end()) return;
    for (size_t i : r->second) {
      if (!plugins[i]->consumes(m->kind)) continue;
      if (realtime) {
        workers[i]->push(m);
        continue;
      }
      MeasurementView view(*m);
      std::string e;
      const auto t0 = Clock::now();
      if (plugins[i]->process(*view.get(), &e) != SOD_OK)
        est.addEvent(m->t, plugins[i]->name(), "degraded", "measurement failed: " + e);
      est.addTiming("plugin/" + plugins[i]->name(), msSince(t0));
    }
  };

  std::priority_queue<Pending, std::vector<Pending>, std::greater<Pending>> pending;
  uint64_t seq = 0, imu_count = 0, measurements = 0;
  const sod_time_ns lookahead = static_cast<sod_time_ns>(d.estimator.imu_lookahead_s * 1e9);
  const bool tty = !opt.quiet && isatty(STDERR_FILENO);
  auto last_progress = Clock::now();
  sod_time_ns first_t = 0, last_t = 0;
  const auto rt_start = Clock::now();
  auto last_solve = Clock::now();

  Measurement m;
  while (source->next(m)) {
    ++measurements;
    if (first_t == 0) first_t = m.t;
    last_t = std::max(last_t, m.t);
    if (realtime && opt.rate > 0) {
      // Pace the input to wall time.
      const auto due = rt_start + std::chrono::nanoseconds(static_cast<int64_t>(
                                      static_cast<double>(m.t - first_t) / opt.rate));
      std::this_thread::sleep_until(due);
    }
    if (m.kind == SOD_MEAS_IMU && m.sensor == d.imu.sensor) {
      ++imu_count;
      const Eigen::Vector3d acc(m.imu.acc[0], m.imu.acc[1], m.imu.acc[2]);
      const Eigen::Vector3d gyro(m.imu.gyro[0], m.imu.gyro[1], m.imu.gyro[2]);
      if (est.addImu(m.t, acc, gyro)) outputs.imuState(est.imuState(), est.imuCovariance());
      auto shared = std::make_shared<const Measurement>(m);
      if (routes.count(m.sensor)) deliver(shared);
      while (!pending.empty() && pending.top().release <= m.t) {
        deliver(pending.top().m);
        pending.pop();
      }
      if (!realtime) {
        est.update();
      } else if (opt.rate <= 0) {
        // As fast as possible: the input waits for the slowest plugin (backpressure), so no
        // plugin falls further behind the IMU than its own processing time.
        // The core then updates per IMU sample, as wall time no longer paces anything.
        for (auto& w : workers)
          while (w->backlog() > 0) std::this_thread::sleep_for(std::chrono::microseconds(20));
        est.update();
      } else if (msSince(last_solve) >= 20.0) {
        // Real-time: the core solves small batches at its own rate, whatever the plugins do.
        est.update();
        last_solve = Clock::now();
      }
    } else {
      sod_time_ns span = 0;
      if (m.kind == SOD_MEAS_POINT_CLOUD && !m.cloud.time_offset.empty())
        span = std::max<sod_time_ns>(
            0, *std::max_element(m.cloud.time_offset.begin(), m.cloud.time_offset.end()));
      pending.push({m.t + span + lookahead, seq++, std::make_shared<const Measurement>(m)});
    }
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
  while (!pending.empty()) {
    deliver(pending.top().m);
    pending.pop();
  }
  for (auto& w : workers) w->close();
  est.update();
  for (auto& p : plugins) {
    try {
      p->stop();
    } catch (const std::exception& e) {
      est.addEvent(last_t, p->name(), "failed", e.what());
    }
  }
  est.finish();
  if (tty) err << "\r" << std::string(60, ' ') << "\r";

  const double wall_s = msSince(wall_start) * 1e-3;
  const double input_s = static_cast<double>(last_t - first_t) * 1e-9;
  RunSummary summary;
  summary.deployment = d.name;
  summary.config = opt.config;
  summary.mode = d.estimator.mode;
  summary.input = d.source.path;
  summary.input_duration_s = input_s;
  summary.wall_time_s = wall_s;
  summary.measurements = measurements;
  summary.imu_samples = imu_count;
  summary.source_stats = source->stats();
  summary.plugins = provenance;
  outputs.finish(est, summary);

  out << "superodom run: " << (d.name.empty() ? opt.config : d.name) << ": " << std::fixed
      << std::setprecision(1) << input_s << " s of input in " << wall_s << " s ("
      << (wall_s > 0 ? input_s / wall_s : 0.0) << "x real time, " << d.estimator.mode << ")\n";
  out << "  imu: " << imu_count << " samples, " << est.keyframes().size() << " keyframes";
  if (!est.initialized()) out << " (NOT initialised: no usable IMU start)";
  out << "\n";
  for (const auto& [name, c] : est.factorCounts())
    out << "  factors " << name << ": " << c.submitted << " submitted, " << c.accepted
        << " accepted, " << c.rejectedTotal() << " rejected\n";
  out << "  health events: " << est.healthEvents().size() << "\n";
  if (!est.keyframes().empty()) {
    const NavState& x = est.keyframes().back().state;
    out << "  final position p_W = (" << std::setprecision(2) << x.p_W.x() << ", " << x.p_W.y()
        << ", " << x.p_W.z() << ") m; b_g = (" << std::setprecision(4) << x.b_g.x() << ", "
        << x.b_g.y() << ", " << x.b_g.z() << ") rad/s; b_a = (" << x.b_a.x() << ", " << x.b_a.y()
        << ", " << x.b_a.z() << ") m/s^2\n";
  }
  out << "  outputs: " << fs::path(d.output.directory).string() << "/{" << outputs.fileList()
      << "}\n";
  return est.initialized() ? 0 : 2;
}

}  // namespace superodom
