// superodom C++ plugin helper (header-only, C++17, depends on the C ABI header only).
//
// Derive from superodom::Plugin, override the handlers you need, and register the class once:
//
//   class MyPlugin : public superodom::Plugin {
//    public:
//     MyPlugin(const superodom::Host& host, const std::string& params_json);
//     void onImu(const std::string& sensor, const sod_imu_sample& s) override;
//   };
//   SUPERODOM_REGISTER_PLUGIN(MyPlugin, "my_plugin", "0.1.0", "what it does",
//                             SOD_MEAS_IMU, SOD_FACTOR_RELATIVE_POSE)
//
// The macro generates the C trampolines of sod_plugin_descriptor and the exported entry symbol.
// Every trampoline is an exception barrier: an exception thrown by the plugin becomes an error
// status whose message is the exception's what(); nothing ever unwinds across the C boundary.
#ifndef SUPERODOM_PLUGIN_HPP
#define SUPERODOM_PLUGIN_HPP

#include <superodom/plugin_abi.h>

#include <cstring>
#include <exception>
#include <stdexcept>
#include <string>

namespace superodom {

// Thrown by Host helpers when a service answers with an error; also usable by plugins.
class PluginError : public std::runtime_error {
 public:
  explicit PluginError(const std::string& what, int32_t status = SOD_ERROR)
      : std::runtime_error(what), status_(status) {}
  int32_t status() const { return status_; }

 private:
  int32_t status_;
};

// Thin, copyable view of the host's services for one plugin instance.
class Host {
 public:
  explicit Host(const sod_host_api* api = nullptr) : api_(api) {}

  const sod_host_api* api() const { return api_; }

  void log(sod_log_level level, const std::string& message) const {
    if (api_ && api_->log) api_->log(api_->ctx, level, message.c_str());
  }
  void debug(const std::string& m) const { log(SOD_LOG_DEBUG, m); }
  void info(const std::string& m) const { log(SOD_LOG_INFO, m); }
  void warn(const std::string& m) const { log(SOD_LOG_WARN, m); }
  void error(const std::string& m) const { log(SOD_LOG_ERROR, m); }

  // Returns false (and leaves *out zeroed) when the host cannot answer yet.
  bool predictState(sod_time_ns t, sod_imu_state* out) const {
    std::memset(out, 0, sizeof(*out));
    out->struct_size = sizeof(*out);
    if (!api_ || !api_->predict_state) return false;
    return api_->predict_state(api_->ctx, t, out) == SOD_OK;
  }

  bool preintegrate(sod_time_ns t0, sod_time_ns t1, sod_imu_delta* out) const {
    std::memset(out, 0, sizeof(*out));
    out->struct_size = sizeof(*out);
    if (!api_ || !api_->preintegrate) return false;
    return api_->preintegrate(api_->ctx, t0, t1, out) == SOD_OK;
  }

  // Returns the host's status (SOD_OK when queued).
  int32_t submit(sod_factor factor) const {
    factor.struct_size = sizeof(factor);
    if (!api_ || !api_->submit_factor) return SOD_UNSUPPORTED;
    return api_->submit_factor(api_->ctx, &factor);
  }

  void reportHealth(sod_health_state state, sod_time_ns t, const std::string& reason) const {
    if (api_ && api_->report_health) api_->report_health(api_->ctx, state, t, reason.c_str());
  }

  // T_B_S of a named sensor; throws PluginError if the host does not know it.
  sod_pose extrinsic(const std::string& sensor) const {
    sod_pose pose{};
    pose.rotation[3] = 1.0;
    if (!api_ || !api_->get_extrinsic ||
        api_->get_extrinsic(api_->ctx, sensor.c_str(), &pose) != SOD_OK)
      throw PluginError("unknown sensor '" + sensor + "' (no extrinsic in the deployment)",
                        SOD_INVALID_ARGUMENT);
    return pose;
  }

