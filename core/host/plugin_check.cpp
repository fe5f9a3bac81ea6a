#include "core/host/plugin_check.h"

#include "core/host/plugin_host.h"
#include "core/host/plugin_process.h"
#include "core/io/measurement.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <cstring>
#include <map>
#include <mutex>
#include <ostream>
#include <sstream>
#include <thread>

namespace superodom {
namespace {

constexpr double kGravity = 9.81;
constexpr sod_time_ns kStart = 1'000'000'000;  // 1 s, so no time is zero or negative

double seconds(sod_time_ns t) { return static_cast<double>(t - kStart) * 1e-9; }

// The synthetic motion: a gentle planar S-curve with a slow yaw and a small heave, smooth
// (analytic derivatives) so the IMU stream is exactly consistent with the poses.
struct Motion {
  Eigen::Vector3d p(double t) const {
    return {0.6 * t, 0.5 * std::sin(0.4 * t), 0.05 * std::sin(0.9 * t)};
  }
  Eigen::Vector3d v(double t) const {
    return {0.6, 0.2 * std::cos(0.4 * t), 0.045 * std::cos(0.9 * t)};
  }
  Eigen::Vector3d a(double t) const {
    return {0.0, -0.08 * std::sin(0.4 * t), -0.0405 * std::sin(0.9 * t)};
  }
  double yaw(double t) const { return 0.15 * t + 0.1 * std::sin(0.5 * t); }
  double yawRate(double t) const { return 0.15 + 0.05 * std::cos(0.5 * t); }
  Eigen::Quaterniond q(double t) const {
    return Eigen::Quaterniond(Eigen::AngleAxisd(yaw(t), Eigen::Vector3d::UnitZ()));
  }
};

// Axis-aligned box room [-5, 15] x [-6, 6] x [-1.5, 2.5] m with a pillar, seen from inside.
double castRay(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_range) {
  double best = max_range;
  const Eigen::Vector3d lo(-5, -6, -1.5), hi(15, 6, 2.5);
  for (int i = 0; i < 3; ++i) {
    if (std::abs(d[i]) < 1e-12) continue;
    for (double wall : {lo[i], hi[i]}) {
      const double s = (wall - o[i]) / d[i];
      if (s > 1e-6 && s < best) best = s;
    }
  }
  // A square pillar at x in [4, 4.6], y in [2, 2.6] gives the scene some structure.
  const Eigen::Vector3d plo(4, 2, -1.5), phi(4.6, 2.6, 2.5);
  double t0 = 0, t1 = best;
  bool hit = true;
  for (int i = 0; i < 3 && hit; ++i) {
    if (std::abs(d[i]) < 1e-12) {
      if (o[i] < plo[i] || o[i] > phi[i]) hit = false;
      continue;
    }
    double a = (plo[i] - o[i]) / d[i], b = (phi[i] - o[i]) / d[i];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    if (t0 > t1) hit = false;
  }
  if (hit && t0 > 1e-6 && t0 < best) best = t0;
  return best;
}

uint8_t texture(const Eigen::Vector3d& x) {
  const int cx = static_cast<int>(std::floor(x.x() * 2)),
            cy = static_cast<int>(std::floor(x.y() * 2)),
            cz = static_cast<int>(std::floor(x.z() * 2));
  const int checker = (cx + cy + cz) & 1;
  const double stripes = 0.5 + 0.5 * std::sin(3.1 * x.x() + 1.7 * x.y() + 2.3 * x.z());
  return static_cast<uint8_t>(40 + 120 * checker + 80 * stripes);
}

std::vector<Measurement> synthesize(uint32_t consumes, double duration_s) {
  Motion mo;
  std::vector<Measurement> out;
  const sod_time_ns end = kStart + static_cast<sod_time_ns>(duration_s * 1e9);
  const Eigen::Vector3d g_W(0, 0, -kGravity);
  // IMU at 200 Hz.
  for (sod_time_ns t = kStart; t <= end && (consumes & SOD_MEAS_IMU); t += 5'000'000) {
    Measurement m;
    m.kind = SOD_MEAS_IMU;
    m.sensor = "imu";
    m.t = t;
    const double s = seconds(t);
    const Eigen::Vector3d f_B = mo.q(s).inverse() * (mo.a(s) - g_W);
    for (int i = 0; i < 3; ++i) {
      m.imu.acc[i] = f_B[i];
      m.imu.gyro[i] = i == 2 ? mo.yawRate(s) : 0.0;
    }
    out.push_back(std::move(m));
  }
  // Spinning 16-ring LiDAR at 10 Hz, 1 deg azimuth, points in the sensor (= body) frame cast
  // from the pose at each point's firing time (motion distortion included).
  for (sod_time_ns t = kStart; t + 100'000'000 <= end && (consumes & SOD_MEAS_POINT_CLOUD);
       t += 100'000'000) {
    Measurement m;
    m.kind = SOD_MEAS_POINT_CLOUD;
    m.sensor = "lidar";
    m.t = t;
    for (int az = 0; az < 360; ++az) {
      const sod_time_ns dt = static_cast<sod_time_ns>(az) * 100'000'000 / 360;
      const double s = seconds(t + dt);
      const Eigen::Quaterniond q = mo.q(s);
      const Eigen::Vector3d o = mo.p(s);
      for (int ring = 0; ring < 16; ++ring) {
        const double el = (-15.0 + 2.0 * ring) * M_PI / 180.0, a = az * M_PI / 180.0;
        const Eigen::Vector3d d_B(std::cos(el) * std::cos(a), std::cos(el) * std::sin(a),
                                  std::sin(el));
        const double r = castRay(o, q * d_B, 60.0);
        if (r >= 60.0) continue;
        const Eigen::Vector3d x = d_B * r;
        for (int i = 0; i < 3; ++i) m.cloud.xyz.push_back(static_cast<float>(x[i]));
        m.cloud.time_offset.push_back(dt);
        m.cloud.ring.push_back(static_cast<uint16_t>(ring));
        m.cloud.intensity.push_back(static_cast<float>(texture(o + q * x)));
      }
    }
    out.push_back(std::move(m));
  }
  // Forward-looking pinhole camera at 20 Hz, 320x240 mono8 (camera z along body x).
  for (sod_time_ns t = kStart; t <= end && (consumes & SOD_MEAS_IMAGE); t += 50'000'000) {
    Measurement m;
    m.kind = SOD_MEAS_IMAGE;
    m.sensor = "camera";
    m.t = t;
    ImageData img;
    img.width = 320;
    img.height = 240;
    img.stride = 320;
    img.encoding = SOD_IMAGE_MONO8;
    img.data.resize(img.stride * img.height);
    const double s = seconds(t);
    const Eigen::Matrix3d R_B_C = (Eigen::Matrix3d() << 0, 0, 1, -1, 0, 0, 0, -1, 0).finished();
    const Eigen::Quaterniond q = mo.q(s);
    const Eigen::Vector3d o = mo.p(s);
    for (uint32_t v = 0; v < img.height; ++v) {
      for (uint32_t u = 0; u < img.width; ++u) {
        const Eigen::Vector3d d_C((u - 160.0) / 200.0, (v - 120.0) / 200.0, 1.0);
        const Eigen::Vector3d d_W = q * (R_B_C * d_C.normalized());
        const double r = castRay(o, d_W, 60.0);
        img.data[v * img.stride + u] = texture(o + d_W * r);
      }
    }
    m.images.push_back(std::move(img));
    out.push_back(std::move(m));
  }
  // Wheel body twist at 20 Hz (the wheel frame is the body frame here).
  for (sod_time_ns t = kStart; t <= end && (consumes & SOD_MEAS_WHEEL); t += 50'000'000) {
    Measurement m;
    m.kind = SOD_MEAS_WHEEL;
    m.sensor = "wheel";
    m.t = t;
    const double s = seconds(t);
    const Eigen::Vector3d v_B = mo.q(s).inverse() * mo.v(s);
    for (int i = 0; i < 3; ++i) m.wheel.linear[i] = v_B[i];
    m.wheel.angular[2] = mo.yawRate(s);
    for (int i = 0; i < 6; ++i) m.wheel.covariance[i * 6 + i] = 1e-3;
    out.push_back(std::move(m));
  }
  // GNSS at 5 Hz around a fixed origin (small-area spherical approximation is ample here).
  for (sod_time_ns t = kStart; t <= end && (consumes & SOD_MEAS_GNSS); t += 200'000'000) {
    Measurement m;
    m.kind = SOD_MEAS_GNSS;
    m.sensor = "gnss";
    m.t = t;
    const Eigen::Vector3d p = mo.p(seconds(t));
    const double R = 6378137.0, lat0 = 42.0, lon0 = -71.0;
    m.gnss.status = SOD_GNSS_FIX;
    m.gnss.latitude_deg = lat0 + p.y() / R * 180.0 / M_PI;
    m.gnss.longitude_deg = lon0 + p.x() / (R * std::cos(lat0 * M_PI / 180.0)) * 180.0 / M_PI;
    m.gnss.altitude_m = 100.0 + p.z();
    m.gnss.position_covariance[0] = m.gnss.position_covariance[4] = 0.25;
    m.gnss.position_covariance[8] = 1.0;
    m.gnss.covariance_type = SOD_GNSS_COV_DIAGONAL_KNOWN;
    out.push_back(std::move(m));
  }
  for (sod_time_ns t = kStart; t <= end && (consumes & SOD_MEAS_GENERIC); t += 100'000'000) {
    Measurement m;
    m.kind = SOD_MEAS_GENERIC;
    m.sensor = "generic";
    m.t = t;
    m.generic.type_name = "superodom_check/Counter";
    const uint64_t k = static_cast<uint64_t>(t);
    m.generic.bytes.resize(sizeof(k));
    std::memcpy(m.generic.bytes.data(), &k, sizeof(k));
    out.push_back(std::move(m));
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Measurement& a, const Measurement& b) { return a.t < b.t; });
  return out;
}

// A host that answers from the true motion and records everything the plugin does.
class CheckHost : public HostServices {
 public:
  void log(const std::string&, sod_log_level level, const std::string& message) override {
    std::lock_guard<std::mutex> lk(mu_);
    ++log_lines_;
    log_bytes_ += message.size();
    // Kept for the product check; a flood is counted, not stored.
    if (level >= SOD_LOG_WARN && warnings_.size() < 10000) warnings_.push_back(message);
  }
  sod_status predictState(const std::string&, sod_time_ns t, sod_imu_state* out) override {
    const double s = seconds(t);
    const Eigen::Vector3d p = mo_.p(s), v = mo_.v(s);
    const Eigen::Quaterniond q = mo_.q(s);
    for (int i = 0; i < 3; ++i) {
      out->p_W[i] = p[i];
      out->v_W[i] = v[i];
    }
    out->q_WB[0] = q.x();
    out->q_WB[1] = q.y();
    out->q_WB[2] = q.z();
    out->q_WB[3] = q.w();
    out->t = t;
    const double var[5] = {1e-4, 1e-5, 1e-4, 1e-4, 1e-6};
    for (int i = 0; i < 15; ++i) out->covariance[i * 15 + i] = var[i / 3];
    return SOD_OK;
  }
  sod_status preintegrate(const std::string&, sod_time_ns t0, sod_time_ns t1,
                          sod_imu_delta* out) override {
    if (!(t0 < t1)) return SOD_INVALID_ARGUMENT;
    // Exact deltas from the true motion (zero biases), by the definition in the SDK header.
    const double s0 = seconds(t0), s1 = seconds(t1), dt = s1 - s0;
    const Eigen::Vector3d g(0, 0, -kGravity);
    const Eigen::Quaterniond q0 = mo_.q(s0), q1 = mo_.q(s1);
    const Eigen::Vector3d alpha =
        q0.inverse() * (mo_.p(s1) - mo_.p(s0) - mo_.v(s0) * dt - 0.5 * g * dt * dt);
    const Eigen::Vector3d beta = q0.inverse() * (mo_.v(s1) - mo_.v(s0) - g * dt);
    const Eigen::Quaterniond gamma = q0.inverse() * q1;
    out->t0 = t0;
    out->t1 = t1;
    for (int i = 0; i < 3; ++i) {
      out->alpha[i] = alpha[i];
      out->beta[i] = beta[i];
      out->gravity_W[i] = g[i];
    }
    out->gamma[0] = gamma.x();
    out->gamma[1] = gamma.y();
    out->gamma[2] = gamma.z();
    out->gamma[3] = gamma.w();
    for (int i = 0; i < 9; ++i) out->covariance[i * 9 + i] = 1e-6 * dt;
    // First-order bias Jacobians of the ideal integral: d alpha/d b_a = -dt^2/2 I etc.
    for (int i = 0; i < 3; ++i) {
      out->d_alpha_d_ba[i * 3 + i] = -0.5 * dt * dt;
      out->d_beta_d_ba[i * 3 + i] = -dt;
      out->d_gamma_d_bg[i * 3 + i] = -dt;
    }
    return SOD_OK;
  }
  sod_status submitFactor(const std::string&, const sod_factor& f) override {
    std::lock_guard<std::mutex> lk(mu_);
    factors_.push_back(f);
    return SOD_OK;
  }
  void factorRejected(const std::string&, const sod_factor& f, const std::string& why) override {
    std::lock_guard<std::mutex> lk(mu_);
    rejected_.push_back("kind " + std::to_string(f.kind) + " at t1=" + std::to_string(f.t1) + ": " +
                        why);
  }
  void reportHealth(const std::string&, sod_health_state, sod_time_ns,
                    const std::string&) override {
    std::lock_guard<std::mutex> lk(mu_);
    ++health_reports_;
  }
  sod_status getExtrinsic(const std::string&, const std::string& sensor, sod_pose* T) override {
    static const char* known[] = {"imu", "lidar", "camera", "camera/1", "wheel", "gnss", "generic"};
    if (std::none_of(std::begin(known), std::end(known),
                     [&](const char* k) { return sensor == k; }))
      return SOD_INVALID_ARGUMENT;
    std::memset(T, 0, sizeof(*T));
    if (sensor == "camera" || sensor == "camera/1") {
      // R_B_C: camera z forward along body x, camera x to body -y, camera y to body -z.
      const Eigen::Matrix3d R = (Eigen::Matrix3d() << 0, 0, 1, -1, 0, 0, 0, -1, 0).finished();
      const Eigen::Quaterniond q(R);
      T->rotation[0] = q.x();
      T->rotation[1] = q.y();
      T->rotation[2] = q.z();
      T->rotation[3] = q.w();
      if (sensor == "camera/1") T->translation[1] = -0.1;
    } else {
      T->rotation[3] = 1.0;
    }
    return SOD_OK;
  }

