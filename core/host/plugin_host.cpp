#include "core/host/plugin_host.h"

#include "core/host/plugin_guard.h"

#define BOOST_DLL_USE_STD_FS
#include <boost/dll/runtime_symbol_info.hpp>
#include <boost/dll/shared_library.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <set>
#include <sstream>

namespace superodom {
namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// Default host services: refuse what they cannot answer, so a partial implementation is safe.

void HostServices::log(const std::string&, sod_log_level, const std::string&) {}
sod_status HostServices::predictState(const std::string&, sod_time_ns, sod_imu_state*) {
  return SOD_UNAVAILABLE;
}
sod_status HostServices::preintegrate(const std::string&, sod_time_ns, sod_time_ns,
                                      sod_imu_delta*) {
  return SOD_UNAVAILABLE;
}
void HostServices::factorRejected(const std::string&, const sod_factor&, const std::string&) {}
void HostServices::reportHealth(const std::string&, sod_health_state, sod_time_ns,
                                const std::string&) {}
sod_status HostServices::publishProduct(const std::string&, const sod_product&) {
  return SOD_UNAVAILABLE;
}

bool validateProduct(const sod_product& p, std::string* reason) {
  if (p.kind != SOD_PRODUCT_POINT_CLOUD) {
    *reason = "unknown product kind " + std::to_string(p.kind);
    return false;
  }
  // Names and frames become ROS frame ids and topic names: up to 255 printable ASCII
  // characters without spaces, read no further than that (a missing NUL stays harmless).
  auto wellFormed = [](const char* s) {
    if (!s) return false;
    const size_t n = strnlen(s, 256);
    if (n == 0 || n == 256) return false;
    for (size_t i = 0; i < n; ++i)
      if (s[i] <= ' ' || s[i] > '~') return false;
    return true;
  };
  if (!wellFormed(p.name)) {
    *reason = "product name missing, longer than 255 or not printable ASCII";
    return false;
  }
  if (p.num_points == 0) return true;  // the "does anybody want it" question
  if (!wellFormed(p.frame)) {
    *reason = std::string("product '") + p.name +
              "': frame missing, longer than 255 or not printable ASCII";
    return false;
  }
  if (!p.xyz) {
    *reason = std::string("product '") + p.name + "' has num_points > 0 but no xyz";
    return false;
  }
  for (size_t i = 0; i < 3u * p.num_points; ++i)
    if (!std::isfinite(p.xyz[i])) {
      *reason = std::string("product '") + p.name + "' has a non-finite coordinate at point " +
                std::to_string(i / 3);
      return false;
    }
  return true;
}

sod_status HostServices::getExtrinsic(const std::string&, const std::string&, sod_pose*) {
  return SOD_INVALID_ARGUMENT;
}

// ---------------------------------------------------------------------------------------------
// Text from plugins.

std::string sanitizeUtf8(std::string_view in) {
  // Well-formed UTF-8 per RFC 3629 (no overlongs, no surrogates, <= U+10FFFF); every byte that
  // does not start a well-formed sequence becomes U+FFFD, so JSON writers never see bad text.
  static const char kReplacement[] = "\xEF\xBF\xBD";
  std::string out;
  out.reserve(in.size());
  const auto* b = reinterpret_cast<const unsigned char*>(in.data());
  const size_t n = in.size();
  size_t i = 0;
  while (i < n) {
    const unsigned char c = b[i];
    size_t len = 0;
    unsigned char lo = 0x80, hi = 0xBF;  // allowed range of the second byte
    if (c < 0x80) {
      len = 1;
    } else if (c >= 0xC2 && c <= 0xDF) {
      len = 2;
    } else if (c >= 0xE0 && c <= 0xEF) {
      len = 3;
      if (c == 0xE0) lo = 0xA0;
      if (c == 0xED) hi = 0x9F;
    } else if (c >= 0xF0 && c <= 0xF4) {
      len = 4;
      if (c == 0xF0) lo = 0x90;
      if (c == 0xF4) hi = 0x8F;
    }
    bool ok = len > 0 && i + len <= n;
    for (size_t k = 1; ok && k < len; ++k) {
      const unsigned char cc = b[i + k];
      ok = k == 1 ? (cc >= lo && cc <= hi) : (cc >= 0x80 && cc <= 0xBF);
    }
    if (ok) {
      out.append(in.data() + i, len);
      i += len;
    } else {
      out += kReplacement;
      ++i;
    }
  }
  return out;
}

namespace {
// A plugin string passed by pointer (log message, health reason, descriptor field), read up to
// `limit` bytes.
std::string boundedText(const char* s, size_t limit) {
  if (!s) return std::string();
  return sanitizeUtf8(std::string_view(s, strnlen(s, limit)));
}
constexpr size_t kMaxDescriptorText = 4096;  // id, version, description [bytes]
}  // namespace

// ---------------------------------------------------------------------------------------------
// Factor validation.

namespace {

int factorDimension(uint32_t kind) {
  switch (kind) {
    case SOD_FACTOR_RELATIVE_POSE:
    case SOD_FACTOR_ABSOLUTE_POSE:
      return 6;
    case SOD_FACTOR_ABSOLUTE_POSITION:
    case SOD_FACTOR_BODY_VELOCITY:
      return 3;
    default:
      return 0;
  }
}

bool allFinite(const double* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

}  // namespace

bool validateFactor(const sod_factor& f, std::string* reason) {
  auto fail = [&](const std::string& why) {
    if (reason) *reason = why;
    return false;
  };
  const int dim = factorDimension(f.kind);
  if (dim == 0) return fail("unknown factor kind " + std::to_string(f.kind));
  if (!allFinite(f.translation, 3)) return fail("non-finite translation/position/velocity");
  const bool has_rotation =
      f.kind == SOD_FACTOR_RELATIVE_POSE || f.kind == SOD_FACTOR_ABSOLUTE_POSE;
  if (has_rotation) {
    if (!allFinite(f.rotation, 4)) return fail("non-finite quaternion");
    const double n = std::sqrt(f.rotation[0] * f.rotation[0] + f.rotation[1] * f.rotation[1] +
                               f.rotation[2] * f.rotation[2] + f.rotation[3] * f.rotation[3]);
    if (std::abs(n - 1.0) > 1e-6) {
      std::ostringstream os;
      os << "quaternion is not unit (norm " << n << ")";
      return fail(os.str());
    }
  }
  if (f.kind == SOD_FACTOR_ABSOLUTE_POSITION) {
    if (!allFinite(f.point_B, 3)) return fail("non-finite lever arm point_B");
    if (f.frame != SOD_FRAME_WORLD && f.frame != SOD_FRAME_ENU)
      return fail("unknown frame " + std::to_string(f.frame));
  }
  if (f.kind == SOD_FACTOR_RELATIVE_POSE && !(f.t0 < f.t1))
    return fail("relative pose needs t0 < t1 (t0=" + std::to_string(f.t0) +
                " t1=" + std::to_string(f.t1) + ")");
  Eigen::MatrixXd cov(dim, dim);
  for (int r = 0; r < dim; ++r)
    for (int c = 0; c < dim; ++c) cov(r, c) = f.covariance[r * 6 + c];
  if (!cov.allFinite()) return fail("non-finite covariance");
  const double scale = std::max(1.0, cov.cwiseAbs().maxCoeff());
  if ((cov - cov.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale)
    return fail("covariance is not symmetric");
  Eigen::LLT<Eigen::MatrixXd> llt(cov);
  if (llt.info() != Eigen::Success) return fail("covariance is not positive-definite");
  // LLT accepts matrices that are PD only up to round-off; demand a usable condition.
  const double min_diag = llt.matrixL().toDenseMatrix().diagonal().minCoeff();
  if (!(min_diag > 0.0)) return fail("covariance is not positive-definite");
  // Finite and SPD is not enough: 1e-300 claims an impossible certainty and 1e300 is no
  // information, and either breaks the solve later (information ~1/variance next to the IMU's).
  // Every eigenvalue must lie in [kMinFactorVariance, kMaxFactorVariance] (units: m^2, rad^2 or
  // (m/s)^2 by block). The plugins in this repository stay within [4e-8, 1e4] on every config.
  const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(cov).eigenvalues();
  if (!(ev.minCoeff() >= kMinFactorVariance) || !(ev.maxCoeff() <= kMaxFactorVariance)) {
    std::ostringstream os;
    os << "covariance eigenvalues [" << ev.minCoeff() << ", " << ev.maxCoeff()
       << "] are outside the physical range [" << kMinFactorVariance << ", " << kMaxFactorVariance
       << "] (standard deviations 1e-6 .. 1e4 m, rad or m/s)";
    return fail(os.str());
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// Library loading and the handshake.

struct PluginLibrary::Impl {
  boost::dll::shared_library library;
};

PluginLibrary::~PluginLibrary() = default;

std::string PluginInfo::abiVersion() const {
  return std::to_string(abi_major) + "." + std::to_string(abi_minor);
}

std::string PluginLibrary::abiVersion() const {
  return std::to_string(descriptor_.abi_major) + "." + std::to_string(descriptor_.abi_minor);
}

std::shared_ptr<PluginLibrary> PluginLibrary::load(const fs::path& path) {
  const std::string where = path.string();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    throw PluginHostError("plugin library '" + where + "': file not found");
  std::shared_ptr<PluginLibrary> lib(new PluginLibrary());
  lib->impl_ = std::make_unique<Impl>();
  lib->path_ = fs::absolute(path, ec);
  // Static constructors and the entry function run inside the library: name it if they crash.
  const std::string lib_path = lib->path_.string();
  PluginCall loading;
  loading.library = lib_path.c_str();
  loading.call = "library load";
  PluginCallScope scope(&loading);
  try {
    // RTLD_LOCAL (the default) keeps each plugin's symbols private to it.
    lib->impl_->library.load(path, boost::dll::load_mode::default_mode);
  } catch (const std::exception& e) {
    throw PluginHostError("plugin library '" + where + "': cannot be loaded: " + e.what());
  }
  if (!lib->impl_->library.has(SOD_PLUGIN_ENTRY_SYMBOL))
    throw PluginHostError("'" + where + "' is not a superodom plugin (no exported symbol '" +
                          SOD_PLUGIN_ENTRY_SYMBOL + "')");
  sod_plugin_entry_fn entry = nullptr;
  try {
    entry = &lib->impl_->library.get<const sod_plugin_descriptor*()>(SOD_PLUGIN_ENTRY_SYMBOL);
  } catch (const std::exception& e) {
    throw PluginHostError("'" + where + "': cannot resolve the entry symbol: " + e.what());
  }
  registerPluginLibraryCode(lib_path);
  loading.call = SOD_PLUGIN_ENTRY_SYMBOL;
  const sod_plugin_descriptor* d = entry();
  if (!d) throw PluginHostError("'" + where + "': the entry symbol returned no descriptor");
  // The handshake reads only the leading fields that every ABI major shares.
  if (d->struct_size < offsetof(sod_plugin_descriptor, abi_minor) + sizeof(uint32_t))
    throw PluginHostError("'" + where + "': descriptor is too small (struct_size " +
                          std::to_string(d->struct_size) + ")");
  if (d->abi_major != SOD_ABI_VERSION_MAJOR)
    throw PluginHostError("'" + where + "': ABI major mismatch: the plugin was built for ABI " +
                          std::to_string(d->abi_major) + "." + std::to_string(d->abi_minor) +
                          ", this host implements ABI " + std::to_string(SOD_ABI_VERSION_MAJOR) +
                          "." + std::to_string(SOD_ABI_VERSION_MINOR) +
                          " (the major version must match)");
  // Versioning rule: read min(struct_size, known size), zero the rest.
  std::memset(&lib->descriptor_, 0, sizeof(lib->descriptor_));
  std::memcpy(&lib->descriptor_, d,
              std::min<size_t>(d->struct_size, sizeof(sod_plugin_descriptor)));
  sod_plugin_descriptor& dd = lib->descriptor_;
  if (!dd.id || !*dd.id) throw PluginHostError("'" + where + "': descriptor has no plugin id");
  // The descriptor's strings go into reports and plugin-check's output: keep bounded, valid
  // UTF-8 copies of them that live as long as the library object.
  lib->id_ = boundedText(dd.id, kMaxDescriptorText);
  lib->version_ = boundedText(dd.version, kMaxDescriptorText);
  lib->description_ = boundedText(dd.description, kMaxDescriptorText);
  dd.id = lib->id_.c_str();
  dd.version = lib->version_.c_str();
  dd.description = lib->description_.c_str();
  if (!dd.create || !dd.on_measurement || !dd.destroy)
    throw PluginHostError("plugin '" + std::string(dd.id) + "' (" + where +
                          "): descriptor lacks create, on_measurement or destroy");
  PluginInfo& info = lib->info_;
  info.id = lib->id_;
  info.version = lib->version_;
  info.description = lib->description_;
  info.path = lib->path_;
  info.abi_major = dd.abi_major;
  info.abi_minor = dd.abi_minor;
  info.consumes = dd.consumes;
  info.emits = dd.emits;
  info.has_start = dd.start != nullptr;
  info.has_stop = dd.stop != nullptr;
  return lib;
}

// ---------------------------------------------------------------------------------------------
// Search path.

namespace {

fs::path defaultPluginDir() {
  std::error_code ec;
  const fs::path exe = boost::dll::program_location(ec);
  if (ec) return {};
  return exe.parent_path().parent_path() / "lib" / "superodom" / "plugins";
}

bool looksLikePath(const std::string& ref) {
  return ref.find('/') != std::string::npos ||
         (ref.size() > 3 && ref.compare(ref.size() - 3, 3, ".so") == 0);
}

}  // namespace

std::vector<fs::path> pluginSearchPath(const std::vector<std::string>& extra_dirs) {
  std::vector<fs::path> dirs;
  for (const auto& d : extra_dirs) dirs.emplace_back(d);
  if (const char* env = std::getenv("SUPERODOM_PLUGIN_PATH")) {
    std::stringstream ss(env);
    std::string item;
    while (std::getline(ss, item, ':'))
      if (!item.empty()) dirs.emplace_back(item);
  }
  const fs::path def = defaultPluginDir();
  if (!def.empty()) dirs.push_back(def);
  return dirs;
}

fs::path resolvePlugin(const std::string& reference, const std::vector<std::string>& extra_dirs) {
  std::error_code ec;
  if (reference.empty()) throw PluginHostError("plugin library name is empty");
  if (reference.find('/') != std::string::npos) {
    if (fs::is_regular_file(reference, ec)) return fs::path(reference);
    throw PluginHostError("plugin library '" + reference + "' not found");
  }
  std::vector<std::string> candidates;
  if (looksLikePath(reference)) {
    candidates.push_back(reference);
  } else {
    candidates.push_back("libsuperodom_" + reference + ".so");
    candidates.push_back("lib" + reference + ".so");
    candidates.push_back(reference + ".so");
  }
  std::vector<std::string> searched;
  for (const auto& dir : pluginSearchPath(extra_dirs)) {
    for (const auto& c : candidates) {
      const fs::path p = dir / c;
      searched.push_back(p.string());
      if (fs::is_regular_file(p, ec)) return p;
    }
  }
  std::string msg = "plugin '" + reference + "' not found; searched:";
  for (const auto& s : searched) msg += " " + s;
  if (searched.empty()) msg += " (no search directories)";
  throw PluginHostError(msg);
}

std::vector<fs::path> discoverPlugins(const std::vector<std::string>& extra_dirs) {
  std::vector<fs::path> found;
  std::set<std::string> names;
  std::error_code ec;
  for (const auto& dir : pluginSearchPath(extra_dirs)) {
    if (!fs::is_directory(dir, ec)) continue;
    std::vector<fs::path> here;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      const std::string fn = e.path().filename().string();
      if (e.is_regular_file(ec) && fn.size() > 3 && fn.compare(fn.size() - 3, 3, ".so") == 0)
        here.push_back(e.path());
    }
    std::sort(here.begin(), here.end());
    for (const auto& p : here)
      if (names.insert(p.filename().string()).second) found.push_back(p);
  }
  return found;
}

// ---------------------------------------------------------------------------------------------
// Instances and the C trampolines of sod_host_api.

struct PluginInstance::Context {
  HostServices* services = nullptr;
  std::string name;
};

namespace {

constexpr size_t kErrorCapacity = 2048;
// Longest log message / health reason taken from a plugin [bytes]; the rest is cut off.
constexpr size_t kMaxPluginText = 64 * 1024;

PluginInstance::Context* ctxOf(void* ctx) { return static_cast<PluginInstance::Context*>(ctx); }

void hostLog(void* ctx, int32_t level, const char* message) {
  auto* c = ctxOf(ctx);
  if (!c || !c->services) return;
  const int32_t lv = std::clamp<int32_t>(level, SOD_LOG_DEBUG, SOD_LOG_ERROR);
  c->services->log(c->name, static_cast<sod_log_level>(lv), boundedText(message, kMaxPluginText));
}

int32_t hostPredictState(void* ctx, sod_time_ns t, sod_imu_state* out) {
  auto* c = ctxOf(ctx);
  if (!c || !c->services || !out) return SOD_INVALID_ARGUMENT;
  // The caller's struct may be older (smaller) than ours: answer into a full local copy.
  sod_imu_state full;
  std::memset(&full, 0, sizeof(full));
  full.struct_size = sizeof(full);
  const uint32_t caller_size = out->struct_size ? out->struct_size : sizeof(sod_imu_state);
  const sod_status st = c->services->predictState(c->name, t, &full);
  std::memcpy(out, &full, std::min<size_t>(caller_size, sizeof(full)));
  out->struct_size = std::min<uint32_t>(caller_size, sizeof(full));
  return st;
}

int32_t hostPreintegrate(void* ctx, sod_time_ns t0, sod_time_ns t1, sod_imu_delta* out) {
  auto* c = ctxOf(ctx);
  if (!c || !c->services || !out) return SOD_INVALID_ARGUMENT;
  sod_imu_delta full;
  std::memset(&full, 0, sizeof(full));
  full.struct_size = sizeof(full);
  const uint32_t caller_size = out->struct_size ? out->struct_size : sizeof(sod_imu_delta);
  const sod_status st = c->services->preintegrate(c->name, t0, t1, &full);
  std::memcpy(out, &full, std::min<size_t>(caller_size, sizeof(full)));
  out->struct_size = std::min<uint32_t>(caller_size, sizeof(full));
  return st;
}

int32_t hostSubmitFactor(void* ctx, const sod_factor* factor) {
  auto* c = ctxOf(ctx);
  if (!c || !c->services || !factor) return SOD_INVALID_ARGUMENT;
  sod_factor f;
  std::memset(&f, 0, sizeof(f));
  std::memcpy(&f, factor, std::min<size_t>(factor->struct_size, sizeof(f)));
  f.struct_size = sizeof(f);
  std::string reason;
  if (factor->struct_size < offsetof(sod_factor, covariance) + sizeof(f.covariance)) {
    reason = "factor struct_size " + std::to_string(factor->struct_size) + " is too small";
  } else if (validateFactor(f, &reason)) {
    return c->services->submitFactor(c->name, f);
  }
  c->services->factorRejected(c->name, f, reason);
  return SOD_INVALID_ARGUMENT;
}

void hostReportHealth(void* ctx, int32_t state, sod_time_ns t, const char* reason) {
  auto* c = ctxOf(ctx);
  if (!c || !c->services) return;
  const int32_t s = std::clamp<int32_t>(state, SOD_HEALTH_OK, SOD_HEALTH_FAILED);
  c->services->reportHealth(c->name, static_cast<sod_health_state>(s), t,
                            boundedText(reason, kMaxPluginText));
}

int32_t hostGetExtrinsic(void* ctx, const char* sensor, sod_pose* T_B_S) {
  auto* c = ctxOf(ctx);
  if (!c || !c->services || !sensor || !T_B_S) return SOD_INVALID_ARGUMENT;
  return c->services->getExtrinsic(c->name, sensor, T_B_S);
}

int32_t hostPublishProduct(void* ctx, const sod_product* product) {
  auto* c = ctxOf(ctx);
  if (!c || !c->services || !product || product->struct_size < offsetof(sod_product, xyz))
    return SOD_INVALID_ARGUMENT;
  sod_product p;
  std::memset(&p, 0, sizeof(p));
  std::memcpy(&p, product, std::min<size_t>(product->struct_size, sizeof(p)));
  p.struct_size = sizeof(p);
  std::string reason;
  if (!validateProduct(p, &reason)) {
    c->services->log(c->name, SOD_LOG_WARN, "product refused: " + reason);
    return SOD_INVALID_ARGUMENT;
  }
  return c->services->publishProduct(c->name, p);
}

}  // namespace

sod_time_ns measurementTime(const sod_measurement& m) {
  if (!m.payload) return 0;
  switch (m.kind) {
    case SOD_MEAS_IMU:
      return static_cast<const sod_imu_sample*>(m.payload)->t;
    case SOD_MEAS_POINT_CLOUD:
      return static_cast<const sod_point_cloud*>(m.payload)->t;
    case SOD_MEAS_IMAGE:
      return static_cast<const sod_image_frame*>(m.payload)->t;
    case SOD_MEAS_WHEEL:
      return static_cast<const sod_wheel_odometry*>(m.payload)->t;
    case SOD_MEAS_GNSS:
      return static_cast<const sod_gnss_fix*>(m.payload)->t;
    case SOD_MEAS_GENERIC:
      return static_cast<const sod_generic_payload*>(m.payload)->t;
    default:
      return 0;
  }
}

namespace {

// The plugin's err buffer, read within its capacity: a plugin that breaks the ABI's rule (a
// NUL-terminated message of at most err_cap bytes) must not make the host read past the buffer.
std::string messageOf(const char* buf, size_t cap) {
  const void* nul = std::memchr(buf, '\0', cap);
  if (nul == buf) return "(no message)";
  if (!nul)
    return sanitizeUtf8(std::string_view(buf, cap - 1)) + " [message not NUL-terminated within " +
           std::to_string(cap) + " bytes: truncated]";
  return sanitizeUtf8(std::string_view(buf, static_cast<const char*>(nul) - buf));
}

}  // namespace

PluginInstance::PluginInstance(std::shared_ptr<PluginLibrary> library, std::string name,
                               const std::string& params_json, HostServices* services)
    : library_(std::move(library)), name_(std::move(name)), context_(new Context()) {
  context_->services = services;
  context_->name = name_;
  api_.struct_size = sizeof(api_);
  api_.abi_major = SOD_ABI_VERSION_MAJOR;
  api_.abi_minor = SOD_ABI_VERSION_MINOR;
  api_.ctx = context_.get();
  api_.log = &hostLog;
  api_.predict_state = &hostPredictState;
  api_.preintegrate = &hostPreintegrate;
  api_.submit_factor = &hostSubmitFactor;
  api_.report_health = &hostReportHealth;
  api_.get_extrinsic = &hostGetExtrinsic;
  api_.publish_product = &hostPublishProduct;
  library_path_ = library_->path().string();
  char err[kErrorCapacity] = {0};
  const PluginCall call = callInfo("create");
  PluginCallScope scope(&call);
  const int32_t st = descriptor().create(&api_, params_json.c_str(), &instance_, err, sizeof(err));
  if (st != SOD_OK || !instance_) {
    instance_ = nullptr;
    throw PluginHostError("plugin '" + name_ + "' (" + descriptor().id +
                          "): create failed: " + messageOf(err, sizeof(err)));
  }
}

PluginInstance::~PluginInstance() {
  if (!instance_) return;
  if (started_) {
    try {
      stop();
    } catch (const std::exception&) {
      // Destruction must proceed; the error was the plugin's and stop() already reported it.
    }
  }
  const PluginCall call = callInfo("destroy");
  PluginCallScope scope(&call);
  descriptor().destroy(instance_);
  instance_ = nullptr;
}

PluginCall PluginInstance::callInfo(const char* what) const {
  PluginCall c;
  c.instance = name_.c_str();
  c.library = library_path_.c_str();
  c.call = what;
  return c;
}

void PluginInstance::start() {
  if (started_) return;
  if (descriptor().start) {
    char err[kErrorCapacity] = {0};
    const PluginCall call = callInfo("start");
    PluginCallScope scope(&call);
    if (descriptor().start(instance_, err, sizeof(err)) != SOD_OK)
      throw PluginHostError("plugin '" + name_ + "': start failed: " + messageOf(err, sizeof(err)));
  }
  started_ = true;
}

sod_status PluginInstance::process(const sod_measurement& m, std::string* error) {
  char err[kErrorCapacity] = {0};
  PluginCall call = callInfo("on_measurement");
  call.sensor = m.sensor;
  call.t = measurementTime(m);
  PluginCallScope scope(&call);
  const int32_t st = descriptor().on_measurement(instance_, &m, err, sizeof(err));
  if (st != SOD_OK && error) *error = messageOf(err, sizeof(err));
  return static_cast<sod_status>(st);
}

void PluginInstance::stop() {
  if (!started_) return;
  started_ = false;
  if (descriptor().stop) {
    char err[kErrorCapacity] = {0};
    const PluginCall call = callInfo("stop");
    PluginCallScope scope(&call);
    if (descriptor().stop(instance_, err, sizeof(err)) != SOD_OK)
      throw PluginHostError("plugin '" + name_ + "': stop failed: " + messageOf(err, sizeof(err)));
  }
}

namespace {
std::string maskNames(uint32_t mask, const std::vector<std::pair<uint32_t, const char*>>& names) {
  std::string out;
  for (const auto& [bit, n] : names) {
    if (mask & bit) {
      if (!out.empty()) out += ",";
      out += n;
    }
  }
  return out.empty() ? "-" : out;
}
}  // namespace

std::string measurementKindNames(uint32_t mask) {
  return maskNames(mask, {{SOD_MEAS_IMU, "imu"},
                          {SOD_MEAS_POINT_CLOUD, "point_cloud"},
                          {SOD_MEAS_IMAGE, "image"},
                          {SOD_MEAS_WHEEL, "wheel"},
                          {SOD_MEAS_GNSS, "gnss"},
                          {SOD_MEAS_GENERIC, "generic"}});
}

std::string factorKindNames(uint32_t mask) {
  return maskNames(mask, {{SOD_FACTOR_RELATIVE_POSE, "relative_pose"},
                          {SOD_FACTOR_ABSOLUTE_POSITION, "absolute_position"},
                          {SOD_FACTOR_ABSOLUTE_POSE, "absolute_pose"},
                          {SOD_FACTOR_BODY_VELOCITY, "body_velocity"}});
}

}  // namespace superodom
