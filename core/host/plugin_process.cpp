#include "core/host/plugin_process.h"

#include "core/host/plugin_guard.h"

#define BOOST_DLL_USE_STD_FS
#include <boost/dll/runtime_symbol_info.hpp>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <functional>
#include <map>
#include <optional>
#include <stdexcept>

extern char** environ;

namespace superodom {
namespace fs = std::filesystem;

namespace {

// --- frames ---------------------------------------------------------------------------------

enum Msg : uint32_t {
  // host -> child: calls (each answered by one kReply)
  kLoad = 1,
  kCreate,
  kStart,
  kMeasure,
  kStop,
  kDestroy,
  // child -> host
  kReply = 20,
  kLog,
  kPredict,       // answered by kServiceReply
  kPreintegrate,  // answered by kServiceReply
  kSubmit,        // answered by kServiceReply
  kRejected,
  kHealth,
  kExtrinsic,  // answered by kServiceReply
  kProduct,    // answered by kServiceReply
  // host -> child
  kServiceReply = 40,
};

// Longest frame either side accepts [bytes]: a large product (a LiDAR map of tens of millions of
// points) fits, a corrupted length does not make the reader allocate without bound.
constexpr uint64_t kMaxFrame = 1ull << 31;

struct FrameHeader {
  uint32_t type;
  uint32_t reserved;
  uint64_t length;
};

class ProtocolError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

bool writeAll(int fd, const void* data, size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::send(fd, p, n, MSG_NOSIGNAL);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return false;
    p += w;
    n -= static_cast<size_t>(w);
  }
  return true;
}

bool sendFrame(int fd, uint32_t type, const std::string& payload) {
  const FrameHeader h{type, 0, payload.size()};
  return writeAll(fd, &h, sizeof(h)) && writeAll(fd, payload.data(), payload.size());
}

// Reads frames through a buffer, so that a burst of small frames (a plugin logging hundreds
// of lines per call) costs one recv, not two per frame.
class FrameReader {
 public:
  explicit FrameReader(int fd) : fd_(fd) {}
  // False at the end of the stream; throws ProtocolError on an impossible frame.
  bool next(uint32_t* type, std::string* payload) {
    if (!fill(sizeof(FrameHeader))) return false;
    FrameHeader h;
    std::memcpy(&h, buf_.data() + pos_, sizeof(h));
    if (h.length > kMaxFrame)
      throw ProtocolError("frame of " + std::to_string(h.length) + " bytes (type " +
                          std::to_string(h.type) + ")");
    if (!fill(sizeof(h) + h.length)) throw ProtocolError("stream ended inside a frame");
    payload->assign(buf_.data() + pos_ + sizeof(h), h.length);
    pos_ += sizeof(h) + h.length;
    *type = h.type;
    return true;
  }

 private:
  // At least n unread bytes in the buffer; false at the end of the stream.
  bool fill(size_t n) {
    if (buf_.size() - pos_ >= n) return true;
    buf_.erase(0, pos_);
    pos_ = 0;
    while (buf_.size() < n) {
      const size_t have = buf_.size();
      const size_t want = std::max<size_t>(n - have, kChunk);
      buf_.resize(have + want);
      const ssize_t r = ::recv(fd_, buf_.data() + have, want, 0);
      if (r < 0 && errno == EINTR) {
        buf_.resize(have);
        continue;
      }
      if (r <= 0) {
        buf_.resize(have);
        return false;
      }
      buf_.resize(have + static_cast<size_t>(r));
    }
    return true;
  }
  static constexpr size_t kChunk = 64 * 1024;
  int fd_;
  std::string buf_;
  size_t pos_ = 0;
};

struct Out {
  std::string b;
  template <class T>
  Out& pod(const T& v) {
    b.append(reinterpret_cast<const char*>(&v), sizeof(T));
    return *this;
  }
  Out& bytes(const void* p, size_t n) {
    pod<uint64_t>(n);
    if (n) b.append(static_cast<const char*>(p), n);
    return *this;
  }
  Out& str(const std::string& s) { return bytes(s.data(), s.size()); }
};

struct In {
  explicit In(const std::string& s) : p(s.data()), n(s.size()) {}
  const char* p;
  size_t n;
  size_t off = 0;
  void need(uint64_t k) const {
    if (k > n - off) throw ProtocolError("truncated frame");
  }
  template <class T>
  T pod() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, p + off, sizeof(T));
    off += sizeof(T);
    return v;
  }
  // A byte array in place (valid while the frame's string lives).
  const char* bytes(uint64_t* len) {
    *len = pod<uint64_t>();
    need(*len);
    const char* at = p + off;
    off += *len;
    return at;
  }
  std::string str() {
    uint64_t len = 0;
    const char* at = bytes(&len);
    return std::string(at, len);
  }
};

// An ABI struct that starts with struct_size, copied from `src` into a zeroed full-size struct
// by the versioning rule (min(struct_size, sizeof) bytes).
template <class T>
T fullStruct(const T* src) {
  T out;
  std::memset(&out, 0, sizeof(out));
  if (src) std::memcpy(&out, src, std::min<size_t>(src->struct_size, sizeof(T)));
  out.struct_size = sizeof(T);
  return out;
}

