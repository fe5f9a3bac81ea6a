// Deployment file -> Deployment. The schema is documented key by key in docs/deployment.md; the
// reading order below (imu, sensors, source, plugins, ...) is chosen so that every cross
// reference (a topic's sensor, a plugin's inputs) is checked where it is written, with its path.
#include "core/config/deployment.h"

#include "core/config/json_document.h"
#include "core/config/text_file.h"

#include <superodom/json_params.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

namespace superodom {

namespace fs = std::filesystem;
using json_params::ParamError;
using json_params::Range;
using json_params::Reader;
using nlohmann::json;

namespace {

// A unit quaternion given with fewer digits than a double holds is normalised; anything further
// from unit norm than this is a mistake (a swapped or missing component), not rounding.
constexpr double kUnitNormTolerance = 1e-3;
// Largest sensor lever arm |t_B_S| per axis [m] (a sensor on a 300 m ship is within it).
constexpr double kMaxLeverArm = 1000.0;
// Upper bound of every duration key that the core turns into integer nanoseconds [s]: a day,
// far beyond any meaningful window, lag or timeout, and far inside int64 nanoseconds.
constexpr double kMaxDurationKey = 86400.0;
// Upper bound of a crop (start offset, duration) [s]: a year of recording.
constexpr double kMaxCropSeconds = 365.0 * 86400.0;

std::string fmt(double v) { return json_params::detail::fmtNumber(v); }

// Sensor and plugin names end up in logs, file names and measurement routing: keep them simple.
void checkName(const std::string& name, const std::string& path, const char* what) {
  if (name.empty()) throw ParamError(path, std::string("expected a non-empty ") + what + " name");
  const bool ok = std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-' || c == '.';
  });
  if (!ok || name[0] == '.') {
    throw ParamError(path, std::string("invalid ") + what + " name " + json(name).dump() +
                               " (use letters, digits, '_', '-', '.'; not starting with '.')");
  }
}

std::string requireNonEmpty(Reader& r, const std::string& key) {
  std::string v = r.require<std::string>(key);
  if (v.empty()) throw ParamError(r.pathOf(key), "expected a non-empty string");
  return v;
}

// Relative paths are relative to the deployment file's directory, so a deployment can ship
// beside its data and be run from anywhere.
std::string resolvePath(const std::string& p, const std::string& base_dir) {
  fs::path path(p);
  if (path.is_absolute() || base_dir.empty()) return path.lexically_normal().string();
  return (fs::path(base_dir) / path).lexically_normal().string();
}

Eigen::Quaterniond quaternionFromXyzw(const std::array<double, 4>& q, const std::string& path) {
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (std::abs(norm - 1.0) > kUnitNormTolerance) {
    throw ParamError(path, "not a unit quaternion (norm " + fmt(norm) +
                               "; expected 1 within 1e-3; component order is x, y, z, w)");
  }
  return Eigen::Quaterniond(q[3] / norm, q[0] / norm, q[1] / norm, q[2] / norm);
}

// Fixed-axis roll (x), pitch (y), yaw (z): R = Rz(yaw) * Ry(pitch) * Rx(roll), the ROS/URDF
// convention.
Eigen::Quaterniond quaternionFromRpy(const std::array<double, 3>& rpy) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(rpy[2], Eigen::Vector3d::UnitZ()) *
                            Eigen::AngleAxisd(rpy[1], Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(rpy[0], Eigen::Vector3d::UnitX()));
}