  // Products (ABI 1.2): whether anybody consumes products called `name` (false on an older
  // host), and handing one over (copied by the host; returns false when nobody takes it).
  bool wantsProduct(const std::string& name) const {
    if (!api_ || !api_->publish_product) return false;
    sod_product p;
    std::memset(&p, 0, sizeof(p));
    p.struct_size = sizeof(p);
    p.kind = SOD_PRODUCT_POINT_CLOUD;
    p.name = name.c_str();
    p.frame = "";
    return api_->publish_product(api_->ctx, &p) == SOD_OK;
  }
  // xyz: 3*n floats [m] in `frame` ("W", "B" or a sensor name); intensity: n floats or NULL.
  bool publishPointCloud(const std::string& name, const std::string& frame, sod_time_ns t,
                         const float* xyz, uint32_t n, const float* intensity = nullptr) const {
    if (!api_ || !api_->publish_product || n == 0 || !xyz) return false;
    sod_product p;
    std::memset(&p, 0, sizeof(p));
    p.struct_size = sizeof(p);
    p.kind = SOD_PRODUCT_POINT_CLOUD;
    p.t = t;
    p.name = name.c_str();
    p.frame = frame.c_str();
    p.num_points = n;
    p.xyz = xyz;
    p.intensity = intensity;
    return api_->publish_product(api_->ctx, &p) == SOD_OK;
  }

 private:
  const sod_host_api* api_;
};

// Zero-initialised factor of the given kind with struct_size set and an identity rotation.
inline sod_factor makeFactor(sod_factor_kind kind) {
  sod_factor f;
  std::memset(&f, 0, sizeof(f));
  f.struct_size = sizeof(f);
  f.kind = kind;
  f.rotation[3] = 1.0;
  return f;
}

// Base class of a C++ plugin. The constructor receives the host and the params JSON text and
// should throw (any std::exception) on bad params: the message reaches the user verbatim.
class Plugin {
 public:
  virtual ~Plugin() = default;

  virtual void start() {}
  virtual void stop() {}

  virtual void onImu(const std::string& /*sensor*/, const sod_imu_sample& /*s*/) {}
  virtual void onPointCloud(const std::string& /*sensor*/, const sod_point_cloud& /*c*/) {}
  virtual void onImage(const std::string& /*sensor*/, const sod_image_frame& /*f*/) {}
  virtual void onWheel(const std::string& /*sensor*/, const sod_wheel_odometry& /*w*/) {}
  virtual void onGnss(const std::string& /*sensor*/, const sod_gnss_fix& /*g*/) {}
  virtual void onGeneric(const std::string& /*sensor*/, const sod_generic_payload& /*p*/) {}
};

namespace detail {

inline void copyMessage(const char* msg, char* err, size_t cap) {
  if (!err || cap == 0) return;
  std::strncpy(err, msg, cap - 1);
  err[cap - 1] = '\0';
}

// Runs f() and turns any exception into a status plus message.
template <class F>
int32_t barrier(F&& f, char* err, size_t cap) noexcept {
  try {
    f();
    return SOD_OK;
  } catch (const PluginError& e) {
    copyMessage(e.what(), err, cap);
    return e.status();
  } catch (const std::exception& e) {
    copyMessage(e.what(), err, cap);
    return SOD_ERROR;
  } catch (...) {
    copyMessage("unknown exception thrown by plugin", err, cap);
    return SOD_ERROR;
  }
}

// Copies a payload struct written by an older/newer peer: min(struct_size, sizeof(T)) bytes,
// the rest zero (the ABI's versioning rule).
template <class T>
T readVersioned(const void* p) {
  T out;
  std::memset(&out, 0, sizeof(T));
  if (!p) return out;
  uint32_t size = 0;
  std::memcpy(&size, p, sizeof(size));
  std::memcpy(&out, p, size < sizeof(T) ? size : sizeof(T));
  out.struct_size = sizeof(T);
  return out;
}

template <class P>
struct Trampolines {
  struct Instance {
    Host host;
    sod_host_api api_copy;
    P* plugin = nullptr;
  };

