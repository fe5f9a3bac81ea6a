// The plugin host: finds plugin libraries, loads them with Boost.DLL, runs the ABI handshake
// and wraps each plugin instance's C function table in a C++ object.
//
// Lifetime: a PluginInstance holds a shared_ptr to its PluginLibrary, so a library stays loaded
// until every instance created from it has been destroyed.
#pragma once

#include "core/host/plugin_guard.h"

#include <superodom/plugin_abi.h>

#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace superodom {

// One-line error of the plugin host ("plugin 'x': ...").
class PluginHostError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The host services a plugin instance can call (implemented by the estimator, the conformance
// checker and tests). Every method may be called from any thread.
class HostServices {
 public:
  virtual ~HostServices() = default;
  virtual void log(const std::string& plugin, sod_log_level level, const std::string& message);
  virtual sod_status predictState(const std::string& plugin, sod_time_ns t, sod_imu_state* out);
  virtual sod_status preintegrate(const std::string& plugin, sod_time_ns t0, sod_time_ns t1,
                                  sod_imu_delta* out);
  // The factor has already passed validateFactor(); the implementation copies it.
  virtual sod_status submitFactor(const std::string& plugin, const sod_factor& factor) = 0;
  // Called when a submitted factor fails validation (it is not passed to submitFactor).
  virtual void factorRejected(const std::string& plugin, const sod_factor& factor,
                              const std::string& reason);
  virtual void reportHealth(const std::string& plugin, sod_health_state state, sod_time_ns t,
                            const std::string& reason);
  virtual sod_status getExtrinsic(const std::string& plugin, const std::string& sensor,
                                  sod_pose* T_B_S);
  // ABI 1.2. `product` has passed validateProduct(); its pointers are valid during the call
  // only. num_points 0 asks whether anybody consumes products of that name. Default: nobody.
  virtual sod_status publishProduct(const std::string& plugin, const sod_product& product);
};

// `in` with every byte that does not start a well-formed UTF-8 sequence replaced by U+FFFD.
// Applied to all text a plugin hands the host (error messages, logs, health reasons, descriptor
// strings), which ends up in JSON reports and on the console.
std::string sanitizeUtf8(std::string_view in);

// Bounds on every eigenvalue of a factor's covariance [m^2, rad^2 or (m/s)^2]: standard
// deviations from 1 um (1 urad) to 10 km. Outside them a covariance is not a physical
// uncertainty, and its information (1e12 .. 1e-8 of a unit variance) breaks the solve.
constexpr double kMinFactorVariance = 1e-12;
constexpr double kMaxFactorVariance = 1e8;

// Checks a product: known kind, name and frame set, xyz present and finite for num_points > 0.
bool validateProduct(const sod_product& product, std::string* reason);

// Checks a factor against the ABI's contract: known kind, finite values, unit quaternion,
// symmetric positive-definite covariance of the kind's dimension with eigenvalues within
// [kMinFactorVariance, kMaxFactorVariance], t0 < t1 for relative poses.
// Returns false and the reason when it fails.
bool validateFactor(const sod_factor& factor, std::string* reason);

// What the handshake learnt about a plugin library (a copy: valid without the library).
struct PluginInfo {
  std::string id, version, description;
  std::filesystem::path path;  // absolute
  uint32_t abi_major = 0, abi_minor = 0;
  uint32_t consumes = 0;  // sod_measurement_kind bits
  uint32_t emits = 0;     // sod_factor_kind bits
  bool has_start = false, has_stop = false;
  std::string abiVersion() const;  // "major.minor"
};

// A loaded plugin library whose descriptor passed the handshake.
class PluginLibrary {
 public:
  // Loads `path` and runs the handshake. Throws PluginHostError: not loadable, not a superodom
  // plugin (no entry symbol), ABI major mismatch (naming both versions), bad descriptor.
  static std::shared_ptr<PluginLibrary> load(const std::filesystem::path& path);
  ~PluginLibrary();

  const sod_plugin_descriptor& descriptor() const { return descriptor_; }
  const std::filesystem::path& path() const { return path_; }
  std::string abiVersion() const;  // "major.minor" of the plugin
  const PluginInfo& info() const { return info_; }

 private:
  PluginLibrary() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  sod_plugin_descriptor descriptor_{};  // its id/version/description point into the copies below
  std::string id_, version_, description_;
  std::filesystem::path path_;
  PluginInfo info_;
};

// Resolves a plugin reference (an id like "lidar", a file name, or a path) to a library file.
// Search order for ids/file names: `extra_dirs` (the deployment's plugin_paths), the
// directories in $SUPERODOM_PLUGIN_PATH (':'-separated), then the default directory next to
// the running executable (<exe>/../lib/superodom/plugins, which is both the build tree and the
// install layout). Throws PluginHostError listing every path searched.
std::filesystem::path resolvePlugin(const std::string& reference,
                                    const std::vector<std::string>& extra_dirs = {});

// Every directory searched for plugins, in order.
std::vector<std::filesystem::path> pluginSearchPath(const std::vector<std::string>& extra_dirs);

// Every loadable superodom plugin file in the search path (first occurrence of each file name).
std::vector<std::filesystem::path> discoverPlugins(const std::vector<std::string>& extra_dirs);

// One created plugin instance, in the host's process (PluginInstance) or in a child process of
// its own (ProcessPluginInstance, core/host/plugin_process.h). Not thread-safe by itself: the
// caller serialises calls (the ABI's threading rule), except that host services may be called
// from the plugin's threads.
class PluginHandle {
 public:
  virtual ~PluginHandle() = default;
  virtual const std::string& name() const = 0;
  virtual const PluginInfo& info() const = 0;
  bool consumes(sod_measurement_kind kind) const { return info().consumes & kind; }
  virtual void start() = 0;  // throws PluginHostError
  // Returns SOD_OK, or the plugin's status with `error` set. Never throws.
  virtual sod_status process(const sod_measurement& m, std::string* error) = 0;
  virtual void stop() = 0;  // throws PluginHostError; idempotent
  // False once the plugin can no longer be called: its process died or was killed (out of
  // process only; an in-process plugin that dies takes the host with it).
  virtual bool alive() const { return true; }
  virtual std::string failure() const { return std::string(); }  // why not alive()
};

class PluginInstance : public PluginHandle {
 public:
  // Calls the plugin's create(). Throws PluginHostError with the plugin's own message on failure.
  PluginInstance(std::shared_ptr<PluginLibrary> library, std::string name,
                 const std::string& params_json, HostServices* services);
  ~PluginInstance() override;  // stop() if started, then destroy()
  PluginInstance(const PluginInstance&) = delete;
  PluginInstance& operator=(const PluginInstance&) = delete;

  const std::string& name() const override { return name_; }
  const PluginInfo& info() const override { return library_->info(); }
  const sod_plugin_descriptor& descriptor() const { return library_->descriptor(); }

  void start() override;
  sod_status process(const sod_measurement& m, std::string* error) override;
  void stop() override;

  struct Context;  // what sod_host_api::ctx points to (defined in plugin_host.cpp)

 private:
  PluginCall callInfo(const char* what) const;
  std::shared_ptr<PluginLibrary> library_;
  std::string name_;
  std::string library_path_;
  std::unique_ptr<Context> context_;
  sod_host_api api_{};
  void* instance_ = nullptr;
  bool started_ = false;
};

// The stamp of a measurement's payload [ns] (0 without one).
sod_time_ns measurementTime(const sod_measurement& m);

// Human-readable names of the bits in a consumes/emits mask ("imu,point_cloud").
std::string measurementKindNames(uint32_t mask);
std::string factorKindNames(uint32_t mask);

}  // namespace superodom