// T_B_S in one of three forms (docs/deployment.md, "Extrinsics"):
//   {"translation": [x,y,z], "rotation_xyzw": [x,y,z,w]}
//   {"translation": [x,y,z], "rpy": [roll,pitch,yaw]}       radians
//   {"matrix": [[r,r,r,x],[r,r,r,y],[r,r,r,z],[0,0,0,1]]}    row-major homogeneous
Extrinsic readExtrinsic(Reader r) {
  Extrinsic e;
  const bool has_matrix = r.has("matrix");
  const bool has_q = r.has("rotation_xyzw");
  const bool has_rpy = r.has("rpy");
  const bool has_t = r.has("translation");
  if (has_matrix) {
    if (has_q || has_rpy || has_t) {
      throw ParamError(r.path(),
                       "give either \"matrix\" or \"translation\" with one of \"rotation_xyzw\" "
                       "and \"rpy\", not both");
    }
    const auto m = r.require<std::array<std::array<double, 4>, 4>>("matrix");
    const std::string mp = r.pathOf("matrix");
    Eigen::Matrix3d R;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R(i, j) = m[i][j];
      e.translation[i] = m[i][3];
    }
    if (std::abs(m[3][0]) > 1e-9 || std::abs(m[3][1]) > 1e-9 || std::abs(m[3][2]) > 1e-9 ||
        std::abs(m[3][3] - 1.0) > 1e-9) {
      throw ParamError(mp + "/3", "expected the homogeneous row [0, 0, 0, 1]");
    }
    const double orth_err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (orth_err > kUnitNormTolerance) {
      throw ParamError(mp, "rotation block is not orthonormal (max |R^T R - I| = " + fmt(orth_err) +
                               ", tolerance 1e-3)");
    }
    if (R.determinant() < 0) {
      throw ParamError(mp, "rotation block has determinant " + fmt(R.determinant()) +
                               " (a reflection, not a rotation)");
    }
    e.rotation = Eigen::Quaterniond(R).normalized();
  } else {
    if (!has_t) {
      throw ParamError(r.pathOf("translation"),
                       "required field is missing (or give the 4x4 \"matrix\" form)");
    }
    const auto t = r.require<std::array<double, 3>>("translation");
    e.translation = Eigen::Vector3d(t[0], t[1], t[2]);
    if (has_q == has_rpy) {
      throw ParamError(r.path(), has_q ? "give one of \"rotation_xyzw\" and \"rpy\", not both"
                                       : "missing the rotation: give \"rotation_xyzw\" "
                                         "[x, y, z, w] or \"rpy\" [roll, pitch, yaw] in radians");
    }
    if (has_q) {
      e.rotation = quaternionFromXyzw(r.require<std::array<double, 4>>("rotation_xyzw"),
                                      r.pathOf("rotation_xyzw"));
    } else {
      e.rotation = quaternionFromRpy(r.require<std::array<double, 3>>("rpy"));
    }
  }
  r.finish();
  return e;
}

ImuConfig readImu(Reader r) {
  ImuConfig imu;
  imu.sensor = r.get<std::string>("sensor", imu.sensor);
  checkName(imu.sensor, r.pathOf("sensor"), "sensor");
  // Noise is required: the IMU factor's information matrix comes from it, and a silently
  // defaulted IMU model is the most common cause of overconfident fusion.
  // The ranges span real IMUs, from navigation grade (gyro ~3e-7 rad/s/sqrt(Hz)) to the
  // cheapest MEMS (~1e-2), with margin on both sides. Outside them the IMU factor's information
  // is not an uncertainty but a typo (1e-300 made every IMU factor a hard constraint and the run
  // end kilometres off with exit 0; 1e3 made the IMU worthless).
  Reader n = r.requireObject("noise");
  imu.noise.gyro_noise_density = n.require<double>("gyro_noise_density", Range{1e-7, 1.0});
  imu.noise.acc_noise_density = n.require<double>("acc_noise_density", Range{1e-6, 10.0});
  imu.noise.gyro_random_walk = n.require<double>("gyro_random_walk", Range{1e-9, 1.0});
  imu.noise.acc_random_walk = n.require<double>("acc_random_walk", Range{1e-8, 10.0});
  n.finish();
  // From the Moon's 1.62 to Jupiter's 24.8 m/s^2: the static initialisation levels the body
  // against it, and a value far from the accelerometer's reading at rest is a unit error.
  imu.gravity = r.get<double>("gravity", imu.gravity, Range{1.0, 30.0});
  imu.time_offset_s = r.get<double>("time_offset_s", imu.time_offset_s, Range{-10.0, 10.0});
  r.finish();
  return imu;
}

// The set of sensor names a topic or plugin may refer to, with words for messages.
struct KnownSensors {
  std::string imu;
  std::set<std::string> names;  // including the IMU

  void check(const std::string& name, const std::string& path) const {
    if (names.count(name)) return;
    std::vector<std::string> all(names.begin(), names.end());
    std::string problem = "unknown sensor " + json(name).dump();
    const std::string near = json_params::detail::closest(name, all);
    if (!near.empty()) problem += " (did you mean '" + near + "'?)";
    problem += "; known sensors: '" + imu + "' (the IMU, /imu/sensor)";
    for (const auto& s : names) {
      if (s != imu) problem += ", '" + s + "'";
    }
    throw ParamError(path, problem);
  }
};