  // ABI 1.2: the check consumes every product name, so a plugin builds all it offers.
  sod_status publishProduct(const std::string&, const sod_product& p) override {
    if (p.num_points == 0) return SOD_OK;  // "is anybody interested?"
    std::lock_guard<std::mutex> lk(mu_);
    const std::string frame = p.frame;
    static const char* sensors[] = {"imu", "lidar", "camera", "camera/1", "wheel", "gnss",
                                    "generic"};
    const bool known = frame == "W" || frame == "B" ||
                       std::any_of(std::begin(sensors), std::end(sensors),
                                   [&](const char* k) { return frame == k; });
    auto& entry = products_[std::string(p.name) + " in " + frame];
    ++entry.first;
    entry.second += p.num_points;
    if (!known) bad_products_.push_back(std::string(p.name) + ": unknown frame '" + frame + "'");
    return SOD_OK;
  }

  std::vector<sod_factor> factors_;
  std::vector<std::string> rejected_, warnings_, bad_products_;
  std::map<std::string, std::pair<size_t, size_t>> products_;  // name in frame -> count, points
  size_t health_reports_ = 0;
  size_t log_lines_ = 0, log_bytes_ = 0;

 private:
  std::mutex mu_;
  Motion mo_;
};

struct RunOutcome {
  bool created = false;
  std::string error;      // create/start/stop failure
  std::string contained;  // the plugin's process died or hung (a crash, exit(), a hang)
  size_t measurement_errors = 0;
  std::string first_measurement_error;
  std::vector<sod_factor> factors;
  std::vector<std::string> rejected;
  size_t health_reports = 0;
  std::map<std::string, std::pair<size_t, size_t>> products;
  std::vector<std::string> bad_products;  // unknown frames, and products the host refused
  size_t fed = 0, measurements = 0;       // measurements handed to the plugin / to hand
  bool too_slow = false;                  // the time limit stopped the feeding
  double wall_s = 0;
  std::map<uint32_t, std::vector<double>> call_ms;  // wall time per call, by measurement kind
  size_t log_lines = 0, log_bytes = 0;
};

// Makes one instance of the plugin under test (in this process or in a child process).
using PluginFactory =
    std::function<std::unique_ptr<PluginHandle>(const std::string& params, HostServices* host)>;

RunOutcome runOnce(const PluginFactory& make, const std::string& params,
                   const std::vector<Measurement>& input, double time_limit_s) {
  using Clock = std::chrono::steady_clock;
  RunOutcome r;
  CheckHost host;
  auto t_start = Clock::now();
  try {
    std::unique_ptr<PluginHandle> inst = make(params, &host);
    r.created = true;
    for (const auto& m : input)
      if (inst->consumes(m.kind)) ++r.measurements;
    inst->start();
    t_start = Clock::now();  // the time limit is on the measurements
    for (const auto& m : input) {
      if (!inst->consumes(m.kind)) continue;
      if (std::chrono::duration<double>(Clock::now() - t_start).count() > time_limit_s) {
        r.too_slow = true;
        break;
      }
      MeasurementView view(m);
      std::string err;
      const auto t0 = Clock::now();
      const sod_status st = inst->process(*view.get(), &err);
      r.call_ms[m.kind].push_back(
          std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      ++r.fed;
      if (!inst->alive()) {
        r.contained = inst->failure();
        break;
      }
      if (st != SOD_OK) {
        if (r.measurement_errors++ == 0) r.first_measurement_error = err;
      }
    }
    if (inst->alive()) inst->stop();
    if (!inst->alive() && r.contained.empty()) r.contained = inst->failure();
  } catch (const PluginProcessDied& e) {
    r.contained = e.what();
  } catch (const std::exception& e) {
    r.error = e.what();
  }
  r.wall_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  r.factors = host.factors_;
  r.rejected = host.rejected_;
  r.health_reports = host.health_reports_;
  r.products = host.products_;
  r.bad_products = host.bad_products_;
  r.log_lines = host.log_lines_;
  r.log_bytes = host.log_bytes_;
  for (const auto& w : host.warnings_)
    if (w.rfind("product refused: ", 0) == 0) r.bad_products.push_back(w.substr(17));
  return r;
}

// Log volume plugin-check accepts: a flood is more than kMaxLogLines in all AND more than
// kMaxLogLinesPerMeasurement on average, or more than kMaxLogBytes.
constexpr size_t kMaxLogLines = 1000;
constexpr double kMaxLogLinesPerMeasurement = 5.0;
constexpr size_t kMaxLogBytes = 16u << 20;

std::string secondsText(double s) {
  char b[32];
  std::snprintf(b, sizeof(b), "%g", s);
  return b;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// The synthetic input's period per measurement kind [ms] (synthesize() above).
double periodMs(uint32_t kind) {
  switch (kind) {
    case SOD_MEAS_IMU:
      return 5.0;
    case SOD_MEAS_POINT_CLOUD:
    case SOD_MEAS_GENERIC:
      return 100.0;
    case SOD_MEAS_IMAGE:
    case SOD_MEAS_WHEEL:
      return 50.0;
    case SOD_MEAS_GNSS:
      return 200.0;
    default:
      return 0.0;
  }
}

bool sameFactors(const std::vector<sod_factor>& a, const std::vector<sod_factor>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].kind != b[i].kind || a[i].t0 != b[i].t0 || a[i].t1 != b[i].t1) return false;
    for (int k = 0; k < 3; ++k)
      if (std::abs(a[i].translation[k] - b[i].translation[k]) > 1e-9) return false;
    for (int k = 0; k < 36; ++k)
      if (std::abs(a[i].covariance[k] - b[i].covariance[k]) >
          1e-9 * std::max(1.0, std::abs(a[i].covariance[k])))
        return false;
  }
  return true;
}

}  // namespace