// --- measurements on the wire ---------------------------------------------------------------

void encodeMeasurement(const sod_measurement& m, Out* o) {
  o->pod<uint32_t>(m.kind).str(m.sensor ? m.sensor : "");
  switch (m.kind) {
    case SOD_MEAS_IMU:
      o->pod(fullStruct(static_cast<const sod_imu_sample*>(m.payload)));
      break;
    case SOD_MEAS_WHEEL:
      o->pod(fullStruct(static_cast<const sod_wheel_odometry*>(m.payload)));
      break;
    case SOD_MEAS_GNSS:
      o->pod(fullStruct(static_cast<const sod_gnss_fix*>(m.payload)));
      break;
    case SOD_MEAS_POINT_CLOUD: {
      const auto c = fullStruct(static_cast<const sod_point_cloud*>(m.payload));
      const size_t n = c.num_points;
      o->pod(c.t).pod(c.num_points);
      o->bytes(c.xyz, c.xyz ? 3 * n * sizeof(float) : 0);
      o->pod<uint8_t>(c.time_offset != nullptr).bytes(c.time_offset, c.time_offset ? n * 8 : 0);
      o->pod<uint8_t>(c.ring != nullptr).bytes(c.ring, c.ring ? n * 2 : 0);
      o->pod<uint8_t>(c.intensity != nullptr).bytes(c.intensity, c.intensity ? n * 4 : 0);
      break;
    }
    case SOD_MEAS_IMAGE: {
      const auto f = fullStruct(static_cast<const sod_image_frame*>(m.payload));
      const uint32_t views = std::min<uint32_t>(f.num_views, 2);
      o->pod(f.t).pod(views);
      for (uint32_t v = 0; v < views; ++v) {
        const sod_image_view& iv = f.views[v];
        o->pod(iv.width).pod(iv.height).pod(iv.stride).pod<int32_t>(iv.encoding);
        o->bytes(iv.data, iv.data ? static_cast<size_t>(iv.height) * iv.stride : 0);
      }
      break;
    }
    case SOD_MEAS_GENERIC: {
      const auto g = fullStruct(static_cast<const sod_generic_payload*>(m.payload));
      o->pod(g.t).str(g.type_name ? g.type_name : "").bytes(g.data, g.data ? g.size : 0);
      break;
    }
    default:
      break;
  }
}

// The child's copy of a measurement: the ABI structs point into `frame`.
struct DecodedMeasurement {
  std::string frame, sensor, type_name;
  sod_measurement envelope{};
  sod_imu_sample imu{};
  sod_wheel_odometry wheel{};
  sod_gnss_fix gnss{};
  sod_point_cloud cloud{};
  sod_image_frame image{};
  sod_generic_payload generic{};
  // Arrays copied to aligned storage (the frame's bytes need not be aligned for float/int64).
  std::vector<float> xyz, intensity;
  std::vector<int64_t> time_offset;
  std::vector<uint16_t> ring;
  std::vector<std::vector<uint8_t>> image_data;
};

template <class T>
std::vector<T> arrayOf(In* in, uint64_t expected_count) {
  uint64_t len = 0;
  const char* at = in->bytes(&len);
  if (len != expected_count * sizeof(T)) throw ProtocolError("array of the wrong size");
  std::vector<T> v(expected_count);
  if (len) std::memcpy(v.data(), at, len);
  return v;
}

