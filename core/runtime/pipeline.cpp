#include "core/runtime/pipeline.h"

#include "core/host/plugin_host.h"
#include "core/host/plugin_process.h"
#include "core/io/source.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <limits>
#include <thread>

namespace superodom {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The shape of a log message: numbers (digits with their signs, decimal points and exponents)
// folded, so that "factor at t=123 rejected" and "factor at t=4.5e-3 rejected" count as one
// message.
std::string messageShape(const std::string& m) {
  std::string s;
  s.reserve(m.size());
  auto digit = [&](size_t i) { return i < m.size() && m[i] >= '0' && m[i] <= '9'; };
  for (size_t i = 0; i < m.size(); ++i) {
    const char c = m[i];
    const bool in_number = !s.empty() && s.back() == '#';
    const bool numeric =
        digit(i) || ((c == '.' || c == '-' || c == '+') && digit(i + 1)) ||
        (in_number && c == '.') ||
        (in_number && (c == 'e' || c == 'E') &&
         (digit(i + 1) || ((m[i + 1] == '-' || m[i + 1] == '+') && digit(i + 2))));
    if (numeric) {
      if (!in_number) s += '#';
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
        // At most kMaxShapes kinds of message are told apart per plugin and level (a plugin
        // whose every line differs would otherwise grow this without bound); the others are
        // only counted, and rate-limited below.
        const std::string shape = messageShape(message);
        auto it = repeats.find({plugin, level, shape});
        if (it != repeats.end()) {
          ++it->second.count;
          return;
        }
        uint64_t& kinds = shape_kinds[{plugin, level}];
        if (kinds < kMaxShapes) {
          ++kinds;
          repeats[{plugin, level, shape}] = Repeat{1, message};
        } else {
          ++untracked[{plugin, level}];
        }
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

  // One line per (plugin, level, shape) that repeated: its first text and the count, the
  // kMaxSummaryLines most frequent per plugin and level, then one line for the rest.
  void flushLogSummary() {
    if (!pipeline->options_.log) return;
    std::vector<std::string> lines;
    {
      std::lock_guard<std::mutex> lk(log_mu);
      static const char* names[] = {"debug", "info", "warning", "error"};
      std::map<std::pair<std::string, int>, std::vector<const std::pair<const Key, Repeat>*>> by;
      for (const auto& e : repeats)
        if (e.second.count > 1) by[{std::get<0>(e.first), std::get<1>(e.first)}].push_back(&e);
      for (auto& [who, list] : by) {
        std::stable_sort(list.begin(), list.end(),
                         [](auto* a, auto* b) { return a->second.count > b->second.count; });
        const std::string prefix = "[" + who.first + "] " + names[who.second] + ": ";
        uint64_t rest_lines = 0, rest_kinds = 0;
        for (size_t k = 0; k < list.size(); ++k) {
          if (k < kMaxSummaryLines)
            lines.push_back(prefix + std::to_string(list[k]->second.count - 1) +
                            " more like: " + list[k]->second.first);
          else
            rest_lines += list[k]->second.count - 1, ++rest_kinds;
        }
        if (rest_kinds > 0)
          lines.push_back(prefix + std::to_string(rest_lines) + " more of " +
                          std::to_string(rest_kinds) + " other repeated messages");
      }
      for (const auto& [who, n] : untracked)
        lines.push_back("[" + who.first + "] " + names[who.second] + ": " + std::to_string(n) +
                        " lines of more than " + std::to_string(kMaxShapes) +
                        " different messages, not summarised");
      repeats.clear();
      shape_kinds.clear();
      untracked.clear();
    }
    for (const auto& l : lines) pipeline->options_.log(l);
  }

  // Stepped real time: the plugins work at the core's step, which the IMU odometry is ahead of;
  // the estimator answers as it would in replay at that step (not initialised yet, if it was
  // initialised by a later sample).
  sod_time_ns asOf() const {
    return pipeline->stepped() ? pipeline->stepTime() : std::numeric_limits<sod_time_ns>::max();
  }
  sod_status predictState(const std::string&, sod_time_ns t, sod_imu_state* out) override {
    return est()->predictStateAsOf(asOf(), t, out);
  }
  sod_status preintegrate(const std::string&, sod_time_ns t0, sod_time_ns t1,
                          sod_imu_delta* out) override {
    return est()->preintegrateAsOf(asOf(), t0, t1, out);
  }
  sod_status submitFactor(const std::string& p, const sod_factor& f) override {
    return est()->submitFactorAsOf(asOf(), p, f);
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
  static constexpr uint64_t kMaxShapes = 64;         // kinds of message per plugin and level
  static constexpr size_t kMaxSummaryLines = 10;      // per plugin and level
  struct Repeat {
    uint64_t count = 0;
    std::string first;
  };
  using Key = std::tuple<std::string, int, std::string>;
  struct Rate {
    Clock::time_point window_start{};
    int lines = 0;
    uint64_t suppressed = 0;
  };
  Pipeline* pipeline;
  std::mutex log_mu;
  std::map<Key, Repeat> repeats;
  std::map<std::pair<std::string, int>, uint64_t> shape_kinds, untracked;
  std::map<std::pair<std::string, int>, Rate> rates;
  uint64_t suppressed_total = 0;
};

// ---------------------------------------------------------------------------------------------
// Real-time mode: one worker thread per plugin instance with its own queue.

class Pipeline::Worker {
 public:
  // `call` hands one measurement to the worker's plugin (Pipeline::callPlugin, contained);
  // the worker tells `pipeline` after each measurement (its in-flight count) and asks it before
  // each whether the plugin is too far behind to process it.
  Worker(std::function<void(const Measurement&)> call, Estimator* est, std::string name,
         Pipeline* pipeline)
      : call_(std::move(call)), est_(est), name_(std::move(name)), pipeline_(pipeline) {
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
        if (!pipeline_->skipBehind(name_, *m)) call_(*m);
      } catch (const std::exception& e) {
        est_->addEvent(m->t, name_, "failed", std::string("worker: ") + e.what());
      } catch (...) {
        est_->addEvent(m->t, name_, "failed", "worker: unknown exception");
      }
      {
        std::lock_guard<std::mutex> lk(mu_);
        busy_ = false;
      }
      pipeline_->workerDone(m->t);
    }
  }
  std::function<void(const Measurement&)> call_;
  Estimator* est_;
  std::string name_;
  Pipeline* pipeline_;
  std::thread thread_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<const Measurement>> queue_;
  bool closed_ = false, busy_ = false;
};

// ---------------------------------------------------------------------------------------------
// Containment: each plugin instance's failures, restarts and call times. Touched only by the
// thread that owns the instance's calls (the pushing thread in replay, its worker in real time).

struct Pipeline::PluginRun {
  const PluginConfig* config = nullptr;     // in deployment_.plugins
  ProcessPluginInstance* process = nullptr;  // isolation "process", else null
  bool failed = false;    // dead, not (yet) restarted
  sod_time_ns retry_at = 0;
  int restarts = 0, failures = 0;
  std::string last_failure;
  struct Sensor {
    sod_time_ns last_t = 0;
    std::deque<sod_time_ns> intervals;  // recent input intervals [ns]
    std::deque<double> recent_ms;       // recent call times [ms]
    uint64_t calls = 0, over_budget = 0;
    double max_ms = 0, budget_ms = 0;
    bool slow = false;  // reported degraded, not yet back within its budget
    uint64_t slow_events = 0;
  };
  std::map<std::string, Sensor> sensors;
};

namespace {
// A plugin is slow when the median of its last kBudgetWindow calls of one sensor exceeds the
// budget; the automatic budget is kAutoBudgetPeriods input periods of that sensor (the median
// of its last kBudgetWindow stamp intervals).
constexpr size_t kBudgetWindow = 20;
constexpr double kAutoBudgetPeriods = 2.0;
// A single call longer than the larger of these is reported at once [ms, budgets].
constexpr double kSingleCallLimitMs = 1000.0;
constexpr double kSingleCallBudgets = 10.0;
// A crashed out-of-process plugin is restarted after 1 s of input time, doubling per restart.
constexpr sod_time_ns kRestartBackoffNs = 1'000'000'000;

template <class T>
T medianOf(const std::deque<T>& d) {
  std::vector<T> v(d.begin(), d.end());
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string fmtMs(double ms) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.1f", ms);
  return b;
}

std::string fmtS(sod_time_ns ns) {
  char b[32];
  std::snprintf(b, sizeof(b), "%g", static_cast<double>(ns) * 1e-9);
  return b;
}
}  // namespace

// A measurement waiting until the IMU has caught up with it.
struct Pipeline::Pending {
  sod_time_ns release;
  uint64_t sequence;
  sod_time_ns imu_at_push;  // the newest IMU sample pushed before it (0: none)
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
  if (stepped()) {
    // A sensor whose time offset is below the IMU's stamps its messages later than the IMU
    // stamps the same moment, so they arrive that much later: the Husky's wheel twist (-0.3 s)
    // comes 0.3 s of IMU after its host time. The core steps that far behind the IMU, so that
    // it finds such a message pending where replay's time-sorted input has it.
    for (const auto& [sensor, idx] : routes_) {
      auto s = deployment_.sensors.find(sensor);
      if (s == deployment_.sensors.end()) continue;
      const double late_s = deployment_.imu.time_offset_s - s->second.time_offset_s;
      hold_ns_ = std::max(hold_ns_, static_cast<sod_time_ns>(std::llround(late_s * 1e9)));
    }
  }
}

Pipeline::~Pipeline() {
  try {
    stopCore();
    teardown();
  } catch (...) {
    // A plugin failing to stop during destruction has nobody left to tell.
  }
}

void Pipeline::build() {
  estimator_ = std::make_unique<Estimator>(deployment_);
  plugins_.clear();
  runs_.clear();
  routes_.clear();
  provenance_.clear();
  for (const auto& p : deployment_.plugins) {
    if (!p.enabled) continue;
    const auto path = resolvePlugin(p.library, deployment_.plugin_paths);
    auto run = std::make_unique<PluginRun>();
    run->config = &p;
    if (p.isolation == "process") {
      // The library is loaded in the child only: a crash in its static constructors is the
      // child's too.
      estimator_->registerPlugin(p.name, p.weighting);
      ProcessPluginOptions opt;
      opt.call_timeout_s = p.call_timeout_s;
      auto inst =
          std::make_unique<ProcessPluginInstance>(path, p.name, p.params_json, services_.get(), opt);
      run->process = inst.get();
      const PluginInfo& info = inst->info();
      provenance_.push_back(
          pluginProvenance(p.name, info.id, info.version, info.abiVersion(), info.path));
      plugins_.push_back(std::move(inst));
    } else {
      auto lib = PluginLibrary::load(path);
      const PluginInfo& info = lib->info();
      provenance_.push_back(
          pluginProvenance(p.name, info.id, info.version, info.abiVersion(), info.path));
      estimator_->registerPlugin(p.name, p.weighting);
      plugins_.push_back(
          std::make_unique<PluginInstance>(lib, p.name, p.params_json, services_.get()));
    }
    runs_.push_back(std::move(run));
    for (const auto& in : p.inputs) routes_[in].push_back(plugins_.size() - 1);
  }
}

void Pipeline::teardown() {
  for (auto& w : workers_) w->close();
  workers_.clear();
  {
    std::lock_guard<std::mutex> lk(in_flight_mu_);
    in_flight_.clear();
    arrival_lags_.clear();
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
  startCore();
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

void Pipeline::requireStreamKinds(const Source& source) const {
  std::map<std::string, std::string> left_of;  // stereo right camera -> its left
  for (const auto& [left, right] : deployment_.source.stereo_pairs) left_of[right] = left;
  for (const auto& [sensor, s] : source.streamKinds()) {
    const std::string stream =
        s.origin + " (sensor '" + sensor + "') carries " + s.type_name + ", ";
    if (sensor == deployment_.imu.sensor) {
      if (s.kind != SOD_MEAS_IMU)
        throw ConfigError(stream + "but it feeds the IMU (/imu/sensor): expected " +
                          source.typeNamesOf(SOD_MEAS_IMU));
      continue;
    }
    // A stereo right view reaches its left camera's plugins.
    const auto l = left_of.find(sensor);
    const auto r = routes_.find(l == left_of.end() ? sensor : l->second);
    if (r == routes_.end()) continue;  // read but used by no plugin
    uint32_t consumed = 0;
    std::string names;
    for (size_t i : r->second) {
      consumed |= plugins_[i]->info().consumes;
      names += (names.empty() ? "'" : ", '") + plugins_[i]->name() + "'";
    }
    if (!(consumed & s.kind))
      throw ConfigError(
          stream + "which reaches no plugin: " + (r->second.size() > 1 ? "plugins " : "plugin ") +
          names + " consume" + (r->second.size() > 1 ? " " : "s ") +
          measurementKindNames(consumed) + "; expected " + source.typeNamesOf(consumed));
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
  for (size_t i = 0; i < plugins_.size(); ++i)
    workers_.push_back(std::make_unique<Worker>(
        [this, i](const Measurement& m) { callPlugin(i, m); }, estimator_.get(),
        plugins_[i]->name(), this));
}

void Pipeline::workerDone(sod_time_ns t) {
  std::lock_guard<std::mutex> lk(in_flight_mu_);
  auto it = in_flight_.find(t);
  if (it != in_flight_.end()) in_flight_.erase(it);
  if (in_flight_.empty()) idle_cv_.notify_all();
}

bool Pipeline::skipBehind(const std::string& plugin, const Measurement& m) {
  if (m.kind == SOD_MEAS_IMU) return false;
  // A plugin slower than its input would otherwise fall further behind for good: what it gets
  // this long after the IMU has passed is skipped (its factors could no longer hold the window
  // back, kMaxCommitHoldNs) so that it gets back to the present. Counted, with a health event
  // when it starts and when it ends.
  const bool behind = presentNs() - m.t > kMaxCommitHoldNs;
  std::lock_guard<std::mutex> lk(stats_mu_);
  bool& was = behind_[plugin];
  if (behind) {
    ++core_stats_.skipped_behind[plugin];
    if (!was)
      estimator_->addEvent(m.t, "pipeline", "degraded",
                           "plugin " + plugin + " gets measurements more than " +
                               std::to_string(kMaxCommitHoldNs / 1000000) +
                               " ms behind the IMU (it cannot keep up, or they arrived late): "
                               "skipped until it catches up");
  } else if (was) {
    estimator_->addEvent(m.t, "pipeline", "ok", "plugin " + plugin + " caught up");
  }
  was = behind;
  return behind;
}

Pipeline::CoreStats Pipeline::coreStats() const {
  std::lock_guard<std::mutex> lk(stats_mu_);
  return core_stats_;
}

void Pipeline::startCore() {
  if (!stepped() || core_.joinable()) return;
  core_stop_ = false;
  core_ = std::thread([this] { coreLoop(); });
}

void Pipeline::stopCore() {
  if (!core_.joinable()) return;
  {
    std::lock_guard<std::mutex> lk(mu_);
    core_stop_ = true;
  }
  core_cv_.notify_all();
  core_.join();
}

void Pipeline::waitForWorkers() {
  const sod_time_ns start = presentNs();
  std::unique_lock<std::mutex> lk(in_flight_mu_);
  while (!in_flight_.empty()) {
    // A plugin this far behind the IMU, and still busy after the IMU moved on by kMaxCoreLagNs,
    // no longer holds the core back (commitCap then commits without waiting for it, and its
    // worker skips what is too old). What merely arrived that late is skipped at once.
    const sod_time_ns now = presentNs();
    if (now - *in_flight_.begin() > kMaxCommitHoldNs && now - start > kMaxCoreLagNs) return;
    idle_cv_.wait_for(lk, std::chrono::milliseconds(10));
  }
}

void Pipeline::coreLoop() {
  // One step per integrated IMU sample, in order, as push() does in replay: the sample to the
  // plugins that consume it, then the measurements its stamp releases among those pushed before
  // the IMU was hold_ns_ past it; the workers process them; then the window commits up to the
  // step's horizon and solves. A step is taken once the IMU is hold_ns_ past it (a sensor the
  // deployment declares late by that much has then delivered what precedes it), so what a step
  // releases depends only on the order of the pushes, not on when the core gets to it. The
  // pushing threads meanwhile integrate and emit newer samples: only the core waits for the
  // plugins and the solve.
  struct Work {
    sod_time_ns t = 0;
    std::vector<std::shared_ptr<const Measurement>> deliver;
    sod_time_ns pending_cap = INT64_MAX;
    size_t steps = 0;
  };
  for (;;) {
    std::vector<Work> work;
    {
      std::unique_lock<std::mutex> lk(mu_);
      auto due = [&] {
        return !steps_.empty() && (core_stop_ || steps_.front().t + hold_ns_ <= newest_imu_push_t_);
      };
      core_cv_.wait(lk, [&] { return core_stop_ || due(); });
      if (steps_.empty()) return;
      std::deque<Step> steps;
      while (due()) {
        steps.push_back(std::move(steps_.front()));
        steps_.pop_front();
      }
      // Behind by more than kMaxCoreLagNs (a slow solve, a plugin that took long): the queued
      // samples are stepped together, with one solve, so the core gets back to the present.
      const sod_time_ns lag = std::max<sod_time_ns>(
          0, std::min(newest_imu_push_t_ - hold_ns_, steps.back().t) - steps.front().t);
      const bool merge = lag > kMaxCoreLagNs;
      for (Step& st : steps) {
        if (work.empty() || !merge) work.emplace_back();
        Work& w = work.back();
        w.t = st.t;
        ++w.steps;
        if (st.imu) w.deliver.push_back(std::move(st.imu));
        // Released: pushed before this sample, and passed by it; in (release, push) order.
        std::vector<Pending> out;
        for (size_t i = 0; i < pending_.size();) {
          if (pending_[i].imu_at_push < st.t + hold_ns_ && pending_[i].release <= st.t) {
            out.push_back(std::move(pending_[i]));
            pending_[i] = std::move(pending_.back());
            pending_.pop_back();
          } else {
            ++i;
          }
        }
        std::sort(out.begin(), out.end(), [](const Pending& a, const Pending& b) { return b > a; });
        for (auto& p : out) w.deliver.push_back(std::move(p.m));
        w.pending_cap = INT64_MAX;
        for (const auto& p : pending_)
          if (p.imu_at_push < st.t + hold_ns_) w.pending_cap = std::min(w.pending_cap, p.m->t - 1);
      }
      std::make_heap(pending_.begin(), pending_.end(), std::greater<Pending>());
      std::lock_guard<std::mutex> sl(stats_mu_);
      core_stats_.max_lag_s = std::max(core_stats_.max_lag_s, static_cast<double>(lag) * 1e-9);
      if (merge) core_stats_.merged_steps += steps.size();
    }
    for (Work& w : work) {
      try {
        step_t_ = w.t;
        for (const auto& m : w.deliver) deliver(m);
        if (!w.deliver.empty()) waitForWorkers();
        estimator_->update(std::min(w.t - estimator_->commitLagNs(), commitCap(w.pending_cap)));
        emitNewOutputs();
      } catch (const std::exception& e) {
        // Nothing may escape the core thread: the failure is a health event, the IMU odometry
        // goes on.
        estimator_->addEvent(w.t, "pipeline", "failed", std::string("core: ") + e.what());
      }
      std::lock_guard<std::mutex> sl(stats_mu_);
      core_stats_.steps += w.steps;
    }
  }
}

sod_time_ns Pipeline::stepTime() const {
  return stepped() ? step_t_.load() : estimator_->imuTime();
}

void Pipeline::callPlugin(size_t i, const Measurement& m) {
  PluginRun& run = *runs_[i];
  PluginHandle& plugin = *plugins_[i];
  if (run.failed && !restartDue(i, m.t)) return;
  MeasurementView view(m);
  std::string e;
  const auto t0 = Clock::now();
  const sod_status st = plugin.process(*view.get(), &e);
  const double ms = msSince(t0);
  if (!plugin.alive()) {
    estimator_->addTiming("plugin/" + plugin.name(), ms);
    pluginDied(i, m.t);
    return;
  }
  if (st != SOD_OK)
    estimator_->addEvent(m.t, plugin.name(), "degraded", "measurement failed: " + e);
  estimator_->addTiming("plugin/" + plugin.name(), ms);
  checkBudget(i, m, ms);
}

void Pipeline::pluginDied(size_t i, sod_time_ns t) {
  PluginRun& run = *runs_[i];
  const PluginConfig& cfg = *run.config;
  run.failed = true;
  ++run.failures;
  run.last_failure = plugins_[i]->failure();
  std::string reason = run.last_failure;
  if (cfg.restart && run.restarts < cfg.max_restarts) {
    const sod_time_ns backoff = kRestartBackoffNs << std::min(run.restarts, 20);
    run.retry_at = t + backoff;
    reason += "; restart " + std::to_string(run.restarts + 1) + " of " +
              std::to_string(cfg.max_restarts) + " after " + fmtS(backoff) + " s of input";
  } else if (cfg.restart) {
    reason += "; no restart left (max_restarts " + std::to_string(cfg.max_restarts) +
              "): the other plugins carry on";
  } else {
    reason += "; not restarted (restart: false): the other plugins carry on";
  }
  estimator_->addEvent(t, cfg.name, "failed", reason);
  services_->log(cfg.name, SOD_LOG_ERROR, "failed: " + reason);
}

bool Pipeline::restartDue(size_t i, sod_time_ns t) {
  PluginRun& run = *runs_[i];
  const PluginConfig& cfg = *run.config;
  // Due in input time, so that a replay restarts at the same measurement every run.
  if (!run.process || !cfg.restart || run.restarts >= cfg.max_restarts || t < run.retry_at)
    return false;
  ++run.restarts;
  const std::string which =
      "restart " + std::to_string(run.restarts) + " of " + std::to_string(cfg.max_restarts);
  try {
    run.process->restart();
  } catch (const std::exception& e) {
    run.last_failure = e.what();
    std::string reason = which + " failed: " + run.last_failure;
    if (run.restarts < cfg.max_restarts) {
      const sod_time_ns backoff = kRestartBackoffNs << std::min(run.restarts, 20);
      run.retry_at = t + backoff;
      reason += "; next after " + fmtS(backoff) + " s of input";
    }
    estimator_->addEvent(t, cfg.name, "failed", reason);
    services_->log(cfg.name, SOD_LOG_ERROR, reason);
    return false;
  }
  run.failed = false;
  const std::string reason = "plugin process restarted (" + which + ") after: " + run.last_failure;
  estimator_->addEvent(t, cfg.name, "ok", reason);
  services_->log(cfg.name, SOD_LOG_WARN, reason);
  return true;
}

void Pipeline::checkBudget(size_t i, const Measurement& m, double ms) {
  PluginRun& run = *runs_[i];
  PluginRun::Sensor& s = run.sensors[m.sensor];
  if (s.last_t != 0 && m.t > s.last_t) {
    s.intervals.push_back(m.t - s.last_t);
    if (s.intervals.size() > kBudgetWindow) s.intervals.pop_front();
  }
  s.last_t = m.t;
  const bool automatic = !(run.config->budget_ms > 0);
  if (!automatic)
    s.budget_ms = run.config->budget_ms;
  else if (!s.intervals.empty())
    s.budget_ms = kAutoBudgetPeriods * static_cast<double>(medianOf(s.intervals)) * 1e-6;
  ++s.calls;
  s.max_ms = std::max(s.max_ms, ms);
  if (s.budget_ms > 0 && ms > s.budget_ms) ++s.over_budget;
  s.recent_ms.push_back(ms);
  if (s.recent_ms.size() > kBudgetWindow) s.recent_ms.pop_front();
  if (!(s.budget_ms > 0)) return;
  const std::string budget =
      fmtMs(s.budget_ms) + " ms (" +
      (automatic ? "twice the input period of " + fmtMs(s.budget_ms / kAutoBudgetPeriods) +
                       " ms; deployment key budget_ms"
                 : std::string("budget_ms")) +
      ")";
  auto degrade = [&](const std::string& reason) {
    s.slow = true;
    ++s.slow_events;
    estimator_->addEvent(m.t, run.config->name, "degraded", reason);
    services_->log(run.config->name, SOD_LOG_WARN, reason);
  };
  // One call far over the budget is reported at once (a plugin that sleeps seconds per
  // measurement is not left unreported for a whole window of calls).
  const double single_limit_ms = std::max(kSingleCallLimitMs, kSingleCallBudgets * s.budget_ms);
  if (!s.slow && ms > single_limit_ms) {
    degrade("slower than its budget: one '" + m.sensor + "' measurement took " + fmtMs(ms) +
            " ms (over " + fmtMs(single_limit_ms) + " ms); budget " + budget);
    return;
  }
  if (s.recent_ms.size() < kBudgetWindow) return;
  const double med = medianOf(s.recent_ms);
  if (!s.slow && med > s.budget_ms) {
    degrade("slower than its budget: median " + fmtMs(med) + " ms per '" + m.sensor +
            "' measurement over the last " + std::to_string(kBudgetWindow) + " > " + budget);
  } else if (s.slow && med <= s.budget_ms) {
    s.slow = false;
    estimator_->addEvent(m.t, run.config->name, "ok",
                         "within its budget again: median " + fmtMs(med) + " ms per '" +
                             m.sensor + "' measurement <= " + budget);
  }
}

std::string Pipeline::pluginCallsJson() const {
  nlohmann::json j = nlohmann::json::object();
  for (size_t i = 0; i < runs_.size(); ++i) {
    const PluginRun& run = *runs_[i];
    nlohmann::json sensors = nlohmann::json::object();
    for (const auto& [name, s] : run.sensors)
      sensors[name] = {{"calls", s.calls},
                       {"over_budget", s.over_budget},
                       {"budget_ms", s.budget_ms},
                       {"max_ms", s.max_ms},
                       {"slow_events", s.slow_events}};
    j[run.config->name] = {{"isolation", run.config->isolation},
                           {"state", run.failed ? "failed" : "ok"},
                           {"failures", run.failures},
                           {"restarts", run.restarts},
                           {"last_failure", run.last_failure},
                           {"sensors", sensors}};
  }
  return nlohmann::json{{"plugin_calls", j}}.dump();
}

sod_time_ns Pipeline::presentNs() const { return estimator_->imuTime() - hold_ns_; }

void Pipeline::recordArrivalLag(const std::string& sensor, sod_time_ns t) {
  // How far past the stamp the core is, at the least, when it gets the measurement: the newest
  // IMU sample when it arrived, minus the hold. Zero or less for a measurement in time (its
  // step is still ahead of the core), so only lateness the deployment does not declare counts.
  const sod_time_ns lag = newest_imu_push_t_ - hold_ns_ - t;
  std::lock_guard<std::mutex> lk(in_flight_mu_);
  auto& recent = arrival_lags_[sensor];
  recent.push_back(lag);
  if (recent.size() > kLagMemory) recent.pop_front();
}

sod_time_ns Pipeline::pendingCap() const {
  sod_time_ns cap = INT64_MAX;
  for (const auto& p : pending_) cap = std::min(cap, p.m->t - 1);
  return cap;
}

sod_time_ns Pipeline::commitCap(sod_time_ns pending_cap) {
  sod_time_ns cap = pending_cap;
  {
    std::lock_guard<std::mutex> lk(in_flight_mu_);
    if (!in_flight_.empty()) cap = std::min(cap, *in_flight_.begin() - 1);
    // A sensor whose messages reach the core after it has stepped past their stamps (more
    // latency than the deployment declares: a LiDAR driver that publishes a sweep 0.45 s after
    // its stamp) holds the window back by the longest such delay among its recent messages,
    // plus a margin, so that the next one's factors still find their span uncommitted. A
    // message in time does not bind (the commit lag is longer than the margin), and replay's
    // time-ordered input never does.
    for (const auto& [sensor, recent] : arrival_lags_)
      if (!recent.empty())
        cap = std::min(cap,
                       stepTime() - *std::max_element(recent.begin(), recent.end()) - kLagMarginNs);
  }
  // A plugin that is this far behind the IMU no longer holds the window: its late factors are
  // rejected (counted as "late") rather than the estimate waiting for it without bound.
  const sod_time_ns floor = presentNs() - kMaxCommitHoldNs;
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
    callPlugin(i, *m);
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
  for (const KeyframeRecord& k : estimator_->takeKeyframes()) {
    if (callbacks_.keyframe) callbacks_.keyframe(k, keyframes_emitted_);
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
    if (stepped()) {
      // The core thread takes it from here (coreLoop); estimator_->addImu dropped a sample
      // that went backwards, and the core's steps only go forward.
      if (!steps_.empty() && t <= steps_.back().t) return;
      newest_imu_push_t_ = t;
      steps_.push_back({t, routes_.count(m.sensor)
                               ? std::make_shared<const Measurement>(std::move(m))
                               : nullptr});
      core_cv_.notify_one();
      return;
    }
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
      estimator_->update(commitCap(pendingCap()));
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
  if (realtime_) recordArrivalLag(m.sensor, m.t);
  pending_.push_back({release, sequence_++, newest_imu_push_t_,
                      std::make_shared<const Measurement>(std::move(m))});
  std::push_heap(pending_.begin(), pending_.end(), std::greater<Pending>());
}

void Pipeline::finish() {
  {
    std::lock_guard<std::mutex> lk(mu_);
    if (finished_ || !started_) return;
    finished_ = true;  // later pushes are ignored
  }
  stopCore();  // steps what is queued first
  std::lock_guard<std::mutex> lk(mu_);
  releasePending(INT64_MAX);
  for (auto& w : workers_) w->close();
  estimator_->update();
  stopPlugins();
  estimator_->finish();
  emitNewOutputs();
  services_->flushLogSummary();
}

void Pipeline::reset(const std::string& reason) {
  {
    std::lock_guard<std::mutex> lk(mu_);
    steps_.clear();  // the previous run's: not stepped
  }
  stopCore();
  std::lock_guard<std::mutex> lk(mu_);
  teardown();
  pending_.clear();
  steps_.clear();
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
