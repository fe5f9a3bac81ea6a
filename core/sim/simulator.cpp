#include "core/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "core/io/trajectory_io.h"
#include "core/sim/bag_output.h"

namespace superodom::sim {
namespace {

enum Stream { kImu = 0, kLidar = 1, kCamera = 2, kWheel = 3, kGnss = 4, kNumStreams = 5 };

// Phases of the lower-rate sensors inside their period, so their samples do not all coincide
// with IMU samples (real sensors are not synchronised) [s].
constexpr double kCameraPhase = 0.0125, kWheelPhase = 0.0071, kGnssPhase = 0.1;

std::string fmtExtrinsic(const Extrinsic& e) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(6) << "t = [" << e.translation.x() << ", "
    << e.translation.y() << ", " << e.translation.z() << "] m, q(x,y,z,w) = [" << e.rotation.x()
    << ", " << e.rotation.y() << ", " << e.rotation.z() << ", " << e.rotation.w() << "]";
  return o.str();
}

GroundTruthSample truthAt(const Trajectory& traj, double t, const ImuTruth& bias) {
  const TrajectoryState s = traj.evaluate(t);
  GroundTruthSample g;
  g.t = toNs(t);
  g.p_W = s.p_W;
  g.q_W_B = s.q_W_B().normalized();
  g.v_W = s.v_W;
  g.omega_B = s.omega_B;
  g.b_a = bias.b_a;
  g.b_g = bias.b_g;
  return g;
}

class MemorySink : public SimSink {
 public:
  explicit MemorySink(SimulatedRun& run) : run_(run) {}
  void onMeasurement(const Measurement& m, sod_time_ns arrival) override {
    run_.measurements.push_back(m);
    run_.arrival.push_back(arrival);
  }
  void onGroundTruth(const GroundTruthSample& g) override { run_.ground_truth.push_back(g); }

 private:
  SimulatedRun& run_;
};

// Forwards to the bag and keeps the TUM ground truth.
class TeeSink : public SimSink {
 public:
  TeeSink(SimSink& bag, bool keep_gt) : bag_(bag), keep_gt_(keep_gt) {}
  void onMeasurement(const Measurement& m, sod_time_ns arrival) override {
    bag_.onMeasurement(m, arrival);
  }
  void onStart(const SimulationInfo& info) override { bag_.onStart(info); }
  void onGroundTruth(const GroundTruthSample& g) override {
    bag_.onGroundTruth(g);
    if (keep_gt_) {
      StampedPose p;
      p.t = g.t;
      p.p = g.p_W;
      p.q = g.q_W_B;
      poses.push_back(p);
    }
  }
  std::vector<StampedPose> poses;

 private:
  SimSink& bag_;
  bool keep_gt_;
};

}  // namespace

const char* topicFor(const std::string& sensor) {
  if (sensor == "imu") return "/imu/data";
  if (sensor == "lidar") return "/velodyne_points";
  if (sensor == "camera") return "/camera/image_raw";
  if (sensor == "wheel") return "/wheel/odom";
  if (sensor == "gnss") return "/fix";
  if (sensor == "ground_truth") return "/ground_truth";
  throw std::invalid_argument("topicFor: unknown simulator sensor '" + sensor + "'");
}

