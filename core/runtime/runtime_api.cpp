// The public embedding API (superodom/runtime.hpp): a thin layer over the internal Pipeline that
// converts between the public plain types and the core's, applies the deployment's per-sensor
// time offsets (a file source does that for `superodom run`), keeps the poll queues and, when
// asked, the output files.
#include <superodom/runtime.hpp>

#include "core/config/deployment.h"
#include "core/estimator/outputs.h"
#include "core/io/measurement.h"
#include "core/runtime/map_accumulator.h"
#include "core/runtime/pipeline.h"

#define BOOST_DLL_USE_STD_FS
#include <boost/dll/runtime_symbol_info.hpp>

#include <chrono>
#include <cmath>
#include <deque>
#include <filesystem>
#include <iostream>
#include <mutex>

namespace superodom {
namespace runtime {

namespace {

namespace fs = std::filesystem;

int64_t steadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

ImuState toPublic(const NavState& x, const Matrix15d& P) {
  ImuState s;
  s.t = x.t;
  for (int i = 0; i < 3; ++i) {
    s.p_W[i] = x.p_W[i];
    s.v_W[i] = x.v_W[i];
    s.b_a[i] = x.b_a[i];
    s.b_g[i] = x.b_g[i];
  }
  s.q_WB[0] = x.q_WB.x();
  s.q_WB[1] = x.q_WB.y();
  s.q_WB[2] = x.q_WB.z();
  s.q_WB[3] = x.q_WB.w();
  // Row-major, as every covariance crossing superodom's public boundary.
  for (int r = 0; r < 15; ++r)
    for (int c = 0; c < 15; ++c) s.covariance[15 * r + c] = P(r, c);
  return s;
}

HealthEvent toPublic(const superodom::HealthEvent& e) { return {e.t, e.module, e.state, e.reason}; }

// Bounded queue for the poll interface: the oldest entry goes when it is full (counted).
template <class T>
struct PollQueue {
  explicit PollQueue(size_t cap) : capacity(cap) {}
  void push(const T& v) {
    std::lock_guard<std::mutex> lk(mu);
    if (q.size() >= capacity) {
      q.pop_front();
      ++dropped;
    }
    q.push_back(v);
  }
  bool pop(T* out) {
    std::lock_guard<std::mutex> lk(mu);
    if (q.empty()) return false;
    *out = std::move(q.front());
    q.pop_front();
    return true;
  }
  size_t capacity;
  std::mutex mu;
  std::deque<T> q;
  uint64_t dropped = 0;
};

// The plugin directory installed beside this library: <libdir>/superodom/plugins (both the
// build tree and the install layout), so a program embedding the runtime finds the in-tree
// plugins wherever the program itself lives.
std::string pluginDirBesideLibrary() {
  std::error_code ec;
  const fs::path self = boost::dll::this_line_location(ec);
  if (ec) return "";
  return (self.parent_path() / "superodom" / "plugins").string();
}

}  // namespace

struct Pipeline::Impl {
  Options options;
  Deployment deployment;
  std::unique_ptr<superodom::Pipeline> pipeline;
  std::map<std::string, sod_time_ns> offsets_ns;
  std::function<void(const ImuState&)> on_imu;
  std::function<void(const Keyframe&)> on_keyframe;
  std::function<void(const HealthEvent&)> on_health;
  std::function<void(const Product&)> on_product;
  bool polling = false;
  PollQueue<ImuState> imu_q{4096};
  PollQueue<Keyframe> kf_q{1024};
  PollQueue<HealthEvent> health_q{1024};
  PollQueue<Product> product_q{64};
  std::unique_ptr<OutputWriter> outputs;
  std::unique_ptr<MapAccumulator> map;
  std::string output_dir;
  bool started = false, written = false;
  int64_t start_steady_ns = 0;