std::map<std::string, SensorConfig> readSensors(Reader r, const std::string& imu_name) {
  std::map<std::string, SensorConfig> sensors;
  for (const std::string& name : r.keys()) {
    const std::string path = r.pathOf(name);
    checkName(name, path, "sensor");
    if (name == imu_name) {
      throw ParamError(path, "'" + name +
                                 "' is the IMU (/imu/sensor); the IMU defines the body frame B "
                                 "and takes no extrinsic");
    }
    Reader s = r.requireObject(name);
    SensorConfig cfg;
    cfg.name = name;
    cfg.T_B_S = readExtrinsic(s.requireObject("T_B_S"));
    // Sensors sit on the body they measure: a lever arm of kilometres is a unit error.
    for (int k = 0; k < 3; ++k) {
      if (!(std::abs(cfg.T_B_S.translation[k]) <= kMaxLeverArm)) {
        throw ParamError(s.pathOf("T_B_S") + "/translation", "expected components within +-" +
                                                                 fmt(kMaxLeverArm) + " m, got " +
                                                                 fmt(cfg.T_B_S.translation[k]));
      }
    }
    cfg.time_offset_s = s.get<double>("time_offset_s", 0.0, Range{-10.0, 10.0});
    s.finish();
    sensors.emplace(name, cfg);
  }
  r.finish();
  return sensors;
}

// The keys of a live source (type "ros", "ros2") beside its topics and stereo pairs; a recording's
// keys (path, crop, reorder window, ground truth) do not apply to a live input.
void readRosSource(Reader& r, const KnownSensors& known, SourceConfig& src) {
  RosSourceConfig& ros = src.ros;
  const Range positive{0.0, kMaxDurationKey, true, false};
  ros.use_sim_time = r.get<bool>("use_sim_time", ros.use_sim_time);
  Reader frames = r.object("frames");
  for (auto [key, value] :
       {std::pair<const char*, std::string*>{"odom", &ros.odom_frame}, {"body", &ros.body_frame}}) {
    *value = frames.get<std::string>(key, *value);
    if (value->empty()) throw ParamError(frames.pathOf(key), "expected a non-empty frame id");
  }
  if (ros.odom_frame == ros.body_frame)
    throw ParamError(frames.pathOf("body"), "the body frame must differ from the odom frame");
  ros.sensor_frames = frames.get<std::map<std::string, std::string>>("sensors", {});
  for (const auto& [sensor, frame] : ros.sensor_frames) {
    const std::string p = json_params::detail::join(frames.pathOf("sensors"), sensor);
    known.check(sensor, p);
    if (sensor == known.imu) throw ParamError(p, "the IMU is the body frame (frames.body)");
    if (frame.empty()) throw ParamError(p, "expected a non-empty frame id");
  }
  frames.finish();
  ros.publish_tf = r.get<bool>("publish_tf", ros.publish_tf);
  ros.publish_static_tf = r.get<bool>("publish_static_tf", ros.publish_static_tf);
  for (auto [key, value] :
       {std::pair<const char*, std::string*>{"odometry_topic", &ros.odometry_topic},
        {"path_topic", &ros.path_topic},
        {"diagnostics_topic", &ros.diagnostics_topic},
        {"product_prefix", &ros.product_prefix}}) {
    *value = r.get<std::string>(key, *value);
    if (value->empty() || (*value)[0] != '/')
      throw ParamError(r.pathOf(key), "expected a global topic name starting with '/'");
  }
  ros.path_max_poses = static_cast<size_t>(
      r.get<int>("path_max_poses", static_cast<int>(ros.path_max_poses), Range{1, 10000000}));
  ros.diagnostics_period_s =
      r.get<double>("diagnostics_period_s", ros.diagnostics_period_s, positive);
  ros.stale_timeout_s = r.get<double>("stale_timeout_s", ros.stale_timeout_s, positive);
  if (src.type == "ros")
    ros.master_timeout_s = r.get<double>("master_timeout_s", ros.master_timeout_s, positive);
  ros.clock_jump_back_s = r.get<double>("clock_jump_back_s", ros.clock_jump_back_s, positive);
  ros.queue_size = static_cast<size_t>(
      r.get<int>("queue_size", static_cast<int>(ros.queue_size), Range{1, 100000}));
  if (src.type != "ros2") return;
  // DDS: a domain id maps to UDP ports 7400 + 250 * id ...; 232 is the highest that fits.
  ros.domain_id = r.get<int>("domain_id", ros.domain_id, Range{-1, 232});
  ros.network_interface = r.get<std::string>("network_interface", ros.network_interface);
  if (ros.network_interface.empty() ||
      !std::all_of(ros.network_interface.begin(), ros.network_interface.end(), [](char c) {
        return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
      }))
    throw ParamError(r.pathOf("network_interface"),
                     "expected an interface name such as \"lo\" or \"eth0\"");
  Reader qos = r.object("qos");
  for (const std::string& topic : qos.keys()) {
    Reader q = qos.requireObject(topic);
    if (!src.topics.count(topic) && topic != "/clock")
      throw ParamError(q.path(),
                       "topic " + json(topic).dump() + " is not in /source/topics (nor /clock)");
    TopicQos t;
    t.reliability = q.oneOf("reliability", {"best_effort", "reliable"}, "");
    t.durability = q.oneOf("durability", {"volatile", "transient_local"}, "");
    t.depth = q.get<int>("depth", 0, Range{1, 100000});
    q.finish();
    ros.qos[topic] = t;
  }
}

