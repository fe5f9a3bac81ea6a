#include "core/runtime/pipeline.h"

#include "core/host/plugin_host.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <thread>

namespace superodom {

namespace {

using Clock = std::chrono::steady_clock;

int64_t steadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The shape of a log message: digits, signs and decimal points folded, so that "factor at
// t=123 rejected" and "factor at t=456 rejected" count as one message.
std::string messageShape(const std::string& m) {
  std::string s;
  s.reserve(m.size());
  for (char c : m) {
    const bool numeric = (c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' || c == 'e';
    if (numeric) {
      if (s.empty() || s.back() != '#') s += '#';
    } else {
      s += c;
    }
  }
  return s;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Host services: the estimator's, plus log printing with repetition folding and a rate limit,
// and products forwarded to the pipeline's callbacks.

struct Pipeline::Services : public HostServices {
  explicit Services(Pipeline* p) : pipeline(p) {}

  void log(const std::string& plugin, sod_log_level level, const std::string& message) override {
    if (level < SOD_LOG_WARN && !pipeline->options_.verbose) return;
    if (!pipeline->options_.log) return;
    static const char* names[] = {"debug", "info", "warning", "error"};
    std::string line;
    {
      std::lock_guard<std::mutex> lk(log_mu);
      // A warning or error is printed the first time its shape appears; repetitions are
      // counted and summarised by flushLogSummary(). Besides, no plugin prints more than
      // kMaxLinesPerSecond lines per level per second of wall time.
      if (level >= SOD_LOG_WARN) {
        auto& entry = repeats[{plugin, level, messageShape(message)}];
        if (entry.count++ > 0) return;
        entry.first = message;
      }
      auto& rate = rates[{plugin, level}];
      const auto now = Clock::now();
      if (now - rate.window_start > std::chrono::seconds(1)) {
        if (rate.suppressed > 0)
          line = "[" + plugin + "] " + names[level] + ": " + std::to_string(rate.suppressed) +
                 " lines suppressed (more than " + std::to_string(kMaxLinesPerSecond) +
                 " per second)\n";
        rate.window_start = now;
        rate.lines = 0;
        rate.suppressed = 0;
      }
      if (++rate.lines > kMaxLinesPerSecond) {
        ++rate.suppressed;
        ++suppressed_total;
        if (line.empty()) return;
      } else {
        line += "[" + plugin + "] " + names[level] + ": " + message;
      }
    }
    if (!line.empty() && line.back() == '\n') line.pop_back();
    pipeline->options_.log(line);
  }

  // One line per (plugin, level, shape) that repeated: its first text and the count.
  void flushLogSummary() {
    if (!pipeline->options_.log) return;
    std::vector<std::string> lines;
    {
      std::lock_guard<std::mutex> lk(log_mu);
      static const char* names[] = {"debug", "info", "warning", "error"};
      for (const auto& [key, entry] : repeats)
        if (entry.count > 1)
          lines.push_back("[" + std::get<0>(key) + "] " + names[std::get<1>(key)] + ": " +
                          std::to_string(entry.count - 1) + " more like: " + entry.first);
      repeats.clear();
    }
    for (const auto& l : lines) pipeline->options_.log(l);
  }

  sod_status predictState(const std::string& p, sod_time_ns t, sod_imu_state* out) override {
    return est()->predictState(p, t, out);
  }
  sod_status preintegrate(const std::string& p, sod_time_ns t0, sod_time_ns t1,
                          sod_imu_delta* out) override {
    return est()->preintegrate(p, t0, t1, out);
  }
  sod_status submitFactor(const std::string& p, const sod_factor& f) override {
    if (pipeline->realtime_) pipeline->recordSubmissionLag(p, f.t1);
    return est()->submitFactor(p, f);
  }
  void factorRejected(const std::string& p, const sod_factor& f, const std::string& why) override {
    log(p, SOD_LOG_WARN, "factor rejected: " + why);
    est()->factorRejected(p, f, why);
  }
  void reportHealth(const std::string& p, sod_health_state s, sod_time_ns t,
                    const std::string& reason) override {
    est()->reportHealth(p, s, t, reason);
  }
  sod_status getExtrinsic(const std::string& p, const std::string& sensor, sod_pose* T) override {
    return est()->getExtrinsic(p, sensor, T);
  }
  sod_status publishProduct(const std::string& plugin, const sod_product& p) override {
    const auto& cb = pipeline->callbacks_;
    if (!cb.product || (cb.wants_product && !cb.wants_product(p.name))) return SOD_UNAVAILABLE;
    if (p.num_points == 0) return SOD_OK;
    ProductRecord r;
    r.plugin = plugin;
    r.name = p.name;
    r.frame = p.frame;
    r.t = p.t;
    r.xyz.assign(p.xyz, p.xyz + 3u * p.num_points);
    if (p.intensity) r.intensity.assign(p.intensity, p.intensity + p.num_points);
    cb.product(r);
    return SOD_OK;
  }

  Estimator* est() const { return pipeline->estimator_.get(); }

  static constexpr int kMaxLinesPerSecond = 20;
  struct Repeat {
    uint64_t count = 0;
    std::string first;
  };
  struct Rate {
    Clock::time_point window_start{};
    int lines = 0;
    uint64_t suppressed = 0;
  };
  Pipeline* pipeline;
  std::mutex log_mu;
  std::map<std::tuple<std::string, int, std::string>, Repeat> repeats;
  std::map<std::pair<std::string, int>, Rate> rates;
  uint64_t suppressed_total = 0;
};

// ---------------------------------------------------------------------------------------------
// Real-time mode: one worker thread per plugin instance with its own queue.

class Pipeline::Worker {
 public:
  // `done` is called after each measurement with its stamp (the pipeline's in-flight count).
  Worker(PluginInstance* inst, Estimator* est, std::function<void(sod_time_ns)> done)
      : inst_(inst), est_(est), done_(std::move(done)) {
    thread_ = std::thread([this] { loop(); });
  }
  ~Worker() { close(); }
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
    return queue_.size() + (busy_ ? 1 : 0);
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
        busy_ = true;
      }
      // Nothing may escape a worker thread (it would call std::terminate): a failure of the
      // plugin or of the bookkeeping becomes a health event.
      try {
        MeasurementView view(*m);
        std::string err;
        const auto t0 = Clock::now();
        if (inst_->process(*view.get(), &err) != SOD_OK)
          est_->addEvent(m->t, inst_->name(), "degraded", "measurement failed: " + err);
        est_->addTiming("plugin/" + inst_->name(), msSince(t0));
      } catch (const std::exception& e) {
        est_->addEvent(m->t, inst_->name(), "failed", std::string("worker: ") + e.what());
      } catch (...) {
        est_->addEvent(m->t, inst_->name(), "failed", "worker: unknown exception");
      }
      done_(m->t);
      std::lock_guard<std::mutex> lk(mu_);
      busy_ = false;
    }
  }
  PluginInstance* inst_;
  Estimator* est_;
  std::function<void(sod_time_ns)> done_;
  std::thread thread_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<const Measurement>> queue_;
  bool closed_ = false, busy_ = false;
};

// A measurement waiting until the IMU has caught up with it.
struct Pipeline::Pending {
  sod_time_ns release;
  uint64_t sequence;
  std::shared_ptr<const Measurement> m;
  bool operator>(const Pending& o) const {
    return release != o.release ? release > o.release : sequence > o.sequence;
  }
};

// ---------------------------------------------------------------------------------------------

Pipeline::Pipeline(const Deployment& deployment, const PipelineOptions& options)
    : deployment_(deployment), options_(options) {
  realtime_ = deployment_.estimator.mode == "realtime";
  services_ = std::make_unique<Services>(this);
  build();
}

Pipeline::~Pipeline() {
  try {
    teardown();
  } catch (...) {
    // A plugin failing to stop during destruction has nobody left to tell.
  }
}

void Pipeline::build() {
  estimator_ = std::make_unique<Estimator>(deployment_);
  plugins_.clear();
  routes_.clear();
  provenance_.clear();
  for (const auto& p : deployment_.plugins) {
    if (!p.enabled) continue;
    auto lib = PluginLibrary::load(resolvePlugin(p.library, deployment_.plugin_paths));
    const sod_plugin_descriptor& desc = lib->descriptor();
    provenance_.push_back(pluginProvenance(p.name, desc.id ? desc.id : "",
                                           desc.version ? desc.version : "", lib->abiVersion(),
                                           lib->path()));
    estimator_->registerPlugin(p.name, p.weighting);
    plugins_.push_back(
        std::make_unique<PluginInstance>(lib, p.name, p.params_json, services_.get()));
    for (const auto& in : p.inputs) routes_[in].push_back(plugins_.size() - 1);
  }
}

void Pipeline::teardown() {
  for (auto& w : workers_) w->close();
  workers_.clear();
  {
    std::lock_guard<std::mutex> lk(in_flight_mu_);
    in_flight_.clear();
    submission_lags_.clear();
  }
  stopPlugins();
  plugins_.clear();
}

void Pipeline::stopPlugins() {
  for (auto& p : plugins_) {
    try {
      p->stop();
    } catch (const std::exception& e) {
      estimator_->addEvent(last_t_, p->name(), "failed", e.what());
    }
  }
}

void Pipeline::startPlugins() {
  for (auto& p : plugins_) p->start();
  startWorkers();
  last_solve_steady_ns_ = steadyNowNs();
}

std::vector<std::string> Pipeline::inputSensors() const {
  std::vector<std::string> s;
  for (const auto& [sensor, idx] : routes_) s.push_back(sensor);
  return s;
}

void Pipeline::requireSensors(const std::vector<std::string>& have) const {
  for (const auto& [sensor, idx] : routes_)
    if (std::find(have.begin(), have.end(), sensor) == have.end()) {
      std::string list;
      for (const auto& h : have) list += (list.empty() ? "" : ", ") + h;
      throw ConfigError("sensor '" + sensor + "' (input of plugin '" +
                        plugins_[idx.front()]->name() +
                        "') is not delivered by the source; it delivers: " + list);
    }
}

void Pipeline::setCallbacks(PipelineCallbacks callbacks) {
  std::lock_guard<std::mutex> lk(mu_);
  callbacks_ = std::move(callbacks);
}

void Pipeline::start() {
  std::lock_guard<std::mutex> lk(mu_);
  if (started_) return;
  startPlugins();
  started_ = true;
}

void Pipeline::startWorkers() {
  if (!realtime_) return;
  for (auto& p : plugins_)
    workers_.push_back(std::make_unique<Worker>(p.get(), estimator_.get(), [this](sod_time_ns t) {
      std::lock_guard<std::mutex> lk(in_flight_mu_);
      auto it = in_flight_.find(t);
      if (it != in_flight_.end()) in_flight_.erase(it);
    }));
}

void Pipeline::recordSubmissionLag(const std::string& plugin, sod_time_ns t1) {
  const sod_time_ns lag = std::max<sod_time_ns>(0, estimator_->imuTime() - t1);
  std::lock_guard<std::mutex> lk(in_flight_mu_);
  auto& recent = submission_lags_[plugin];
  recent.push_back(lag);
  if (recent.size() > kLagMemory) recent.pop_front();
}

sod_time_ns Pipeline::commitCap() {
  sod_time_ns cap = INT64_MAX;
  {
    std::lock_guard<std::mutex> lk(in_flight_mu_);
    if (!in_flight_.empty()) cap = *in_flight_.begin() - 1;
    // A plugin that hands its factors over some time after their stamp (a sliding-window
    // VIO emits a keyframe's factor frames later) holds the window back by the longest such
    // delay among its recent factors, plus a margin.
    for (const auto& [plugin, recent] : submission_lags_)
      if (!recent.empty())
        cap = std::min(cap, estimator_->imuTime() -
                                *std::max_element(recent.begin(), recent.end()) - kLagMarginNs);
  }
  for (const auto& p : pending_) cap = std::min(cap, p.m->t - 1);
  // A plugin that is this far behind the IMU no longer holds the window: its late factors are
  // rejected (counted as "late") rather than the estimate waiting for it without bound.
  const sod_time_ns floor = estimator_->imuTime() - kMaxCommitHoldNs;
  if (cap < floor) {
    if (!holding_too_long_)
      estimator_->addEvent(estimator_->imuTime(), "pipeline", "degraded",
                           "a plugin is more than " + std::to_string(kMaxCommitHoldNs / 1000000) +
                               " ms behind the IMU: factors are committed without waiting");
    holding_too_long_ = true;
    return floor;
  }
  if (holding_too_long_)
    estimator_->addEvent(estimator_->imuTime(), "pipeline", "ok", "plugins caught up");
  holding_too_long_ = false;
  return cap;
}

void Pipeline::deliver(const std::shared_ptr<const Measurement>& m) {
  auto r = routes_.find(m->sensor);
  if (r == routes_.end()) return;
  for (size_t i : r->second) {
    if (!plugins_[i]->consumes(m->kind)) continue;
    if (realtime_) {
      {
        std::lock_guard<std::mutex> lk(in_flight_mu_);
        in_flight_.insert(m->t);
      }
      workers_[i]->push(m);
      continue;
    }
    MeasurementView view(*m);
    std::string e;
    const auto t0 = Clock::now();
    if (plugins_[i]->process(*view.get(), &e) != SOD_OK)
      estimator_->addEvent(m->t, plugins_[i]->name(), "degraded", "measurement failed: " + e);
    estimator_->addTiming("plugin/" + plugins_[i]->name(), msSince(t0));
  }
}

void Pipeline::releasePending(sod_time_ns up_to) {
  while (!pending_.empty() && pending_.front().release <= up_to) {
    std::pop_heap(pending_.begin(), pending_.end(), std::greater<Pending>());
    Pending p = std::move(pending_.back());
    pending_.pop_back();
    deliver(p.m);
  }
}

void Pipeline::emitNewOutputs() {
  const auto& kfs = estimator_->keyframes();
  while (keyframes_emitted_ < kfs.size()) {
    if (callbacks_.keyframe) callbacks_.keyframe(kfs[keyframes_emitted_], keyframes_emitted_);
    ++keyframes_emitted_;
  }
  if (callbacks_.health) {
    for (const auto& e : estimator_->healthEventsFrom(events_emitted_)) {
      callbacks_.health(e);
      ++events_emitted_;
    }
  }
}

void Pipeline::push(Measurement m, int64_t arrival_steady_ns) {
  std::lock_guard<std::mutex> lk(mu_);
  if (!started_ || finished_) return;
  ++measurements_;
  if (first_t_ == 0) first_t_ = m.t;
  last_t_ = std::max(last_t_, m.t);
  if (m.kind == SOD_MEAS_IMU && m.sensor == deployment_.imu.sensor) {
    ++imu_count_;
    const Eigen::Vector3d acc(m.imu.acc[0], m.imu.acc[1], m.imu.acc[2]);
    const Eigen::Vector3d gyro(m.imu.gyro[0], m.imu.gyro[1], m.imu.gyro[2]);
    if (estimator_->addImu(m.t, acc, gyro) && callbacks_.imu_state)
      callbacks_.imu_state(estimator_->imuState(), estimator_->imuCovariance(), gyro,
                           arrival_steady_ns);
    const sod_time_ns t = m.t;
    if (routes_.count(m.sensor)) deliver(std::make_shared<const Measurement>(std::move(m)));
    releasePending(t);
    if (!realtime_) {
      estimator_->update();
    } else if (options_.rate <= 0) {
      // As fast as possible: the input waits for the slowest plugin (backpressure), so no
      // plugin falls further behind the IMU than its own processing time; the core then
      // updates per IMU sample, as wall time no longer paces anything.
      for (auto& w : workers_)
        while (w->backlog() > 0) std::this_thread::sleep_for(std::chrono::microseconds(20));
      estimator_->update(commitCap());
    } else if (steadyNowNs() - last_solve_steady_ns_ >= 20'000'000) {
      // Real time: the core solves small batches at its own rate, whatever the plugins do,
      // but never commits past a measurement a plugin is still working on (its factors would
      // arrive late and be lost).
      estimator_->update(commitCap());
      last_solve_steady_ns_ = steadyNowNs();
    }
    emitNewOutputs();
    return;
  }
  // Released once the IMU has passed the stamp, plus the sweep's own span for a point cloud
  // (its points are deskewed with the IMU prediction up to the last point), plus
  // imu_lookahead_s.
  sod_time_ns span = 0;
  if (m.kind == SOD_MEAS_POINT_CLOUD && !m.cloud.time_offset.empty())
    span = std::max<sod_time_ns>(
        0, *std::max_element(m.cloud.time_offset.begin(), m.cloud.time_offset.end()));
  const sod_time_ns lookahead =
      static_cast<sod_time_ns>(deployment_.estimator.imu_lookahead_s * 1e9);
  const sod_time_ns release = m.t + span + lookahead;
  pending_.push_back({release, sequence_++, std::make_shared<const Measurement>(std::move(m))});
  std::push_heap(pending_.begin(), pending_.end(), std::greater<Pending>());
}

void Pipeline::finish() {
  std::lock_guard<std::mutex> lk(mu_);
  if (finished_ || !started_) return;
  finished_ = true;
  releasePending(INT64_MAX);
  for (auto& w : workers_) w->close();
  estimator_->update();
  stopPlugins();
  estimator_->finish();
  emitNewOutputs();
  services_->flushLogSummary();
}

void Pipeline::reset(const std::string& reason) {
  std::lock_guard<std::mutex> lk(mu_);
  teardown();
  pending_.clear();
  for (const auto& e : estimator_->healthEvents()) earlier_events_.push_back(e);
  ++resets_;
  HealthEvent ev{last_t_, "pipeline", "degraded", "reset: " + reason};
  earlier_events_.push_back(ev);
  if (callbacks_.health) callbacks_.health(ev);
  events_emitted_ = 0;
  keyframes_emitted_ = 0;
  first_t_ = last_t_ = 0;
  build();
  if (started_) startPlugins();
  finished_ = false;
}

}  // namespace superodom