  static int32_t create(const sod_host_api* host, const char* params, void** instance, char* err,
                        size_t cap) noexcept {
    if (!instance) {
      copyMessage("create: instance pointer is NULL", err, cap);
      return SOD_INVALID_ARGUMENT;
    }
    *instance = nullptr;
    Instance* inst = nullptr;
    const int32_t st = barrier(
        [&] {
          inst = new Instance();
          std::memset(&inst->api_copy, 0, sizeof(inst->api_copy));
          if (host) {
            const uint32_t n =
                host->struct_size < sizeof(sod_host_api) ? host->struct_size : sizeof(sod_host_api);
            std::memcpy(&inst->api_copy, host, n);
          }
          inst->host = Host(&inst->api_copy);
          inst->plugin = new P(inst->host, std::string(params ? params : "{}"));
        },
        err, cap);
    if (st != SOD_OK) {
      delete inst;
      return st;
    }
    *instance = inst;
    return SOD_OK;
  }

  static P* self(void* instance) { return static_cast<Instance*>(instance)->plugin; }

  static int32_t start(void* instance, char* err, size_t cap) noexcept {
    return barrier([&] { self(instance)->start(); }, err, cap);
  }

  static int32_t stop(void* instance, char* err, size_t cap) noexcept {
    return barrier([&] { self(instance)->stop(); }, err, cap);
  }

  static int32_t on_measurement(void* instance, const sod_measurement* m, char* err,
                                size_t cap) noexcept {
    if (!m || !m->payload) {
      copyMessage("on_measurement: NULL measurement", err, cap);
      return SOD_INVALID_ARGUMENT;
    }
    return barrier(
        [&] {
          P* p = self(instance);
          const std::string sensor = m->sensor ? m->sensor : "";
          switch (m->kind) {
            case SOD_MEAS_IMU:
              p->onImu(sensor, readVersioned<sod_imu_sample>(m->payload));
              break;
            case SOD_MEAS_POINT_CLOUD:
              p->onPointCloud(sensor, readVersioned<sod_point_cloud>(m->payload));
              break;
            case SOD_MEAS_IMAGE:
              p->onImage(sensor, readVersioned<sod_image_frame>(m->payload));
              break;
            case SOD_MEAS_WHEEL:
              p->onWheel(sensor, readVersioned<sod_wheel_odometry>(m->payload));
              break;
            case SOD_MEAS_GNSS:
              p->onGnss(sensor, readVersioned<sod_gnss_fix>(m->payload));
              break;
            case SOD_MEAS_GENERIC:
              p->onGeneric(sensor, readVersioned<sod_generic_payload>(m->payload));
              break;
            default:
              throw PluginError("unsupported measurement kind " + std::to_string(m->kind),
                                SOD_UNSUPPORTED);
          }
        },
        err, cap);
  }

  static void destroy(void* instance) noexcept {
    if (!instance) return;
    Instance* inst = static_cast<Instance*>(instance);
    try {
      delete inst->plugin;
    } catch (...) {
      // A throwing destructor must not cross the boundary; nothing else can be done here.
    }
    delete inst;
  }
};

}  // namespace detail
}  // namespace superodom

// Registers plugin class CLASS and exports the entry symbol. Use once per shared library, at
// global namespace scope. (Hand-formatted: clang-format would put one initialiser per line.)
// clang-format off
#define SUPERODOM_REGISTER_PLUGIN(CLASS, ID, VERSION, DESCRIPTION, CONSUMES, EMITS)         \
  extern "C" SOD_EXPORT const sod_plugin_descriptor* superodom_plugin_entry(void) {         \
    using T_ = ::superodom::detail::Trampolines<CLASS>;                                     \
    static const sod_plugin_descriptor descriptor = {                                       \
        sizeof(sod_plugin_descriptor), SOD_ABI_VERSION_MAJOR, SOD_ABI_VERSION_MINOR, ID,    \
        VERSION,  DESCRIPTION, (uint32_t)(CONSUMES), (uint32_t)(EMITS), &T_::create,        \
        &T_::start, &T_::on_measurement, &T_::stop, &T_::destroy};                          \
    return &descriptor;                                                                     \
  }
// clang-format on

#endif  // SUPERODOM_PLUGIN_HPP