SourceConfig readSource(Reader r, const KnownSensors& known, const std::string& base_dir) {
  SourceConfig src;
  src.type = r.oneOf("type", {"rosbag", "rosbag2", "euroc", "ros", "ros2"});
  const bool live = src.type == "ros" || src.type == "ros2";
  if (!live) src.path = resolvePath(requireNonEmpty(r, "path"), base_dir);

  src.topics = r.require<std::map<std::string, std::string>>("topics");
  const std::string topics_path = r.pathOf("topics");
  if (src.topics.empty()) {
    throw ParamError(topics_path, "expected at least one entry (at least the IMU's)");
  }
  std::map<std::string, std::string> fed_by;  // sensor -> topic
  for (const auto& [topic, sensor] : src.topics) {
    const std::string p = json_params::detail::join(topics_path, topic);
    if (topic.empty()) throw ParamError(p, "empty topic name");
    known.check(sensor, p);
    const auto [it, inserted] = fed_by.emplace(sensor, topic);
    if (!inserted) {
      throw ParamError(p, "sensor '" + sensor + "' is already fed by topic " +
                              json(it->second).dump() + " (one topic per sensor)");
    }
  }
  if (!fed_by.count(known.imu)) {
    throw ParamError(topics_path, "no topic feeds the IMU sensor '" + known.imu +
                                      "' (the IMU is required; map its topic to \"" + known.imu +
                                      "\")");
  }

  src.stereo_pairs = r.get<std::map<std::string, std::string>>("stereo_pairs", {});
  std::set<std::string> paired;
  for (const auto& [left, right] : src.stereo_pairs) {
    const std::string p = json_params::detail::join(r.pathOf("stereo_pairs"), left);
    for (const std::string& cam : {left, right}) {
      known.check(cam, p);
      if (cam == known.imu) throw ParamError(p, "the IMU cannot be part of a stereo pair");
      if (!fed_by.count(cam)) {
        throw ParamError(p, "sensor '" + cam + "' is not fed by any topic in " + topics_path);
      }
      if (!paired.insert(cam).second) {
        throw ParamError(p, "sensor '" + cam +
                                "' appears in more than one stereo pair (or "
                                "pairs with itself)");
      }
    }
  }

  if (live) {
    readRosSource(r, known, src);
    r.finish();
    return src;
  }
  const Range duration{0.0, kMaxDurationKey};
  const Range crop{0.0, kMaxCropSeconds};
  src.reorder_window_s = r.get<double>("reorder_window_s", src.reorder_window_s, duration);
  src.max_time_jump_s = r.get<double>("max_time_jump_s", src.max_time_jump_s, duration);
  src.start_offset_s = r.get<double>("start_offset_s", src.start_offset_s, crop);
  src.duration_s = r.get<double>("duration_s", src.duration_s, crop);
  src.ground_truth_topic = r.get<std::string>("ground_truth_topic", "");
  r.finish();
  return src;
}