  void push(Measurement m, int64_t arrival) {
    auto it = offsets_ns.find(m.sensor);
    if (it != offsets_ns.end()) m.t += it->second;
    pipeline->push(std::move(m), arrival);
  }
};

namespace {

std::unique_ptr<Pipeline::Impl> makeImpl(Deployment d, const Options& options) {
  auto impl = std::make_unique<Pipeline::Impl>();
  impl->options = options;
  if (!options.mode.empty()) {
    if (options.mode != "replay" && options.mode != "realtime")
      throw Error("Options::mode: expected \"replay\" or \"realtime\", got \"" + options.mode +
                  "\"");
    d.estimator.mode = options.mode;
  }
  const std::string beside = pluginDirBesideLibrary();
  if (!beside.empty()) d.plugin_paths.push_back(beside);
  impl->offsets_ns[d.imu.sensor] = static_cast<sod_time_ns>(std::llround(d.imu.time_offset_s * 1e9));
  for (const auto& [name, s] : d.sensors)
    impl->offsets_ns[name] = static_cast<sod_time_ns>(std::llround(s.time_offset_s * 1e9));
  impl->output_dir =
      options.output_directory.empty() ? d.output.directory : options.output_directory;

  PipelineOptions popt;
  popt.rate = options.rate;
  popt.verbose = options.verbose;
  popt.log = options.log ? options.log : [](const std::string& line) {
    std::cerr << line << "\n";
  };
  impl->deployment = d;
  try {
    impl->pipeline = std::make_unique<superodom::Pipeline>(d, popt);
  } catch (const std::exception& e) {
    throw Error(e.what());
  }
  return impl;
}

}  // namespace

std::unique_ptr<Pipeline> Pipeline::fromFile(const std::string& path, const Options& options) {
  try {
    return std::unique_ptr<Pipeline>(new Pipeline(makeImpl(loadDeployment(path), options)));
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(e.what());
  }
}

std::unique_ptr<Pipeline> Pipeline::fromJson(const std::string& text, const Options& options) {
  try {
    const std::string base =
        options.base_directory.empty() ? fs::current_path().string() : options.base_directory;
    return std::unique_ptr<Pipeline>(
        new Pipeline(makeImpl(parseDeployment(text, "(deployment JSON)", base), options)));
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(e.what());
  }
}

Pipeline::Pipeline(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Pipeline::~Pipeline() = default;

std::string Pipeline::name() const { return impl_->deployment.name; }
std::string Pipeline::imuSensor() const { return impl_->deployment.imu.sensor; }
std::vector<std::string> Pipeline::inputSensors() const {
  return impl_->pipeline->inputSensors();
}
std::string Pipeline::outputDirectory() const { return impl_->output_dir; }

void Pipeline::onImuState(std::function<void(const ImuState&)> cb) { impl_->on_imu = std::move(cb); }
void Pipeline::onKeyframe(std::function<void(const Keyframe&)> cb) {
  impl_->on_keyframe = std::move(cb);
}
void Pipeline::onHealth(std::function<void(const HealthEvent&)> cb) {
  impl_->on_health = std::move(cb);
}
void Pipeline::onProduct(std::function<void(const Product&)> cb) {
  impl_->on_product = std::move(cb);
}
void Pipeline::enablePolling(bool on) { impl_->polling = on; }

void Pipeline::start() {
  Impl& I = *impl_;
  if (I.started) return;
  try {
    if (I.options.write_outputs) {
      I.outputs = std::make_unique<OutputWriter>(
          I.output_dir, I.deployment.output.imu_rate_trajectory,
          I.options.log ? I.options.log
                        : [](const std::string& line) { std::cerr << line << "\n"; });
      if (I.deployment.output.write_map)
        I.map = std::make_unique<MapAccumulator>(I.deployment.output.map_voxel_m);
    }
    PipelineCallbacks cb;
    cb.imu_state = [&I](const NavState& x, const Matrix15d& P, const Eigen::Vector3d& gyro,
                        int64_t arrival) {
      if (I.outputs) I.outputs->imuState(x, P);
      if (!I.on_imu && !I.polling) return;
      ImuState s = toPublic(x, P);
      const Eigen::Vector3d omega = gyro - x.b_g;
      for (int i = 0; i < 3; ++i) s.omega_B[i] = omega[i];
      s.arrival_steady_ns = arrival;
      if (I.on_imu) I.on_imu(s);
      if (I.polling) I.imu_q.push(s);
    };
    cb.keyframe = [&I](const KeyframeRecord& k, uint64_t index) {
      if (I.outputs) I.outputs->keyframe(k);
      if (I.map) I.map->addKeyframe(k);
      if (!I.on_keyframe && !I.polling) return;
      Keyframe kf;
      kf.state = toPublic(k.state, k.covariance);
      kf.index = index;
      if (I.on_keyframe) I.on_keyframe(kf);
      if (I.polling) I.kf_q.push(kf);
    };
    cb.health = [&I](const superodom::HealthEvent& e) {
      if (I.on_health) I.on_health(toPublic(e));
      if (I.polling) I.health_q.push(toPublic(e));
    };
    cb.wants_product = [&I](const std::string& name) {
      return I.on_product || I.polling || (I.map && name == "registered_scan");
    };
    cb.product = [&I](const ProductRecord& r) {
      if (I.map) I.map->add(r);
      if (!I.on_product && !I.polling) return;
      Product p{r.plugin, r.name, r.frame, r.t, r.xyz, r.intensity};
      if (I.on_product) I.on_product(p);
      if (I.polling) I.product_q.push(p);
    };
    I.pipeline->setCallbacks(std::move(cb));
    I.pipeline->start();
  } catch (const std::exception& e) {
    throw Error(e.what());
  }
  I.started = true;
  I.start_steady_ns = steadyNowNs();
}

void Pipeline::push(const sod_measurement& m) {
  const int64_t arrival = steadyNowNs();
  Measurement owned;
  try {
    owned = measurementFromView(m);
  } catch (const std::exception& e) {
    throw Error(std::string("push: ") + e.what());
  }
  impl_->push(std::move(owned), arrival);
}

void Pipeline::pushImu(const std::string& sensor, sod_time_ns t, const double gyro[3],
                       const double acc[3]) {
  const int64_t arrival = steadyNowNs();
  Measurement m;
  m.kind = SOD_MEAS_IMU;
  m.sensor = sensor;
  m.t = t;
  for (int i = 0; i < 3; ++i) {
    m.imu.gyro[i] = gyro[i];
    m.imu.acc[i] = acc[i];
  }
  impl_->push(std::move(m), arrival);
}

namespace {
template <class Payload>
sod_measurement envelope(const std::string& sensor, sod_measurement_kind kind, const Payload& p) {
  sod_measurement m{};
  m.struct_size = sizeof(m);
  m.kind = kind;
  m.sensor = sensor.c_str();
  m.payload = &p;
  return m;
}
}  // namespace

void Pipeline::pushPointCloud(const std::string& sensor, const sod_point_cloud& c) {
  push(envelope(sensor, SOD_MEAS_POINT_CLOUD, c));
}
void Pipeline::pushImage(const std::string& sensor, const sod_image_frame& f) {
  push(envelope(sensor, SOD_MEAS_IMAGE, f));
}
void Pipeline::pushWheel(const std::string& sensor, const sod_wheel_odometry& w) {
  push(envelope(sensor, SOD_MEAS_WHEEL, w));
}
void Pipeline::pushGnss(const std::string& sensor, const sod_gnss_fix& g) {
  push(envelope(sensor, SOD_MEAS_GNSS, g));
}

bool Pipeline::pollImuState(ImuState* out) { return impl_->imu_q.pop(out); }
bool Pipeline::pollKeyframe(Keyframe* out) { return impl_->kf_q.pop(out); }
bool Pipeline::pollHealth(HealthEvent* out) { return impl_->health_q.pop(out); }
bool Pipeline::pollProduct(Product* out) { return impl_->product_q.pop(out); }

void Pipeline::finish() {
  try {
    impl_->pipeline->finish();
  } catch (const std::exception& e) {
    throw Error(e.what());
  }
}

void Pipeline::reset(const std::string& reason) {
  try {
    impl_->pipeline->reset(reason);
  } catch (const std::exception& e) {
    throw Error(e.what());
  }
}

bool Pipeline::initialized() const { return impl_->pipeline->estimator().initialized(); }
uint64_t Pipeline::imuSamples() const { return impl_->pipeline->imuSamples(); }
uint64_t Pipeline::keyframeCount() const {
  return impl_->pipeline->estimator().keyframeCount();
}

std::vector<FactorCounts> Pipeline::factorCounts() const {
  std::vector<FactorCounts> out;
  for (const auto& [name, c] : impl_->pipeline->estimator().factorCountsCopy()) {
    FactorCounts f;
    f.plugin = name;
    f.submitted = c.submitted;
    f.accepted = c.accepted;
    f.rejected = c.rejectedTotal();
    for (const auto& [reason, n] : c.rejected) f.rejected_by_reason.emplace_back(reason, n);
    out.push_back(std::move(f));
  }
  return out;
}

CoreStats Pipeline::coreStats() const {
  const superodom::Pipeline::CoreStats c = impl_->pipeline->coreStats();
  CoreStats s;
  s.steps = c.steps;
  s.merged_steps = c.merged_steps;
  s.max_lag_s = c.max_lag_s;
  for (const auto& [plugin, n] : c.skipped_behind) s.skipped_behind.emplace_back(plugin, n);
  return s;
}

std::vector<HealthEvent> Pipeline::healthEvents() const {
  std::vector<HealthEvent> out;
  for (const auto& e : impl_->pipeline->earlierEvents()) out.push_back(toPublic(e));
  for (const auto& e : impl_->pipeline->estimator().healthEventsFrom(0)) out.push_back(toPublic(e));
  return out;
}

void Pipeline::writeOutputs(const std::string& extra_report_json) {
  Impl& I = *impl_;
  if (!I.outputs) throw Error("writeOutputs: the pipeline was built without Options::write_outputs");
  if (I.written) return;
  try {
    I.pipeline->finish();
    const superodom::Pipeline& p = *I.pipeline;
    RunSummary summary;
    summary.deployment = I.deployment.name;
    summary.config = I.deployment.file;
    summary.mode = I.deployment.estimator.mode;
    summary.input = "pushed";
    summary.input_duration_s = static_cast<double>(p.lastTime() - p.firstTime()) * 1e-9;
    summary.wall_time_s = static_cast<double>(steadyNowNs() - I.start_steady_ns) * 1e-9;
    summary.measurements = p.measurements();
    summary.imu_samples = p.imuSamples();
    summary.plugins = p.provenance();
    if (p.realtime()) summary.core = p.coreStats();
    summary.extra_report_json = extra_report_json;
    if (I.map) I.outputs->addFile("map.pcd", I.map->pcd());
    I.outputs->finish(p.estimator(), summary);
  } catch (const std::exception& e) {
    throw Error(std::string("writeOutputs: ") + e.what());
  }
  I.written = true;
}

void discardUnpublishedOutputs() noexcept {
  discardUnpublishedOutputSets();
  removeUncommittedTempFiles();
}

std::string abiVersion() {
  return std::to_string(SOD_ABI_VERSION_MAJOR) + "." + std::to_string(SOD_ABI_VERSION_MINOR);
}

}  // namespace runtime
}  // namespace superodom
