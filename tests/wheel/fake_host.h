// A fake superodom host for plugin tests: loads a plugin library with dlopen through its real
// entry symbol (so the C ABI itself is exercised), records submitted factors, health reports
// and log lines, answers predict_state from a test-supplied trajectory and get_extrinsic from
// a table. submit_factor validates like the ABI promises the real host does (finite values,
// unit quaternion, symmetric positive-definite covariance, t0 < t1 for relative poses).
#pragma once

#include <dlfcn.h>
#include <superodom/plugin_abi.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom::test {

struct HealthReport {
  int32_t state;
  sod_time_ns t;
  std::string reason;
};

struct LogLine {
  int32_t level;
  std::string message;
};

// Why a factor is invalid per the ABI's validation rules, or "" when it is valid.
inline std::string factorProblem(const sod_factor& f) {
  for (double v : f.translation)
    if (!std::isfinite(v)) return "non-finite translation";
  for (double v : f.covariance)
    if (!std::isfinite(v)) return "non-finite covariance";
  const int n = f.kind == SOD_FACTOR_RELATIVE_POSE || f.kind == SOD_FACTOR_ABSOLUTE_POSE ? 6 : 3;
  if (n == 6) {
    double q2 = 0;
    for (double v : f.rotation) q2 += v * v;
    if (!(std::abs(std::sqrt(q2) - 1.0) < 1e-6)) return "non-unit quaternion";
  }
  if (f.kind == SOD_FACTOR_RELATIVE_POSE && !(f.t0 < f.t1)) return "t0 >= t1";
  const Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> C(f.covariance);
  const Eigen::MatrixXd P = C.topLeftCorner(n, n);
  if (!P.isApprox(P.transpose(), 1e-9)) return "asymmetric covariance";
  Eigen::LLT<Eigen::MatrixXd> llt(P);
  if (llt.info() != Eigen::Success) return "covariance not positive definite";
  return "";
}

class FakeHost {
 public:
  FakeHost() {
    std::memset(&api_, 0, sizeof(api_));
    api_.struct_size = sizeof(api_);
    api_.abi_major = SOD_ABI_VERSION_MAJOR;
    api_.abi_minor = SOD_ABI_VERSION_MINOR;
    api_.ctx = this;
    api_.log = [](void* ctx, int32_t level, const char* m) {
      self(ctx)->logs.push_back({level, m ? m : ""});
    };
    api_.predict_state = [](void* ctx, sod_time_ns t, sod_imu_state* out) -> int32_t {
      FakeHost* h = self(ctx);
      ++h->num_predict_calls;
      if (!h->predict) return SOD_UNAVAILABLE;
      return h->predict(t, out) ? SOD_OK : SOD_UNAVAILABLE;
    };
    api_.preintegrate = nullptr;
    api_.submit_factor = [](void* ctx, const sod_factor* f) -> int32_t {
      FakeHost* h = self(ctx);
      const std::string problem = factorProblem(*f);
      if (!problem.empty()) {
        h->rejections.push_back(problem);
        return SOD_INVALID_ARGUMENT;
      }
      h->factors.push_back(*f);
      return SOD_OK;
    };
    api_.report_health = [](void* ctx, int32_t state, sod_time_ns t, const char* reason) {
      self(ctx)->health.push_back({state, t, reason ? reason : ""});
    };
    api_.get_extrinsic = [](void* ctx, const char* sensor, sod_pose* out) -> int32_t {
      FakeHost* h = self(ctx);
      auto it = h->extrinsics.find(sensor ? sensor : "");
      if (it == h->extrinsics.end()) return SOD_INVALID_ARGUMENT;
      *out = it->second;
      return SOD_OK;
    };
  }
  FakeHost(const FakeHost&) = delete;
  FakeHost& operator=(const FakeHost&) = delete;

  const sod_host_api* api() const { return &api_; }

  // Test-facing state.
  std::vector<sod_factor> factors;
  std::vector<std::string> rejections;
  std::vector<HealthReport> health;
  std::vector<LogLine> logs;
  std::map<std::string, sod_pose> extrinsics;
  std::function<bool(sod_time_ns, sod_imu_state*)> predict;
  int num_predict_calls = 0;

  bool logged(const std::string& fragment) const {
    for (const LogLine& l : logs)
      if (l.message.find(fragment) != std::string::npos) return true;
    return false;
  }

 private:
  static FakeHost* self(void* ctx) { return static_cast<FakeHost*>(ctx); }
  sod_host_api api_;
};

// A plugin library opened with dlopen, its descriptor checked, and one instance of it.
class LoadedPlugin {
 public:
  explicit LoadedPlugin(const std::string& path) {
    handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle_) throw std::runtime_error("dlopen " + path + ": " + dlerror());
    auto entry = reinterpret_cast<sod_plugin_entry_fn>(dlsym(handle_, SOD_PLUGIN_ENTRY_SYMBOL));
    if (!entry) throw std::runtime_error("no entry symbol in " + path);
    descriptor_ = entry();
    if (!descriptor_ || descriptor_->abi_major != SOD_ABI_VERSION_MAJOR)
      throw std::runtime_error("ABI major mismatch in " + path);
  }
  ~LoadedPlugin() {
    if (instance_) descriptor_->destroy(instance_);
    if (handle_) dlclose(handle_);
  }
  LoadedPlugin(const LoadedPlugin&) = delete;
  LoadedPlugin& operator=(const LoadedPlugin&) = delete;

  const sod_plugin_descriptor& descriptor() const { return *descriptor_; }

  // create + start; returns the status and leaves the message in error().
  int32_t create(const FakeHost& host, const std::string& params) {
    if (instance_) descriptor_->destroy(instance_);
    instance_ = nullptr;
    int32_t st = descriptor_->create(host.api(), params.c_str(), &instance_, err_, sizeof(err_));
    if (st != SOD_OK) return st;
    return descriptor_->start(instance_, err_, sizeof(err_));
  }
  int32_t send(uint32_t kind, const char* sensor, const void* payload) {
    sod_measurement m;
    std::memset(&m, 0, sizeof(m));
    m.struct_size = sizeof(m);
    m.kind = kind;
    m.sensor = sensor;
    m.payload = payload;
    return descriptor_->on_measurement(instance_, &m, err_, sizeof(err_));
  }
  int32_t stop() { return descriptor_->stop(instance_, err_, sizeof(err_)); }
  std::string error() const { return err_; }

 private:
  void* handle_ = nullptr;
  const sod_plugin_descriptor* descriptor_ = nullptr;
  void* instance_ = nullptr;
  char err_[512] = {0};
};

// Helpers to read factors.
inline Eigen::Vector3d factorTranslation(const sod_factor& f) {
  return Eigen::Vector3d(f.translation[0], f.translation[1], f.translation[2]);
}
inline Eigen::Quaterniond factorRotation(const sod_factor& f) {
  return Eigen::Quaterniond(f.rotation[3], f.rotation[0], f.rotation[1], f.rotation[2]);
}
inline Eigen::Matrix<double, 6, 6> factorCovariance(const sod_factor& f) {
  return Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(f.covariance);
}
inline sod_pose makePose(const Eigen::Vector3d& t, const Eigen::Quaterniond& q) {
  sod_pose p;
  for (int i = 0; i < 3; ++i) p.translation[i] = t[i];
  const Eigen::Quaterniond n = q.normalized();
  p.rotation[0] = n.x();
  p.rotation[1] = n.y();
  p.rotation[2] = n.z();
  p.rotation[3] = n.w();
  return p;
}

}  // namespace superodom::test