Weighting readWeighting(Reader r) {
  Weighting w;
  // Weighting tunes trust by orders of magnitude, not by hundreds of them: a scale of 1e-300
  // (or a floor of 1e300) turns the plugin's covariances into something no solve survives.
  w.covariance_scale = r.get<double>("covariance_scale", w.covariance_scale, Range{1e-6, 1e6});
  const std::string loss = r.oneOf("robust_loss", {"none", "huber", "cauchy"}, "none");
  w.robust_loss = loss == "huber"    ? RobustLoss::kHuber
                  : loss == "cauchy" ? RobustLoss::kCauchy
                                     : RobustLoss::kNone;
  w.robust_loss_param = r.get<double>("robust_loss_param", w.robust_loss_param, Range{1e-3, 1e3});
  w.gate_sigmas = r.get<double>("gate_sigmas", w.gate_sigmas, Range{0.0, 1e6});
  Reader floor = r.object("covariance_floor");
  w.covariance_floor_translation =
      floor.get<double>("translation_m", w.covariance_floor_translation, Range{0.0, 1e4});
  w.covariance_floor_rotation =
      floor.get<double>("rotation_rad", w.covariance_floor_rotation, Range{0.0, 10.0});
  floor.finish();
  Reader shared = r.object("shared_information");
  w.shared_information_with = shared.get<std::string>("with", "");
  w.shared_information_rule = shared.oneOf(
      "rule", {"ellipsoidal_intersection", "covariance_intersection"}, w.shared_information_rule);
  w.shared_information_factors =
      shared.oneOf("factors", {"flagged", "all"}, w.shared_information_factors);
  shared.finish();
  r.finish();
  return w;
}

std::vector<PluginConfig> readPlugins(Reader& root, const KnownSensors& known,
                                      const SourceConfig& source, const std::string& base_dir) {
  std::set<std::string> fed;
  for (const auto& [topic, sensor] : source.topics) fed.insert(sensor);

  std::vector<PluginConfig> plugins;
  std::map<std::string, std::string> name_paths;  // name -> path of its first use
  std::vector<std::string> shared_paths;          // per plugin: its shared_information/with
  for (Reader& r : root.objects("plugins")) {
    PluginConfig p;
    p.name = r.require<std::string>("name");
    const std::string name_path = r.pathOf("name");
    checkName(p.name, name_path, "plugin");
    const auto [it, inserted] = name_paths.emplace(p.name, name_path);
    if (!inserted) {
      throw ParamError(name_path, "duplicate plugin name '" + p.name + "' (also at " + it->second +
                                      "); instance names must be unique");
    }
    p.library = requireNonEmpty(r, "library");
    // A reference with a directory part is a path (resolved like every path in the file); a
    // bare id or file name is looked up in the plugin search path by the host.
    if (p.library.find('/') != std::string::npos) p.library = resolvePath(p.library, base_dir);

    p.inputs = r.require<std::vector<std::string>>("inputs");
    const std::string inputs_path = r.pathOf("inputs");
    if (p.inputs.empty()) throw ParamError(inputs_path, "expected at least one input sensor");
    std::set<std::string> seen;
    for (size_t k = 0; k < p.inputs.size(); ++k) {
      const std::string ip = json_params::detail::join(inputs_path, k);
      known.check(p.inputs[k], ip);
      if (!fed.count(p.inputs[k])) {
        throw ParamError(ip,
                         "sensor '" + p.inputs[k] + "' is not fed by any topic in /source/topics");
      }
      if (!seen.insert(p.inputs[k]).second) {
        throw ParamError(ip, "sensor '" + p.inputs[k] + "' is listed twice");
      }
    }
    p.enabled = r.get<bool>("enabled", true);
    if (const json* params = r.raw("params")) {
      if (!params->is_object()) {
        throw ParamError(r.pathOf("params"),
                         "expected an object, got " + json_params::detail::describeValue(*params));
      }
      p.params_json = params->dump();
    }
    p.weighting = readWeighting(r.object("weighting"));
    shared_paths.push_back(r.pathOf("weighting") + "/shared_information/with");
    p.isolation = r.oneOf("isolation", {"in_process", "process"}, p.isolation);
    p.restart = r.get<bool>("restart", p.restart);
    if (p.restart && p.isolation != "process")
      throw ParamError(r.pathOf("restart"),
                       "restart needs \"isolation\": \"process\" (an in-process plugin that "
                       "crashes takes the host with it)");
    p.max_restarts = r.get<int>("max_restarts", p.max_restarts, Range{0, 100});
    p.call_timeout_s = r.get<double>("call_timeout_s", p.call_timeout_s, Range::greaterThan(0.0));
    p.budget_ms = r.get<double>("budget_ms", p.budget_ms, Range::atLeast(0.0));
    r.finish();
    plugins.push_back(std::move(p));
  }
  // weighting.shared_information.with names another instance of this deployment.
  for (size_t i = 0; i < plugins.size(); ++i) {
    const std::string& with = plugins[i].weighting.shared_information_with;
    if (with.empty()) continue;
    if (with == plugins[i].name)
      throw ParamError(shared_paths[i], "a plugin cannot share information with itself");
    if (!name_paths.count(with))
      throw ParamError(shared_paths[i], "no plugin instance named '" + with + "'");
  }
  return plugins;
}