void decodeMeasurement(In* in, DecodedMeasurement* d) {
  d->envelope.struct_size = sizeof(sod_measurement);
  d->envelope.kind = in->pod<uint32_t>();
  d->sensor = in->str();
  d->envelope.sensor = d->sensor.c_str();
  switch (d->envelope.kind) {
    case SOD_MEAS_IMU:
      d->imu = in->pod<sod_imu_sample>();
      d->envelope.payload = &d->imu;
      break;
    case SOD_MEAS_WHEEL:
      d->wheel = in->pod<sod_wheel_odometry>();
      d->envelope.payload = &d->wheel;
      break;
    case SOD_MEAS_GNSS:
      d->gnss = in->pod<sod_gnss_fix>();
      d->envelope.payload = &d->gnss;
      break;
    case SOD_MEAS_POINT_CLOUD: {
      sod_point_cloud& c = d->cloud;
      c.struct_size = sizeof(c);
      c.t = in->pod<sod_time_ns>();
      c.num_points = in->pod<uint32_t>();
      const uint64_t n = c.num_points;
      {
        uint64_t len = 0;
        const char* at = in->bytes(&len);
        if (len != 0 && len != 3 * n * sizeof(float)) throw ProtocolError("cloud xyz size");
        d->xyz.resize(len / sizeof(float));
        if (len) std::memcpy(d->xyz.data(), at, len);
        c.xyz = len ? d->xyz.data() : nullptr;
      }
      if (in->pod<uint8_t>()) {
        d->time_offset = arrayOf<int64_t>(in, n);
        c.time_offset = d->time_offset.data();
      } else {
        arrayOf<int64_t>(in, 0);
      }
      if (in->pod<uint8_t>()) {
        d->ring = arrayOf<uint16_t>(in, n);
        c.ring = d->ring.data();
      } else {
        arrayOf<uint16_t>(in, 0);
      }
      if (in->pod<uint8_t>()) {
        d->intensity = arrayOf<float>(in, n);
        c.intensity = d->intensity.data();
      } else {
        arrayOf<float>(in, 0);
      }
      d->envelope.payload = &c;
      break;
    }
    case SOD_MEAS_IMAGE: {
      sod_image_frame& f = d->image;
      f.struct_size = sizeof(f);
      f.t = in->pod<sod_time_ns>();
      f.num_views = in->pod<uint32_t>();
      if (f.num_views > 2) throw ProtocolError("more than two image views");
      d->image_data.resize(f.num_views);
      for (uint32_t v = 0; v < f.num_views; ++v) {
        sod_image_view& iv = f.views[v];
        iv.struct_size = sizeof(iv);
        iv.width = in->pod<uint32_t>();
        iv.height = in->pod<uint32_t>();
        iv.stride = in->pod<uint32_t>();
        iv.encoding = static_cast<sod_image_encoding>(in->pod<int32_t>());
        uint64_t len = 0;
        const char* at = in->bytes(&len);
        d->image_data[v].assign(at, at + len);
        iv.data = len ? d->image_data[v].data() : nullptr;
      }
      d->envelope.payload = &f;
      break;
    }
    case SOD_MEAS_GENERIC: {
      sod_generic_payload& g = d->generic;
      g.struct_size = sizeof(g);
      g.t = in->pod<sod_time_ns>();
      d->type_name = in->str();
      g.type_name = d->type_name.c_str();
      uint64_t len = 0;
      const char* at = in->bytes(&len);
      d->image_data.assign(1, std::vector<uint8_t>(at, at + len));
      g.data = len ? d->image_data[0].data() : nullptr;
      g.size = len;
      d->envelope.payload = &g;
      break;
    }
    default:
      throw ProtocolError("unknown measurement kind " + std::to_string(d->envelope.kind));
  }
}

std::string describeStatus(int status) {
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    const char* name = sig == SIGSEGV   ? "SIGSEGV (segmentation fault)"
                       : sig == SIGABRT ? "SIGABRT (abort)"
                       : sig == SIGBUS  ? "SIGBUS (bus error)"
                       : sig == SIGFPE  ? "SIGFPE (arithmetic exception)"
                       : sig == SIGILL  ? "SIGILL (illegal instruction)"
                       : sig == SIGKILL ? "SIGKILL"
                       : sig == SIGTERM ? "SIGTERM"
                                        : nullptr;
    return std::string("killed by ") + (name ? name : "signal " + std::to_string(sig));
  }
  if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status));
  return "ended (wait status " + std::to_string(status) + ")";
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Host side.

struct ProcessPluginInstance::Link {
  Link(int socket, pid_t child, HostServices* s, std::string instance)
      : fd(socket), pid(child), services(s), name(std::move(instance)) {
    reader = std::thread([this] { readLoop(); });
  }
  ~Link() {
    ::shutdown(fd, SHUT_RDWR);
    if (reader.joinable()) reader.join();
    ::close(fd);
  }

  // Sends a call and waits for its reply. False when the child died or the call timed out
  // (then `failure` says why and the child has been killed).
  bool call(uint32_t type, const std::string& payload, double timeout_s, std::string* reply,
            const std::function<std::string()>& what) {
    std::unique_lock<std::mutex> lk(mu);
    if (!failure.empty()) return false;
    reply_ready = false;
    lk.unlock();
    bool sent;
    {
      std::lock_guard<std::mutex> wl(write_mu);
      sent = sendFrame(fd, type, payload);
    }
    lk.lock();
    const auto deadline =
        std::chrono::steady_clock::now() +
        std::chrono::microseconds(static_cast<int64_t>(std::max(0.0, timeout_s) * 1e6));
    const bool done = cv.wait_until(lk, deadline, [&] { return reply_ready || ended; });
    if (reply_ready) {
      *reply = std::move(reply_payload);
      reply_ready = false;
      return true;
    }
    if (!done && sent) {
      // A hang: the child is killed, which ends the stream.
      lk.unlock();
      ::kill(pid, SIGKILL);
      lk.lock();
      cv.wait(lk, [&] { return ended; });
      if (failure.empty())
        failure = "did not return from " + what() + " within " + formatSeconds(timeout_s) +
                  " s (call timeout): the plugin process was killed";
      return false;
    }
    cv.wait(lk, [&] { return ended; });
    if (failure.empty()) failure = "the plugin process " + reap() + " during " + what();
    return false;
  }