SlipInterval parseWheelSlip(const std::string& spec) {
  std::vector<double> v;
  std::string bad;
  size_t start = 0;
  while (true) {
    const size_t colon = spec.find(':', start);
    const std::string field =
        spec.substr(start, colon == std::string::npos ? colon : colon - start);
    size_t used = 0;
    double x = std::numeric_limits<double>::quiet_NaN();
    try {
      x = std::stod(field, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (field.empty() || used != field.size() || !std::isfinite(x)) {
      throw std::invalid_argument(
          "--wheel-slip '" + spec + "': '" + field +
          "' is not a finite number (expected START:END[:FACTOR[:YAW_RATE]])");
    }
    v.push_back(x);
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  if (v.size() < 2 || v.size() > 4) {
    throw std::invalid_argument("--wheel-slip '" + spec +
                                "': expected START:END[:FACTOR[:YAW_RATE]] (2 to 4 numbers)");
  }
  if (!(v[0] >= 0.0 && v[1] > v[0])) {
    throw std::invalid_argument("--wheel-slip '" + spec + "': need 0 <= START < END [s]");
  }
  const double factor = v.size() > 2 ? v[2] : 2.5;
  if (!(factor > 0.0 && factor <= 100.0)) {
    throw std::invalid_argument("--wheel-slip '" + spec + "': FACTOR must be in (0, 100]");
  }
  SlipInterval s{v[0], v[1], factor - 1.0};  // measured = true * (1 + gain)
  s.yaw_rate = v.size() > 3 ? v[3] : 0.0;
  return s;
}

std::vector<SlipInterval> parseWheelSlips(const std::vector<std::string>& specs) {
  std::vector<SlipInterval> out;
  if (specs.size() == 1 && specs[0] == "none") return out;
  for (const auto& spec : specs) out.push_back(parseWheelSlip(spec));
  std::sort(out.begin(), out.end(),
            [](const SlipInterval& a, const SlipInterval& b) { return a.t0 < b.t0; });
  for (size_t i = 1; i < out.size(); ++i) {
    if (out[i].t0 < out[i - 1].t1) {
      throw std::invalid_argument("--wheel-slip: stretches overlap (one starts at " +
                                  std::to_string(out[i].t0) + " s, before the previous ends)");
    }
  }
  return out;
}

static void applyOptions(const SimulateOptions& o, Scenario& s, SimulationInfo& info) {
  info.scenario = s.name;
  info.motion = o.motion.empty() ? s.default_motion : o.motion;
  if (info.motion != "walk" && info.motion != "uav") {
    throw std::invalid_argument("unknown motion '" + o.motion + "' (valid: walk, uav)");
  }
  if (o.duration_s < 0.0 || !std::isfinite(o.duration_s)) {
    throw std::invalid_argument("duration must be >= 0 s (0 = scenario default)");
  }
  info.duration_s = o.duration_s > 0.0 ? o.duration_s : s.default_duration_s;
  if (info.duration_s > 3600.0) throw std::invalid_argument("duration must be <= 3600 s");
  info.seed = o.seed;
  SensorRig& rig = s.rig;
  if (!o.lidar_model.empty()) rig.lidar = lidarModel(o.lidar_model, rig.lidar);
  if (o.lidar_model == "mid360") {
    // The MID-360 carries its own IMU: B becomes that IMU, the LiDAR sits on it.
    rig.imu = mid360Imu(rig.imu.gravity);
    rig.lidar.T_B_L = mid360ImuToLidar();
  }
  CameraParams& cam = rig.camera;
  if (o.camera_model == "fisheye") {
    cam.model = CameraParams::Model::kFisheyeEquidistant;
    cam.fx = cam.fy = 260.0;
  } else if (!o.camera_model.empty() && o.camera_model != "pinhole") {
    throw std::invalid_argument("unknown camera model '" + o.camera_model +
                                "' (valid: pinhole, fisheye)");
  }
  if (o.camera_width < 0 || o.camera_height < 0 || o.camera_width > 4096 ||
      o.camera_height > 4096) {
    throw std::invalid_argument("camera size must be within 1..4096 px (0 = default)");
  }
  if (o.camera_width > 0 || o.camera_height > 0) {
    const int w = o.camera_width > 0 ? o.camera_width : cam.width;
    const int h = o.camera_height > 0 ? o.camera_height : cam.height;
    const double k = static_cast<double>(w) / cam.width;  // square pixels: scale by width
    cam.fx *= k;
    cam.fy *= k;
    cam.cx = 0.5 * w - 0.5;
    cam.cy = 0.5 * h - 0.5;
    cam.width = w;
    cam.height = h;
  }
  cam.render_threads = std::max(1, o.render_threads);
  if (o.wheel_slips) {
    for (const auto& sl : *o.wheel_slips) {
      if (!(sl.t0 >= 0.0 && sl.t1 > sl.t0 && sl.t1 <= info.duration_s && sl.gain > -1.0 &&
            std::isfinite(sl.gain) && std::isfinite(sl.yaw_rate))) {
        throw std::invalid_argument("wheel slip [" + std::to_string(sl.t0) + ", " +
                                    std::to_string(sl.t1) + ") s must lie within the run (0 .. " +
                                    std::to_string(info.duration_s) + " s) with a factor > 0");
      }
    }
  }
  rig.has_wheel = rig.has_wheel || info.motion == "walk";
  info.has_lidar = o.enable_lidar;
  info.has_camera = o.enable_camera;
  info.has_wheel = o.enable_wheel && rig.has_wheel;
  info.has_gnss = o.enable_gnss && rig.has_gnss;
  rig.has_wheel = info.has_wheel;
  rig.has_gnss = info.has_gnss;
  info.rig = rig;
  info.env = s.env;
}

SimulationInfo prepareSimulation(const SimulateOptions& o) {
  Scenario s = makeScenario(o.scenario);
  SimulationInfo info;
  applyOptions(o, s, info);
  info.trajectory =
      std::make_shared<Trajectory>(makeScenarioTrajectory(s, info.motion, info.duration_s));
  // Path length over the simulated interval only.
  double len = 0.0;
  Eigen::Vector3d prev = info.trajectory->evaluate(0.0).p_W;
  const int n = static_cast<int>(std::ceil(info.duration_s * 50.0));
  for (int k = 1; k <= n; ++k) {
    const Eigen::Vector3d p = info.trajectory->evaluate(info.duration_s * k / n).p_W;
    len += (p - prev).norm();
    prev = p;
  }
  info.path_length_m = len;
  return info;
}

SimulationInfo simulate(const SimulateOptions& o, SimSink& sink) {
  Scenario s = makeScenario(o.scenario);
  SimulationInfo info;
  applyOptions(o, s, info);
  const Trajectory traj = makeScenarioTrajectory(s, info.motion, info.duration_s);
  info.trajectory = std::make_shared<Trajectory>(traj);
  info.path_length_m = 0.0;
  const double D = info.duration_s;
  const SensorRig& rig = info.rig;

  ImuModel imu(rig.imu, o.seed);
  LidarModel lidar(rig.lidar, o.seed);
  CameraModel camera(rig.camera, o.seed);
  WheelModel wheel(rig.wheel, o.seed, D, o.wheel_slips ? &*o.wheel_slips : nullptr);
  GnssModel gnss(rig.gnss, o.seed, D);
  info.wheel_slips = info.has_wheel ? wheel.slips() : std::vector<SlipInterval>{};
  info.gnss_outages = info.has_gnss ? gnss.outages() : std::vector<SlipInterval>{};

  // Sample index of each stream and the true time of its next sample.
  int64_t idx[kNumStreams] = {0, 0, 0, 0, 0};
  auto trueTime = [&](int st, int64_t k) -> double {
    switch (st) {
      case kImu:
        return k / rig.imu.rate_hz;
      case kLidar:
        return k / rig.lidar.rate_hz;  // sweep start
      case kCamera:
        return kCameraPhase + k / rig.camera.rate_hz;
      case kWheel:
        return kWheelPhase + k / rig.wheel.rate_hz;
      default:
        return kGnssPhase + k / rig.gnss.rate_hz;
    }
  };
  // Completion time on the sensor clock: the sweep's end for the LiDAR, the stamp otherwise.
  auto arrivalTime = [&](int st, int64_t k) -> double {
    switch (st) {
      case kImu:
        return trueTime(st, k);
      case kLidar:
        return trueTime(st, k + 1) - rig.lidar.time_offset_s;
      case kCamera:
        return trueTime(st, k) - rig.camera.time_offset_s;
      case kWheel:
        return trueTime(st, k) - rig.wheel.time_offset_s;
      default:
        return trueTime(st, k) - rig.gnss.time_offset_s;
    }
  };
  auto lastTime = [&](int st, int64_t k) {  // the data's last true instant must be within D
    return st == kLidar ? trueTime(st, k + 1) : trueTime(st, k);
  };
  const bool enabled[kNumStreams] = {true, info.has_lidar, info.has_camera, info.has_wheel,
                                     info.has_gnss};
  Eigen::Vector3d prev_p = traj.evaluate(0.0).p_W;
  sink.onStart(info);
  while (true) {
    int best = -1;
    double best_t = std::numeric_limits<double>::infinity();
    for (int st = 0; st < kNumStreams; ++st) {
      if (!enabled[st] || lastTime(st, idx[st]) > D + 1e-9) continue;
      const double a = arrivalTime(st, idx[st]);
      if (a < best_t) {  // ties: lower stream index first (IMU before the others)
        best_t = a;
        best = st;
      }
    }
    if (best < 0) break;
    const int64_t k = idx[best]++;
    const double t = trueTime(best, k);
    Measurement m;
    switch (best) {
      case kImu: {
        ImuTruth truth;
        m = imu.sample(traj, k, &truth);
        const GroundTruthSample g = truthAt(traj, t, truth);
        info.path_length_m += (g.p_W - prev_p).norm();
        prev_p = g.p_W;
        sink.onGroundTruth(g);
        break;
      }
      case kLidar:
        m = lidar.sweep(traj, s.world, t);
        break;
      case kCamera:
        m = camera.frame(traj, s.world, s.env, t);
        break;
      case kWheel:
        m = wheel.sample(traj, t);
        break;
      default:
        m = gnss.sample(traj, t);
        break;
    }
    ++info.counts[best];
    sink.onMeasurement(m, toNs(best_t));
  }
  return info;
}

SimulatedRun simulateInMemory(const SimulateOptions& options) {
  SimulatedRun run;
  MemorySink sink(run);
  run.info = simulate(options, sink);
  return run;
}

int runSimulate(const SimulateOptions& o, std::ostream& log, std::ostream& err) {
  try {
    if (o.out_bag.empty()) throw std::invalid_argument("--out FILE.bag is required");
    const BagFormat format =
        resolveBagFormat(o.out_bag, o.format, o.compression, o.split_duration_s);
    prepareSimulation(o);  // validate everything before creating files
    BagSink bag(o.out_bag, format);
    TeeSink tee(bag, !o.gt_tum.empty());
    const SimulationInfo info = simulate(o, tee);
    bag.close();
    if (!o.gt_tum.empty()) writeTumTrajectory(o.gt_tum, tee.poses);
    log << "simulated '" << info.scenario << "' (" << info.motion << ", seed " << info.seed
        << "): " << info.duration_s << " s, path " << std::fixed << std::setprecision(1)
        << info.path_length_m << " m\n"
        << "  " << info.counts[kImu] << " imu, " << info.counts[kLidar] << " lidar, "
        << info.counts[kCamera] << " camera, " << info.counts[kWheel] << " wheel, "
        << info.counts[kGnss] << " gnss messages -> " << o.out_bag << "\n";
    if (!o.gt_tum.empty()) log << "  ground truth (TUM, IMU rate) -> " << o.gt_tum << "\n";
    if (o.wheel_slips && info.has_wheel) {
      log << "  wheel slip (given):";
      if (info.wheel_slips.empty()) log << " none";
      for (const auto& sl : info.wheel_slips) {
        log << " [" << std::setprecision(2) << sl.t0 << ", " << sl.t1 << ") s x" << 1.0 + sl.gain
            << " speed, " << std::showpos << sl.yaw_rate << std::noshowpos << " rad/s;";
      }
      log << "\n";
    }
    return 0;
  } catch (const std::exception& e) {
    err << "simulate: " << e.what() << "\n";
    return 2;
  }
}

std::string describeScenario(const std::string& name) {
  Scenario s = makeScenario(name);
  const SensorRig& r = s.rig;
  std::ostringstream o;
  o << s.name << ": " << s.description << "\n"
    << "  default motion " << s.default_motion << ", default duration " << s.default_duration_s
    << " s, walk " << s.walk_speed << " m/s, uav " << s.uav_speed << " m/s; world "
    << s.world.primitives().size() << " primitives\n"
    << "  frames: W world (z up, g = (0,0,-" << r.imu.gravity << ")), B = IMU; extrinsics T_B_S\n"
    << "  imu    " << topicFor("imu") << " " << r.imu.rate_hz << " Hz, gyro "
    << r.imu.gyro_noise_density << " rad/s/sqrt(Hz), acc " << r.imu.acc_noise_density
    << " m/s^2/sqrt(Hz), gyro rw " << r.imu.gyro_random_walk << ", acc rw " << r.imu.acc_random_walk
    << ", initial bias sigma " << r.imu.gyro_bias_sigma << " rad/s / " << r.imu.acc_bias_sigma
    << " m/s^2\n"
    << "  lidar  " << topicFor("lidar") << " (frame " << r.lidar.frame_id << ") VLP-16 "
    << r.lidar.rate_hz << " Hz, " << r.lidar.rings << " rings, " << r.lidar.columns
    << " columns, range sigma " << r.lidar.range_noise_sigma << " m, max " << r.lidar.max_range
    << " m, dust returns p=" << r.lidar.dust_return_probability << "; T_B_L "
    << fmtExtrinsic(r.lidar.T_B_L) << ", time offset " << r.lidar.time_offset_s << " s\n"
    << "  camera " << topicFor("camera") << " (frame " << r.camera.frame_id << ") "
    << r.camera.width << "x" << r.camera.height << " mono8 " << r.camera.rate_hz
    << " Hz, pinhole fx=fy=" << r.camera.fx << " (fisheye option f=260), gain "
    << r.camera.exposure_gain << "; T_B_C " << fmtExtrinsic(r.camera.T_B_C) << ", time offset "
    << r.camera.time_offset_s << " s\n"
    << "  wheel  " << topicFor("wheel") << " " << r.wheel.rate_hz
    << " Hz (walk motion only), speed sigma " << r.wheel.speed_noise_sigma << " m/s, yaw rate "
    << r.wheel.yaw_rate_noise_sigma << " rad/s, scale sigma " << r.wheel.scale_error_sigma
    << ", slips " << r.wheel.slip_events_per_minute << "/min; T_B_O " << fmtExtrinsic(r.wheel.T_B_O)
    << ", time offset " << r.wheel.time_offset_s << " s\n";
  if (r.has_gnss) {
    o << "  gnss   " << topicFor("gnss") << " " << r.gnss.rate_hz << " Hz, origin ("
      << std::setprecision(7) << r.gnss.latitude_deg << ", " << r.gnss.longitude_deg << ", "
      << r.gnss.altitude_m << "), ENU yaw of W " << r.gnss.enu_yaw_deg << " deg, sigma h/v "
      << r.gnss.horizontal_sigma << "/" << r.gnss.vertical_sigma << " m + bias "
      << r.gnss.bias_sigma << " m (tau " << r.gnss.bias_tau_s << " s), outages "
      << r.gnss.outages_per_minute << "/min; T_B_G " << fmtExtrinsic(r.gnss.T_B_G) << "\n";
  } else {
    o << "  gnss   none (indoors / underground)\n";
  }
  o << "  truth  " << topicFor("ground_truth") << " geometry_msgs/PoseStamped T_W_B at IMU rate\n";
  return o.str();
}

}  // namespace superodom::sim