EstimatorConfig readEstimator(Reader r) {
  EstimatorConfig e;
  // Durations: (0 or) a day at most, see kMaxDurationKey. Standard deviations and thresholds:
  // physical bounds with margin; 1e-300 or 1e300 broke the solve (information 1e600 = inf).
  const Range positive{0.0, kMaxDurationKey, true, false};
  const Range non_negative{0.0, kMaxDurationKey};
  e.mode = r.oneOf("mode", {"replay", "realtime"}, e.mode);
  e.window_size = r.get<int>("window_size", e.window_size, Range{2, 1000});
  e.imu_only_warning_s = r.get<double>("imu_only_warning_s", e.imu_only_warning_s, positive);
  e.static_init_duration_s =
      r.get<double>("static_init_duration_s", e.static_init_duration_s, non_negative);
  e.static_init_max_gyro =
      r.get<double>("static_init_max_gyro", e.static_init_max_gyro, Range{1e-6, 10.0});
  e.static_init_max_acc_std =
      r.get<double>("static_init_max_acc_std", e.static_init_max_acc_std, Range{1e-6, 100.0});
  e.rebias_threshold_gyro =
      r.get<double>("rebias_threshold_gyro", e.rebias_threshold_gyro, Range{0.0, 10.0});
  e.rebias_threshold_acc =
      r.get<double>("rebias_threshold_acc", e.rebias_threshold_acc, Range{0.0, 100.0});
  e.max_iterations = r.get<int>("max_iterations", e.max_iterations, Range{1, 1000});
  e.max_solve_time_s = r.get<double>("max_solve_time_s", e.max_solve_time_s, positive);
  e.estimate_enu_alignment = r.get<bool>("estimate_enu_alignment", e.estimate_enu_alignment);
  e.enu_alignment_baseline_m =
      r.get<double>("enu_alignment_baseline_m", e.enu_alignment_baseline_m, Range{0.0, 1e6});
  e.use_imu_for_bias_feedback =
      r.get<bool>("use_imu_for_bias_feedback", e.use_imu_for_bias_feedback);
  e.factor_commit_lag_s = r.get<double>("factor_commit_lag_s", e.factor_commit_lag_s, non_negative);
  e.node_snap_s = r.get<double>("node_snap_s", e.node_snap_s, Range{0.0, 1.0});
  e.gate_reset_after = r.get<int>("gate_reset_after", e.gate_reset_after, Range{0, 1000000});
  e.history_s = r.get<double>("history_s", e.history_s, positive);
  e.max_prediction_ahead_s =
      r.get<double>("max_prediction_ahead_s", e.max_prediction_ahead_s, non_negative);
  e.initial_acc_bias_sigma =
      r.get<double>("initial_acc_bias_sigma", e.initial_acc_bias_sigma, Range{1e-6, 100.0});
  e.moving_init_after_s = r.get<double>("moving_init_after_s", e.moving_init_after_s, non_negative);
  e.moving_init_velocity_sigma =
      r.get<double>("moving_init_velocity_sigma", e.moving_init_velocity_sigma, Range{1e-3, 1e3});
  e.imu_lookahead_s = r.get<double>("imu_lookahead_s", e.imu_lookahead_s, non_negative);
  r.finish();
  return e;
}

OutputConfig readOutput(Reader r) {
  OutputConfig o;
  o.directory = r.get<std::string>("directory", o.directory);
  if (o.directory.empty()) throw ParamError(r.pathOf("directory"), "expected a non-empty string");
  o.imu_rate_trajectory = r.get<bool>("imu_rate_trajectory", o.imu_rate_trajectory);
  o.write_map = r.get<bool>("write_map", o.write_map);
  o.map_voxel_m = r.get<double>("map_voxel_m", o.map_voxel_m);
  if (!(o.map_voxel_m >= 0.01 && o.map_voxel_m <= 100.0))
    throw ParamError(r.pathOf("map_voxel_m"), "expected a voxel size in [0.01, 100] m");
  r.finish();
  return o;
}