  // The child's exit, once (waits up to 2 s after the stream ended, then kills it).
  std::string reap() {
    if (reaped) return exit_text;
    int status = 0;
    for (int i = 0; i < 200; ++i) {
      const pid_t r = ::waitpid(pid, &status, WNOHANG);
      if (r == pid) {
        reaped = true;
        break;
      }
      if (r < 0 && errno != EINTR) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (!reaped) {
      ::kill(pid, SIGKILL);
      while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
      reaped = true;
    }
    exit_text = "(pid " + std::to_string(pid) + ") " + describeStatus(status);
    return exit_text;
  }

  static std::string formatSeconds(double s) {
    char b[32];
    std::snprintf(b, sizeof(b), "%g", s);
    return b;
  }

  void serviceReply(uint64_t seq, const std::string& body) {
    Out o;
    o.pod(seq);
    o.b += body;
    std::lock_guard<std::mutex> wl(write_mu);
    sendFrame(fd, kServiceReply, o.b);
  }

  // One frame from the child: a call's reply, or a host service the plugin asked for.
  void handle(uint32_t type, const std::string& payload) {
    In in(payload);
    switch (type) {
      case kReply: {
        std::lock_guard<std::mutex> lk(mu);
        reply_payload = payload;
        reply_ready = true;
        cv.notify_all();
        return;
      }
      case kLog: {
        const int32_t level = std::clamp<int32_t>(in.pod<int32_t>(), SOD_LOG_DEBUG, SOD_LOG_ERROR);
        services->log(name, static_cast<sod_log_level>(level), sanitizeUtf8(in.str()));
        return;
      }
      case kHealth: {
        const int32_t st = std::clamp<int32_t>(in.pod<int32_t>(), SOD_HEALTH_OK, SOD_HEALTH_FAILED);
        const sod_time_ns t = in.pod<sod_time_ns>();
        services->reportHealth(name, static_cast<sod_health_state>(st), t,
                               sanitizeUtf8(in.str()));
        return;
      }
      case kRejected: {
        const sod_factor f = in.pod<sod_factor>();
        services->factorRejected(name, f, sanitizeUtf8(in.str()));
        return;
      }
      case kPredict: {
        const uint64_t seq = in.pod<uint64_t>();
        const sod_time_ns t = in.pod<sod_time_ns>();
        sod_imu_state s;
        std::memset(&s, 0, sizeof(s));
        s.struct_size = sizeof(s);
        const sod_status st = services->predictState(name, t, &s);
        serviceReply(seq, Out().pod<int32_t>(st).pod(s).b);
        return;
      }
      case kPreintegrate: {
        const uint64_t seq = in.pod<uint64_t>();
        const sod_time_ns t0 = in.pod<sod_time_ns>(), t1 = in.pod<sod_time_ns>();
        sod_imu_delta d;
        std::memset(&d, 0, sizeof(d));
        d.struct_size = sizeof(d);
        const sod_status st = services->preintegrate(name, t0, t1, &d);
        serviceReply(seq, Out().pod<int32_t>(st).pod(d).b);
        return;
      }
      case kSubmit: {
        const uint64_t seq = in.pod<uint64_t>();
        sod_factor f = in.pod<sod_factor>();
        f.struct_size = sizeof(f);
        // Validated in the child by the in-process code; checked again here so that nothing a
        // corrupted child sends can reach the estimator unchecked.
        std::string reason;
        sod_status st;
        if (validateFactor(f, &reason)) {
          st = services->submitFactor(name, f);
        } else {
          services->factorRejected(name, f, reason);
          st = SOD_INVALID_ARGUMENT;
        }
        serviceReply(seq, Out().pod<int32_t>(st).b);
        return;
      }
      case kExtrinsic: {
        const uint64_t seq = in.pod<uint64_t>();
        const std::string sensor = in.str();
        sod_pose pose{};
        const sod_status st = services->getExtrinsic(name, sensor, &pose);
        serviceReply(seq, Out().pod<int32_t>(st).pod(pose).b);
        return;
      }
      case kProduct: {
        const uint64_t seq = in.pod<uint64_t>();
        sod_product p;
        std::memset(&p, 0, sizeof(p));
        p.struct_size = sizeof(p);
        p.kind = in.pod<uint32_t>();
        p.t = in.pod<sod_time_ns>();
        const std::string pname = in.str(), frame = in.str();
        p.num_points = in.pod<uint32_t>();
        const std::vector<float> xyz = arrayOf<float>(&in, 3ull * p.num_points);
        std::vector<float> intensity;
        if (in.pod<uint8_t>()) intensity = arrayOf<float>(&in, p.num_points);
        p.name = pname.c_str();
        p.frame = frame.c_str();
        p.xyz = p.num_points ? xyz.data() : nullptr;
        p.intensity = intensity.empty() ? nullptr : intensity.data();
        std::string reason;
        sod_status st = SOD_INVALID_ARGUMENT;
        if (validateProduct(p, &reason))
          st = services->publishProduct(name, p);
        else
          services->log(name, SOD_LOG_WARN, "product refused: " + reason);
        serviceReply(seq, Out().pod<int32_t>(st).b);
        return;
      }
      default:
        throw ProtocolError("unexpected frame type " + std::to_string(type));
    }
  }

  void readLoop() {
    std::string error;
    try {
      uint32_t type = 0;
      std::string payload;
      FrameReader frames(fd);
      while (frames.next(&type, &payload)) handle(type, payload);
    } catch (const std::exception& e) {
      error = std::string("broken protocol from the plugin process: ") + e.what();
      ::kill(pid, SIGKILL);
    }
    std::lock_guard<std::mutex> lk(mu);
    ended = true;
    if (!error.empty() && failure.empty()) failure = error;
    cv.notify_all();
  }

  int fd;
  pid_t pid;
  HostServices* services;
  std::string name;
  std::thread reader;
  std::mutex write_mu;
  std::mutex mu;
  std::condition_variable cv;
  bool reply_ready = false, ended = false, reaped = false;
  std::string reply_payload, failure, exit_text;
};

fs::path pluginProcessExecutable() {
  std::error_code ec;
  if (const char* env = std::getenv("SUPERODOM_PLUGIN_PROCESS")) {
    if (fs::is_regular_file(env, ec) && ::access(env, X_OK) == 0) return fs::path(env);
    throw PluginHostError(std::string("SUPERODOM_PLUGIN_PROCESS '") + env +
                          "' is not an executable file");
  }
  // Beside the running program or the module holding this code (the CLI, the embedding
  // library, a test program), or in ../bin from it: the build tree and the install layout.
  std::vector<fs::path> dirs;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) dirs.push_back(self.parent_path());
  for (const fs::path& module :
       {fs::path(boost::dll::this_line_location(ec)), fs::path(boost::dll::program_location(ec))}) {
    if (module.empty()) continue;
    dirs.push_back(module.parent_path());
    dirs.push_back(module.parent_path().parent_path() / "bin");
  }
  std::vector<fs::path> looked;
  for (const auto& d : dirs) {
    const fs::path candidate = d / kPluginProcessExecutable;
    if (std::find(looked.begin(), looked.end(), candidate) != looked.end()) continue;
    looked.push_back(candidate);
    if (fs::is_regular_file(candidate, ec) && ::access(candidate.c_str(), X_OK) == 0)
      return candidate;
  }
  std::string msg = std::string("isolation 'process' needs the executable ") +
                    kPluginProcessExecutable + "; not found at:";
  for (const auto& l : looked) msg += " " + l.string();
  throw PluginHostError(msg + " (or set SUPERODOM_PLUGIN_PROCESS)");
}