bool PluginCheckResult::passed() const {
  return std::none_of(lines.begin(), lines.end(), [](const PluginCheckLine& l) {
    return l.verdict == PluginCheckLine::Verdict::kFail;
  });
}

PluginCheckResult runPluginCheck(const PluginCheckOptions& opt) {
  using V = PluginCheckLine::Verdict;
  PluginCheckResult res;
  auto add = [&](V v, const std::string& check, const std::string& detail) {
    res.lines.push_back({v, check, detail});
  };
  std::filesystem::path path;
  PluginInfo d;
  std::shared_ptr<PluginLibrary> lib;  // in process only
  ProcessPluginOptions popt;
  popt.call_timeout_s = opt.call_timeout_s;
  const std::string isolation = opt.in_process ? "in process" : "in a child process";
  try {
    path = resolvePlugin(opt.library, opt.plugin_paths);
    if (opt.in_process) {
      lib = PluginLibrary::load(path);
      d = lib->info();
    } else {
      d = ProcessPluginInstance::probe(path, popt);
    }
  } catch (const PluginProcessDied& e) {
    add(V::kFail, "containment", e.what());
    return res;
  } catch (const std::exception& e) {
    add(V::kFail, "handshake", e.what());
    return res;
  }
  // How the failures below name the plugin.
  const std::string who = "plugin '" + d.id + "' (library " + d.path.string() + ")";
  add(V::kPass, "handshake",
      "'" + d.id + "' " + (d.version.empty() ? "?" : d.version) + ", ABI " + d.abiVersion() +
          " (host " + std::to_string(SOD_ABI_VERSION_MAJOR) + "." +
          std::to_string(SOD_ABI_VERSION_MINOR) + "), " + d.path.string() + ", " + isolation);
  {
    std::vector<std::string> problems;
    if (d.version.empty()) problems.push_back("empty version string");
    if (d.consumes == 0) problems.push_back("consumes no measurement kind");
    if (d.consumes & ~0x3Fu) problems.push_back("consumes unknown kind bits");
    if (d.emits & ~0xFu) problems.push_back("emits unknown factor kind bits");
    if (!d.has_start || !d.has_stop) problems.push_back("no start/stop (allowed, but unusual)");
    std::string detail =
        "consumes " + measurementKindNames(d.consumes) + "; emits " + factorKindNames(d.emits);
    for (const auto& p : problems) detail += "; " + p;
    add(problems.empty()
            ? V::kPass
            : (d.consumes == 0 || (d.consumes & ~0x3Fu) || (d.emits & ~0xFu) ? V::kFail : V::kWarn),
        "descriptor", detail);
  }
  const PluginFactory make = [&](const std::string& params,
                                 HostServices* host) -> std::unique_ptr<PluginHandle> {
    if (lib) return std::make_unique<PluginInstance>(lib, d.id, params, host);
    return std::make_unique<ProcessPluginInstance>(path, d.id, params, host, popt);
  };
  // Lifecycle edge: create followed directly by destroy.
  {
    CheckHost host;
    try {
      { make(opt.params, &host); }
      add(V::kPass, "create/destroy", "destroy directly after create");
    } catch (const PluginProcessDied& e) {
      add(V::kFail, "containment", e.what());
      return res;
    } catch (const std::exception& e) {
      add(V::kFail, "create", e.what());
      return res;
    }
  }
  const std::vector<Measurement> input = synthesize(d.consumes, opt.duration_s);
  const double time_limit = opt.time_limit_s > 0 ? opt.time_limit_s
                                                 : std::max(60.0, 10.0 * opt.duration_s);
  const RunOutcome serial = runOnce(make, opt.params, input, time_limit);
  auto named = [&](const std::string& text) {
    return text.rfind("plugin '", 0) == 0 ? text : who + ": " + text;
  };
  if (!serial.contained.empty()) {
    add(V::kFail, "containment", named(serial.contained));
  } else if (!opt.in_process) {
    double longest = 0;
    for (const auto& [kind, ms] : serial.call_ms)
      longest = std::max(longest, *std::max_element(ms.begin(), ms.end()));
    char b[64];
    std::snprintf(b, sizeof(b), "%.1f", longest);
    add(V::kPass, "containment",
        std::string("no crash, exit() or hang in a child process (longest on_measurement ") + b +
            " ms, call timeout " + secondsText(opt.call_timeout_s) + " s)");
  }
  if (!serial.error.empty()) {
    add(V::kFail, "lifecycle", serial.error);
  } else if (serial.contained.empty() && !serial.too_slow) {
    add(V::kPass, "lifecycle",
        "create -> start -> " + std::to_string(serial.fed) + " measurements -> stop -> destroy");
  }
  // Time per call against the synthetic input's rate: slower than the period on average cannot
  // keep up in real time (a warning); the time limit stops a plugin far slower than that.
  {
    std::string detail;
    bool slow = false;
    for (const auto& [kind, ms] : serial.call_ms) {
      const double med = median(ms), period = periodMs(kind);
      char b[160];
      std::snprintf(b, sizeof(b), "%s%s median %.3f ms, max %.3f ms (period %.0f ms)",
                    detail.empty() ? "" : "; ", measurementKindNames(kind).c_str(), med,
                    *std::max_element(ms.begin(), ms.end()), period);
      detail += b;
      if (period > 0 && med > period) {
        slow = true;
        detail += " SLOWER THAN ITS INPUT";
      }
    }
    if (serial.too_slow) {
      add(V::kFail, "timing",
          who + " too slow: " + std::to_string(serial.fed) + " of " +
              std::to_string(serial.measurements) + " measurements in the time limit of " +
              secondsText(time_limit) + " s; " + detail);
    } else if (!detail.empty()) {
      add(slow ? V::kWarn : V::kPass, "timing", detail);
    }
  }
  // Log volume: a plugin that logs many lines per measurement floods the console and costs the
  // host time (the host rate-limits the printing, not the calls).
  {
    const double per = serial.fed ? static_cast<double>(serial.log_lines) / serial.fed : 0.0;
    char b[200];
    std::snprintf(b, sizeof(b), "%zu lines, %zu bytes (%.1f lines per measurement)",
                  serial.log_lines, serial.log_bytes, per);
    const bool flood = (serial.log_lines > kMaxLogLines && per > kMaxLogLinesPerMeasurement) ||
                       serial.log_bytes > kMaxLogBytes;
    add(flood ? V::kFail : V::kPass, "log volume",
        flood ? who + " floods the log: " + b + "; at most " +
                    std::to_string(static_cast<int>(kMaxLogLinesPerMeasurement)) +
                    " lines per measurement (or " +
                    std::to_string(kMaxLogBytes >> 20) + " MiB in all) is acceptable"
              : std::string(b));
  }
  // A plugin that died or ran out of time is not checked further: what it emitted before says
  // nothing about the whole run.
  if (!serial.contained.empty() || serial.too_slow) return res;
  add(serial.measurement_errors ? V::kFail : V::kPass, "measurements",
      serial.measurement_errors ? std::to_string(serial.measurement_errors) +
                                      " returned an error, first: " + serial.first_measurement_error
                                : "every on_measurement returned SOD_OK");
  res.factors = serial.factors.size();
  if (serial.factors.empty() && d.emits) {
    add(V::kWarn, "factors",
        "no factor emitted in " + std::to_string(opt.duration_s) + " s of synthetic input");
  }
  if (!serial.rejected.empty()) {
    add(V::kFail, "factors valid",
        std::to_string(serial.rejected.size()) + " invalid, first: " + serial.rejected.front());
  } else if (!serial.factors.empty()) {
    add(V::kPass, "factors valid",
        std::to_string(serial.factors.size()) +
            " factors finite, unit quaternions, SPD covariance");
  }
  {
    std::map<uint32_t, sod_time_ns> last;
    size_t undeclared = 0, backwards = 0, outside = 0;
    const sod_time_ns t_end = kStart + static_cast<sod_time_ns>(opt.duration_s * 1e9);
    for (const auto& f : serial.factors) {
      if (!(f.kind & d.emits)) ++undeclared;
      auto it = last.find(f.kind);
      if (it != last.end() && f.t1 < it->second) ++backwards;
      last[f.kind] = f.t1;
      if (f.t1 < kStart || f.t1 > t_end || (f.kind == SOD_FACTOR_RELATIVE_POSE && f.t0 < kStart))
        ++outside;
    }
    if (!serial.factors.empty()) {
      add(undeclared ? V::kFail : V::kPass, "factor kinds",
          undeclared ? std::to_string(undeclared) + " factors of a kind not in 'emits'"
                     : "all within the declared 'emits'");
      add(backwards || outside ? V::kFail : V::kPass, "timestamps",
          backwards ? std::to_string(backwards) + " factors go back in time"
          : outside ? std::to_string(outside) + " factors stamped outside the input's time span"
                    : "non-decreasing, within the input's time span");
    }
  }
  // ABI 1.2 products: valid (named, finite points, a frame the host knows), or none at all.
  if (!serial.bad_products.empty()) {
    // Each distinct problem once (a plugin repeats the same mistake every measurement).
    std::vector<std::string> distinct;
    for (const auto& b : serial.bad_products)
      if (std::find(distinct.begin(), distinct.end(), b) == distinct.end() && distinct.size() < 3)
        distinct.push_back(b);
    std::string detail = std::to_string(serial.bad_products.size()) + " invalid:";
    for (const auto& b : distinct) detail += " [" + b + "]";
    add(V::kFail, "products", detail);
  } else if (!serial.products.empty()) {
    std::string detail;
    for (const auto& [what, n] : serial.products)
      detail += (detail.empty() ? "" : ", ") + what + " x" + std::to_string(n.first) + " (" +
                std::to_string(n.second / std::max<size_t>(1, n.first)) + " points each)";
    add(V::kPass, "products", detail);
  } else {
    add(V::kPass, "products", "none published (optional)");
  }
  // Two instances on two threads at once: no shared mutable state, thread-safe submission.
  if (serial.error.empty() && serial.contained.empty() && !serial.too_slow) {
    RunOutcome a, b;
    std::thread ta([&] { a = runOnce(make, opt.params, input, time_limit); });
    std::thread tb([&] { b = runOnce(make, opt.params, input, time_limit); });
    ta.join();
    tb.join();
    const bool ok = a.error.empty() && b.error.empty() && a.contained.empty() &&
                    b.contained.empty() && sameFactors(a.factors, serial.factors) &&
                    sameFactors(b.factors, serial.factors);
    add(ok ? V::kPass : V::kFail, "concurrency",
        ok ? "two instances on two threads give the serial result"
           : "two concurrent instances differ from the serial run (shared state or a race): " +
                 std::to_string(a.factors.size()) + " and " + std::to_string(b.factors.size()) +
                 " factors vs " + std::to_string(serial.factors.size()) +
                 (a.error.empty() ? "" : "; " + a.error) + (b.error.empty() ? "" : "; " + b.error) +
                 (a.contained.empty() ? "" : "; " + named(a.contained)) +
                 (b.contained.empty() ? "" : "; " + named(b.contained)));
  }
  return res;
}

void printPluginCheck(const PluginCheckResult& result, std::ostream& out) {
  for (const auto& l : result.lines) {
    const char* tag = l.verdict == PluginCheckLine::Verdict::kPass   ? "PASS"
                      : l.verdict == PluginCheckLine::Verdict::kWarn ? "WARN"
                                                                     : "FAIL";
    out << tag << "  " << l.check << ": " << l.detail << "\n";
  }
  out << (result.passed() ? "plugin-check passed" : "plugin-check FAILED") << "\n";
}

}  // namespace superodom