Deployment readDeployment(Reader root, const std::string& origin, const std::string& base_dir) {
  Deployment d;
  d.file = origin;
  d.name = requireNonEmpty(root, "name");
  d.description = root.get<std::string>("description", "");
  d.imu = readImu(root.requireObject("imu"));
  d.sensors = readSensors(root.object("sensors"), d.imu.sensor);

  KnownSensors known;
  known.imu = d.imu.sensor;
  known.names.insert(d.imu.sensor);
  for (const auto& [name, s] : d.sensors) known.names.insert(name);

  d.source = readSource(root.requireObject("source"), known, base_dir);
  d.plugins = readPlugins(root, known, d.source, base_dir);
  const auto dirs = root.get<std::vector<std::string>>("plugin_paths", {});
  for (size_t k = 0; k < dirs.size(); ++k) {
    if (dirs[k].empty()) {
      throw ParamError(json_params::detail::join(root.pathOf("plugin_paths"), k),
                       "expected a non-empty path");
    }
    d.plugin_paths.push_back(resolvePath(dirs[k], base_dir));
  }
  d.estimator = readEstimator(root.object("estimator"));
  d.output = readOutput(root.object("output"));
  root.finish();
  return d;
}

}  // namespace

namespace {

// ConfigError::what() is one line: control characters (from a key or value quoted in a message,
// or from the file name) are written as escapes.
std::string oneLine(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    if (static_cast<unsigned char>(c) < 0x20) {
      static const char* hex = "0123456789abcdef";
      out += "\\u00";
      out += hex[(c >> 4) & 0xF];
      out += hex[c & 0xF];
    } else {
      out += c;
    }
  }
  return out;
}

}  // namespace

Deployment parseDeployment(const std::string& json_text, const std::string& origin,
                           const std::string& base_dir) {
  try {
    json doc = parseJsonDocument(json_text);
    substituteVariables(doc);
    return readDeployment(Reader(doc, ""), origin, base_dir);
  } catch (const JsonSyntaxError& e) {
    throw ConfigError(oneLine(origin + ":" + std::to_string(e.line()) + ":" +
                              std::to_string(e.column()) + ": malformed JSON: " + e.detail()));
  } catch (const ParamError& e) {
    throw ConfigError(oneLine(origin + ": " + e.what()));
  }
}

Deployment loadDeployment(const std::string& path) {
  std::string text;
  try {
    text = readConfigFile(path, "deployment file");
  } catch (const TextFileError& e) {
    throw ConfigError(oneLine(e.what()));
  }
  std::error_code ec;
  const fs::path abs = fs::absolute(path, ec);
  const std::string base_dir =
      ec ? fs::path(path).parent_path().string() : abs.parent_path().lexically_normal().string();
  return parseDeployment(text, path, base_dir);
}

void checkSourceExists(const Deployment& d) {
  if (d.source.type == "ros" || d.source.type == "ros2")
    return;  // live: the topics appear when the robot runs
  std::error_code ec;
  const fs::file_status st = fs::status(d.source.path, ec);
  const std::string where = d.file + ": /source/path: ";
  if (!fs::exists(st)) throw ConfigError(where + "no such file or directory: " + d.source.path);
  if (d.source.type == "rosbag" && !fs::is_regular_file(st)) {
    throw ConfigError(where + "expected a bag file, found a directory: " + d.source.path);
  }
  if (d.source.type == "rosbag2" && !fs::is_regular_file(st) &&
      !fs::is_regular_file(fs::path(d.source.path) / "metadata.yaml", ec)) {
    throw ConfigError(where +
                      "expected a ROS 2 bag (.mcap or .db3 file, or a directory with "
                      "metadata.yaml), found a directory without metadata.yaml: " +
                      d.source.path);
  }
  if (d.source.type == "euroc" && !fs::is_directory(st)) {
    throw ConfigError(
        where + "expected a EuRoC folder (mav0 or its parent), found a file: " + d.source.path);
  }
}

const char* robustLossName(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kHuber:
      return "huber";
    case RobustLoss::kCauchy:
      return "cauchy";
    case RobustLoss::kNone:
    default:
      return "none";
  }
}

}  // namespace superodom