ProcessPluginInstance::ProcessPluginInstance(const fs::path& library, std::string name,
                                             const std::string& params_json,
                                             HostServices* services,
                                             const ProcessPluginOptions& options)
    : library_(library),
      name_(std::move(name)),
      params_(params_json),
      services_(services),
      options_(options) {
  try {
    launch();
    create();
  } catch (...) {
    shutdown();
    throw;
  }
}

ProcessPluginInstance::ProcessPluginInstance(const fs::path& library,
                                             const ProcessPluginOptions& options)
    : library_(library), name_("probe"), services_(&probe_services_), options_(options) {}

PluginInfo ProcessPluginInstance::probe(const fs::path& library,
                                        const ProcessPluginOptions& options) {
  ProcessPluginInstance p(library, options);
  try {
    p.launch();
  } catch (...) {
    p.shutdown();
    throw;
  }
  PluginInfo info = p.info_;
  p.shutdown();
  return info;
}

ProcessPluginInstance::~ProcessPluginInstance() {
  try {
    if (started_ && alive()) stop();
  } catch (const std::exception&) {
    // The plugin's stop failed; destruction proceeds.
  }
  shutdown();
}

void ProcessPluginInstance::launch() {
  const fs::path exe = pluginProcessExecutable();
  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0)
    throw PluginHostError("plugin '" + name_ + "': socketpair: " + std::strerror(errno));
  // The child's end becomes its fd 3 (dup2 clears close-on-exec); every other descriptor of
  // this process, including other plugins' sockets, is close-on-exec and stays out of it.
  int child_end = sv[1];
  if (child_end == 3) {
    child_end = ::fcntl(sv[1], F_DUPFD_CLOEXEC, 10);
    ::close(sv[1]);
  }
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, child_end, 3);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  // Its own process group: a Ctrl-C at the terminal reaches the host, which stops the plugin
  // in order; the child ends when its socket closes.
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setpgroup(&attr, 0);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGMASK);
  const std::string exe_s = exe.string();
  std::vector<char*> argv = {const_cast<char*>(exe_s.c_str()), const_cast<char*>("3"), nullptr};
  pid_t pid = -1;
  const int rc = ::posix_spawn(&pid, exe_s.c_str(), &fa, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  ::close(child_end);
  if (rc != 0) {
    ::close(sv[0]);
    throw PluginHostError("plugin '" + name_ + "': cannot start the plugin process " + exe_s +
                          ": " + std::strerror(rc));
  }
  pid_ = pid;
  link_ = std::make_unique<Link>(sv[0], pid, services_, name_);

  const std::string where = "plugin '" + name_ + "' (library " + library_.string() + "): ";
  std::string reply;
  if (!link_->call(kLoad, Out().str(library_.string()).b,
                   std::max(options_.call_timeout_s, options_.start_timeout_s), &reply,
                   [] { return std::string("library load"); }))
    throw PluginProcessDied(where + failure());
  In in(reply);
  if (!in.pod<uint8_t>()) throw PluginHostError(in.str());
  in.str();
  info_.id = sanitizeUtf8(in.str());
  info_.version = sanitizeUtf8(in.str());
  info_.description = sanitizeUtf8(in.str());
  info_.path = in.str();
  info_.abi_major = in.pod<uint32_t>();
  info_.abi_minor = in.pod<uint32_t>();
  info_.consumes = in.pod<uint32_t>();
  info_.emits = in.pod<uint32_t>();
  info_.has_start = in.pod<uint8_t>();
  info_.has_stop = in.pod<uint8_t>();
}

void ProcessPluginInstance::create() {
  const std::string where = "plugin '" + name_ + "' (library " + library_.string() + "): ";
  std::string reply;
  if (!link_->call(kCreate, Out().str(name_).str(params_).b, options_.call_timeout_s, &reply,
                   [] { return std::string("create"); }))
    throw PluginProcessDied(where + failure());
  In c(reply);
  if (c.pod<int32_t>() != SOD_OK) throw PluginHostError(c.str());
}

void ProcessPluginInstance::shutdown() {
  if (!link_) return;
  std::string reply;
  if (alive())
    link_->call(kDestroy, std::string(), options_.call_timeout_s, &reply,
                [] { return std::string("destroy"); });
  bool reaped;
  {
    std::lock_guard<std::mutex> lk(link_->mu);
    reaped = link_->reaped;
  }
  link_.reset();  // closes the socket: a child still running ends on end-of-stream
  if (reaped) {
    pid_ = -1;
    return;
  }
  // Reap the child (it exits after destroy or at the end of the stream).
  int status = 0;
  for (int i = 0; i < 200; ++i) {
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r != 0 && !(r < 0 && errno == EINTR)) {
      pid_ = -1;
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(pid_, SIGKILL);
  while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
}

bool ProcessPluginInstance::alive() const {
  if (!link_) return false;
  std::lock_guard<std::mutex> lk(link_->mu);
  return link_->failure.empty() && !link_->ended;
}

std::string ProcessPluginInstance::failure() const {
  if (!link_) return "the plugin process is not running";
  std::lock_guard<std::mutex> lk(link_->mu);
  if (!link_->failure.empty()) return link_->failure;
  return link_->ended ? "the plugin process ended" : std::string();
}

void ProcessPluginInstance::start() {
  if (started_) return;
  std::string reply;
  if (!link_ || !link_->call(kStart, std::string(), options_.call_timeout_s, &reply,
                                [] { return std::string("start"); }))
    throw PluginProcessDied("plugin '" + name_ + "' (library " + library_.string() + "): " +
                            failure());
  In in(reply);
  if (in.pod<int32_t>() != SOD_OK) throw PluginHostError(in.str());
  started_ = true;
}

sod_status ProcessPluginInstance::process(const sod_measurement& m, std::string* error) {
  Out o;
  encodeMeasurement(m, &o);
  std::string reply;
  auto what = [&m] {
    char t[40];
    const sod_time_ns ns = measurementTime(m);
    std::snprintf(t, sizeof(t), "%lld.%09lld", static_cast<long long>(ns / 1000000000),
                  static_cast<long long>(ns % 1000000000));
    return "on_measurement (sensor '" + std::string(m.sensor ? m.sensor : "") + "', t=" + t +
           " s)";
  };
  if (!link_ || !link_->call(kMeasure, o.b, options_.call_timeout_s, &reply, what)) {
    if (error) *error = failure();
    return SOD_ERROR;
  }
  try {
    In in(reply);
    const int32_t st = in.pod<int32_t>();
    if (st != SOD_OK && error) *error = sanitizeUtf8(in.str());
    return static_cast<sod_status>(st);
  } catch (const std::exception& e) {
    if (error) *error = e.what();
    return SOD_ERROR;
  }
}

void ProcessPluginInstance::stop() {
  if (!started_) return;
  started_ = false;
  if (!alive()) return;
  std::string reply;
  if (!link_->call(kStop, std::string(), options_.call_timeout_s, &reply,
                   [] { return std::string("stop"); }))
    throw PluginProcessDied("plugin '" + name_ + "' (library " + library_.string() + "): " +
                            failure());
  In in(reply);
  if (in.pod<int32_t>() != SOD_OK) throw PluginHostError(in.str());
}

void ProcessPluginInstance::restart() {
  const bool was_started = started_;
  started_ = false;
  shutdown();
  launch();
  create();
  if (was_started) start();
}

// ---------------------------------------------------------------------------------------------
// Child side.

namespace {

// The child's end of the socket: a reader thread routes service replies to the plugin thread
// waiting for them and queues the host's calls for the main thread.
class ChildLink {
 public:
  explicit ChildLink(int fd) : fd_(fd) {
    reader_ = std::thread([this] { readLoop(); });
  }
  ~ChildLink() {
    closing_ = true;
    ::shutdown(fd_, SHUT_RDWR);
    if (reader_.joinable()) reader_.join();
  }

  // The next call from the host; false at the end of the stream.
  bool nextCall(uint32_t* type, std::string* payload) {
    std::unique_lock<std::mutex> lk(mu_);
    cv_.wait(lk, [&] { return ended_ || !calls_.empty(); });
    if (calls_.empty()) return false;
    *type = calls_.front().first;
    *payload = std::move(calls_.front().second);
    calls_.pop_front();
    return true;
  }

  void send(uint32_t type, const std::string& payload) {
    std::lock_guard<std::mutex> wl(write_mu_);
    if (type == kLog && batching_) {
      // During a call, log lines are sent together with the next other frame (the call's
      // reply at the latest): the host sees them in the same order, in far fewer writes.
      const FrameHeader h{type, 0, payload.size()};
      pending_.append(reinterpret_cast<const char*>(&h), sizeof(h));
      pending_ += payload;
      if (pending_.size() < kMaxPending) return;
      writeAll(fd_, pending_.data(), pending_.size());
      pending_.clear();
      return;
    }
    if (!pending_.empty()) {
      writeAll(fd_, pending_.data(), pending_.size());
      pending_.clear();
    }
    sendFrame(fd_, type, payload);
  }
  // Between the start of a call and its reply (the main thread's calls into the plugin).
  void setBatching(bool on) {
    std::lock_guard<std::mutex> wl(write_mu_);
    batching_ = on;
  }

  // A service request; the reply's body (after the sequence number), or false when the host
  // has gone.
  bool request(uint32_t type, const std::string& body, std::string* reply) {
    uint64_t seq;
    {
      std::lock_guard<std::mutex> lk(mu_);
      seq = ++sequence_;
      waiting_[seq];
    }
    Out o;
    o.pod(seq);
    o.b += body;
    send(type, o.b);
    std::unique_lock<std::mutex> lk(mu_);
    cv_.wait(lk, [&] { return ended_ || waiting_[seq].has_value(); });
    auto it = waiting_.find(seq);
    const bool ok = it->second.has_value();
    if (ok) *reply = std::move(*it->second);
    waiting_.erase(it);
    return ok;
  }

 private:
  void readLoop() {
    try {
      uint32_t type = 0;
      std::string payload;
      FrameReader frames(fd_);
      while (frames.next(&type, &payload)) {
        std::lock_guard<std::mutex> lk(mu_);
        if (type == kServiceReply) {
          In in(payload);
          const uint64_t seq = in.pod<uint64_t>();
          auto it = waiting_.find(seq);
          if (it != waiting_.end()) it->second = payload.substr(sizeof(uint64_t));
        } else {
          calls_.emplace_back(type, std::move(payload));
        }
        cv_.notify_all();
      }
    } catch (const std::exception&) {
      // A broken stream ends the child like a closed one.
    }
    if (!closing_) {
      // The host has gone (or closed the socket): end now, even if the plugin is stuck in a
      // call on the main thread.
      std::fflush(nullptr);
      _exit(0);
    }
    std::lock_guard<std::mutex> lk(mu_);
    ended_ = true;
    cv_.notify_all();
  }

  int fd_;
  std::thread reader_;
  std::mutex write_mu_, mu_;
  std::condition_variable cv_;
  std::deque<std::pair<uint32_t, std::string>> calls_;
  std::map<uint64_t, std::optional<std::string>> waiting_;
  uint64_t sequence_ = 0;
  bool ended_ = false;
  std::atomic<bool> closing_{false};
  static constexpr size_t kMaxPending = 256 * 1024;
  bool batching_ = false;
  std::string pending_;
};

// The host services as the plugin sees them in the child: each one a frame to the host.
class RemoteServices : public HostServices {
 public:
  explicit RemoteServices(ChildLink* link) : link_(link) {}
  void log(const std::string&, sod_log_level level, const std::string& message) override {
    link_->send(kLog, Out().pod<int32_t>(level).str(message).b);
  }
  sod_status predictState(const std::string&, sod_time_ns t, sod_imu_state* out) override {
    std::string r;
    if (!link_->request(kPredict, Out().pod(t).b, &r)) return SOD_UNAVAILABLE;
    In in(r);
    const int32_t st = in.pod<int32_t>();
    const sod_imu_state s = in.pod<sod_imu_state>();
    std::memcpy(out, &s, std::min<size_t>(out->struct_size, sizeof(s)));
    return static_cast<sod_status>(st);
  }
  sod_status preintegrate(const std::string&, sod_time_ns t0, sod_time_ns t1,
                          sod_imu_delta* out) override {
    std::string r;
    if (!link_->request(kPreintegrate, Out().pod(t0).pod(t1).b, &r)) return SOD_UNAVAILABLE;
    In in(r);
    const int32_t st = in.pod<int32_t>();
    const sod_imu_delta d = in.pod<sod_imu_delta>();
    std::memcpy(out, &d, std::min<size_t>(out->struct_size, sizeof(d)));
    return static_cast<sod_status>(st);
  }
  sod_status submitFactor(const std::string&, const sod_factor& f) override {
    std::string r;
    if (!link_->request(kSubmit, Out().pod(f).b, &r)) return SOD_UNAVAILABLE;
    return static_cast<sod_status>(In(r).pod<int32_t>());
  }
  void factorRejected(const std::string&, const sod_factor& f,
                      const std::string& reason) override {
    link_->send(kRejected, Out().pod(f).str(reason).b);
  }
  void reportHealth(const std::string&, sod_health_state state, sod_time_ns t,
                    const std::string& reason) override {
    link_->send(kHealth, Out().pod<int32_t>(state).pod(t).str(reason).b);
  }
  sod_status getExtrinsic(const std::string&, const std::string& sensor, sod_pose* T) override {
    std::string r;
    if (!link_->request(kExtrinsic, Out().str(sensor).b, &r)) return SOD_UNAVAILABLE;
    In in(r);
    const int32_t st = in.pod<int32_t>();
    *T = in.pod<sod_pose>();
    return static_cast<sod_status>(st);
  }
  sod_status publishProduct(const std::string&, const sod_product& p) override {
    Out o;
    o.pod(p.kind).pod(p.t).str(p.name ? p.name : "").str(p.frame ? p.frame : "");
    o.pod(p.num_points).bytes(p.xyz, p.xyz ? 3ull * p.num_points * sizeof(float) : 0);
    o.pod<uint8_t>(p.intensity != nullptr);
    if (p.intensity) o.bytes(p.intensity, 1ull * p.num_points * sizeof(float));
    std::string r;
    if (!link_->request(kProduct, o.b, &r)) return SOD_UNAVAILABLE;
    return static_cast<sod_status>(In(r).pod<int32_t>());
  }

 private:
  ChildLink* link_;
};

std::string statusReply(int32_t status, const std::string& message = std::string()) {
  return Out().pod(status).str(message).b;
}

}  // namespace

int runPluginProcess(int fd) {
  // Ctrl-C is the host's to handle (it stops this plugin in order); the socket's end is ours.
  ::signal(SIGINT, SIG_IGN);
  ::signal(SIGPIPE, SIG_IGN);
  ::fcntl(fd, F_SETFD, FD_CLOEXEC);  // programs the plugin starts do not inherit the socket
  installPluginCrashReport("superodom (plugin process)");
  ChildLink link(fd);
  RemoteServices services(&link);
  std::shared_ptr<PluginLibrary> library;
  std::unique_ptr<PluginInstance> instance;
  uint32_t type = 0;
  std::string payload;
  while (link.nextCall(&type, &payload)) {
    link.setBatching(true);
    try {
      In in(payload);
      switch (type) {
        case kLoad: {
          const std::string path = in.str();
          try {
            library = PluginLibrary::load(path);
          } catch (const std::exception& e) {
            link.send(kReply, Out().pod<uint8_t>(0).str(e.what()).b);
            break;
          }
          const PluginInfo& i = library->info();
          Out o;
          o.pod<uint8_t>(1).str("").str(i.id).str(i.version).str(i.description);
          o.str(i.path.string()).pod(i.abi_major).pod(i.abi_minor).pod(i.consumes).pod(i.emits);
          o.pod<uint8_t>(i.has_start).pod<uint8_t>(i.has_stop);
          link.send(kReply, o.b);
          break;
        }
        case kCreate: {
          const std::string name = in.str(), params = in.str();
          try {
            if (!library) throw PluginHostError("no library loaded");
            instance = std::make_unique<PluginInstance>(library, name, params, &services);
            link.send(kReply, statusReply(SOD_OK));
          } catch (const std::exception& e) {
            link.send(kReply, statusReply(SOD_ERROR, e.what()));
          }
          break;
        }
        case kStart:
        case kStop: {
          try {
            if (!instance) throw PluginHostError("no instance created");
            if (type == kStart)
              instance->start();
            else
              instance->stop();
            link.send(kReply, statusReply(SOD_OK));
          } catch (const std::exception& e) {
            link.send(kReply, statusReply(SOD_ERROR, e.what()));
          }
          break;
        }
        case kMeasure: {
          DecodedMeasurement m;
          decodeMeasurement(&in, &m);
          std::string err;
          const sod_status st =
              instance ? instance->process(m.envelope, &err) : SOD_ERROR;
          link.send(kReply, statusReply(st, instance ? err : "no instance created"));
          break;
        }
        case kDestroy:
          instance.reset();
          library.reset();
          link.send(kReply, statusReply(SOD_OK));
          return 0;
        default:
          link.send(kReply, statusReply(SOD_ERROR, "unknown call " + std::to_string(type)));
          break;
      }
    } catch (const std::exception& e) {
      link.send(kReply, statusReply(SOD_ERROR, std::string("plugin process: ") + e.what()));
    }
    link.setBatching(false);
  }
  // The host went away without destroy: end without calling into the plugin again.
  std::fflush(nullptr);
  _exit(0);
}

}  // namespace superodom
