// The deployment file (JSON) as typed, validated C++ structs. See docs/deployment.md for the
// reference of every key. loadDeployment() validates before anything runs: every error names
// the JSON path of the offending field and what was expected, and unknown keys are errors.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom {

// Thrown for any invalid deployment; what() is one line: "<file>: <json path>: <problem>".
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A rigid transform T_A_B (maps B coordinates into A).
struct Extrinsic {
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();         // t_A_B [m]
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // q_A_B
};

// Continuous-time IMU noise (the Kalibr / EuRoC sensor.yaml convention).
struct ImuNoise {
  double gyro_noise_density = 1.7e-4;  // [rad/s/sqrt(Hz)]
  double acc_noise_density = 2.0e-3;   // [m/s^2/sqrt(Hz)]
  double gyro_random_walk = 1.9e-5;    // [rad/s^2/sqrt(Hz)]
  double acc_random_walk = 3.0e-3;     // [m/s^3/sqrt(Hz)]
};

struct ImuConfig {
  std::string sensor = "imu";  // the sensor name the source uses for the IMU stream
  ImuNoise noise;
  double gravity = 9.81;       // magnitude [m/s^2]; W has gravity (0, 0, -gravity)
  double time_offset_s = 0.0;  // added to the IMU's stamps
  // Optional: the IMU frame's rotation in B when the IMU is not the body frame origin is NOT
  // supported: B is the IMU frame by definition. Other sensors give T_B_S.
};

struct SensorConfig {
  std::string name;
  Extrinsic T_B_S;
  double time_offset_s = 0.0;  // added to this sensor's stamps: t_host = t_sensor + offset
};

enum class RobustLoss { kNone, kHuber, kCauchy };

// Host-side weighting of one plugin's factors (the plugin owns honest covariances; the
// deployment owns how much to trust them).
struct Weighting {
  double covariance_scale = 1.0;  // multiplies every submitted covariance
  RobustLoss robust_loss = RobustLoss::kNone;
  double robust_loss_param = 1.0;  // in whitened units (sigmas)
  double gate_sigmas = 0.0;        // Mahalanobis gate (sqrt of chi^2); <= 0 disables gating
  double covariance_floor_translation = 0.0;  // [m] minimum std dev per translation axis
  double covariance_floor_rotation = 0.0;     // [rad] minimum std dev per rotation axis
  // Cross-source discount (docs/deployment.md, weighting.shared_information): the instance name
  // of a plugin whose relative poses over the same interval this plugin's information partly
  // repeats; empty = off. Rule: "ellipsoidal_intersection" or "covariance_intersection".
  std::string shared_information_with;
  std::string shared_information_rule = "ellipsoidal_intersection";
  // "flagged": only factors the plugin marks SOD_FACTOR_FLAG_SHARED_INPUT; "all": every factor.
  std::string shared_information_factors = "flagged";
};

struct PluginConfig {
  std::string name;                 // instance name, unique in the deployment
  std::string library;              // plugin id / file name / path (host resolves it)
  std::vector<std::string> inputs;  // sensor names routed to this plugin
  std::string params_json = "{}";   // the "params" object serialised, opaque to the core
  Weighting weighting;
  bool enabled = true;
  // Containment (docs/deployment.md, plugins): "in_process" (default) or "process" (the
  // instance runs in a child process; a crash or hang there is a FAILED health event).
  std::string isolation = "in_process";
  bool restart = false;        // process: start a crashed instance again (with a back-off)
  int max_restarts = 3;        // process: restarts before the instance stays failed
  double call_timeout_s = 30;  // process: a call this long is a hang (the child is killed) [s]
  // Per-call time budget [ms]; 0: twice the input period of the call's sensor (measured from
  // its stamps). A plugin whose recent calls take longer is reported degraded.
  double budget_ms = 0;
};

// A ROS 2 subscription's QoS as the deployment overrides it (source.qos, type "ros2"): empty
// strings and depth 0 keep the default (ROS 2's sensor-data profile for inputs).
struct TopicQos {
  std::string reliability;  // "" | "best_effort" | "reliable"
  std::string durability;   // "" | "volatile" | "transient_local"
  int depth = 0;            // KEEP_LAST history depth; 0: the default
};

// source.type "ros" / "ros2": what `superodom ros` / `superodom ros2` subscribe to and publish
// (docs/deployment.md, "source type ros"; docs/ros2.md). Only read for those types; every key
// has a default.
struct RosSourceConfig {
  bool use_sim_time = false;             // follow /clock (rosbag play --clock); sets /use_sim_time
  std::string odom_frame = "odom";       // header.frame_id of the odometry and path: the world W
  std::string body_frame = "base_link";  // child_frame_id: the body B (= the IMU frame)
  std::map<std::string, std::string> sensor_frames;  // sensor name -> TF frame (default: name)
  bool publish_tf = true;                            // odom_frame -> body_frame at IMU rate
  bool publish_static_tf = true;  // body_frame -> every sensor frame (T_B_S), latched
  std::string odometry_topic = "/odometry";
  std::string path_topic = "/superodom/path";
  std::string diagnostics_topic = "/diagnostics";
  std::string product_prefix = "/superodom";  // products on <prefix>/<plugin>/<name>
  size_t path_max_poses = 10000;              // the path keeps the newest this many keyframes
  double diagnostics_period_s = 1.0;          // DiagnosticArray period (also on every event)
  // A sensor whose newest message is this much IMU time behind the IMU is reported stale (a
  // health event); the IMU itself when no IMU message arrived for this long (ROS time).
  double stale_timeout_s = 1.0;
  double master_timeout_s = 30.0;  // wait this long for the ROS master at start, then fail
  double clock_jump_back_s = 0.5;  // /clock or IMU stamps this far back: reset the pipeline
  size_t queue_size = 50;          // per sensor, between the subscriber and the pipeline
  // "ros2" only: the DDS domain (ROS_DOMAIN_ID; -1: the environment's ROS_DOMAIN_ID, else 0),
  // the one network interface DDS uses, and per-topic QoS overrides of the subscriptions.
  int domain_id = -1;
  std::string network_interface = "lo";
  std::map<std::string, TopicQos> qos;  // by topic (a key of topics, or "/clock")
};

struct SourceConfig {
  // "rosbag" (ROS 1) | "rosbag2" (ROS 2) | "euroc" | "ros" (live ROS 1) | "ros2" (live ROS 2)
  std::string type;
  // bag file (rosbag2: .mcap/.db3 file or bag directory) or EuRoC folder (mav0 or its parent);
  // empty for "ros" and "ros2"
  std::string path;
  // rosbag, rosbag2: topic -> sensor name. euroc: folder name (imu0, cam0, cam1) -> sensor name.
  std::map<std::string, std::string> topics;
  // Stereo grouping for euroc (and bags): sensor name of the right camera merged into the left.
  std::map<std::string, std::string> stereo_pairs;  // left sensor -> right sensor
  // Out-of-order messages within this window are reordered. LiDAR drivers publish a sweep at
  // its end but stamp it at its start, so the window must exceed one sweep (0.1 s at 10 Hz).
  double reorder_window_s = 0.2;
  // Time sanity: a stamp this far ahead of the input's clock, or behind its own stream, is held
  // back and dropped unless every stream jumps with it (a reset) [s]; 0 = no check.
  double max_time_jump_s = 10.0;
  double start_offset_s = 0.0;     // skip this much input time at the start
  double duration_s = 0.0;         // 0 = all
  std::string ground_truth_topic;  // optional (rosbag): geometry_msgs/PoseStamped topic
  RosSourceConfig ros;             // types "ros" and "ros2" only
};

struct EstimatorConfig {
  std::string mode = "replay";      // "replay" (deterministic, single thread) | "realtime"
  int window_size = 10;             // keyframes in the sliding window
  double imu_only_warning_s = 1.0;  // warn when no factor arrived for this long
  double static_init_duration_s = 1.0;
  double static_init_max_gyro = 0.05;    // [rad/s] std-dev threshold for a static start
  double static_init_max_acc_std = 0.2;  // [m/s^2]
  double rebias_threshold_gyro = 0.01;   // [rad/s] re-integrate beyond this bias change
  double rebias_threshold_acc = 0.1;     // [m/s^2]
  int max_iterations = 10;
  double max_solve_time_s = 0.05;
  bool estimate_enu_alignment = true;      // W-to-ENU yaw + translation when ENU factors arrive
  double enu_alignment_baseline_m = 30.0;  // then held once the fixes span this distance (0: never)
  bool use_imu_for_bias_feedback = true;   // false: IMU only seeds the plugins (LOAM-like)
  // Node commitment: factors wait this much IMU time so that every plugin's factors for a time
  // span are in before its nodes are created in time order [s].
  double factor_commit_lag_s = 0.3;
  double node_snap_s = 0.0005;          // timestamps this close share a node [s]
  double history_s = 3.0;               // IMU-odometry history kept for predictions [s]
  double max_prediction_ahead_s = 0.2;  // predict_state answers this far past the newest IMU [s]
  double initial_acc_bias_sigma = 0.1;  // prior std-dev of the accelerometer bias [m/s^2]
  double moving_init_after_s = 2.0;     // give up waiting for rest after this much IMU [s]
  double moving_init_velocity_sigma = 2.0;  // velocity prior std-dev for a moving start [m/s]
  // Measurements other than IMU are delivered to plugins once the IMU has reached their stamp
  // (plus a point cloud's sweep span) plus this margin, so predictions cover them [s].
  double imu_lookahead_s = 0.01;
  // After this many consecutive gate rejections of one plugin, its next factor is accepted
  // ungated (and logged): the IMU prediction, not the plugin, is then the likelier culprit, and
  // a gate that never reopens would leave the estimator on the IMU alone for good. 0 disables.
  int gate_reset_after = 5;
};

struct OutputConfig {
  std::string directory = "out";  // --out overrides
  bool imu_rate_trajectory = true;
  bool write_map = false;    // map.pcd from the plugins' registered scans (products)
  double map_voxel_m = 0.2;  // its voxel grid: one point (the centroid) per voxel [m]
};

struct Deployment {
  std::string file;  // where it was loaded from (for messages)
  std::string name;
  std::string description;
  SourceConfig source;
  ImuConfig imu;
  std::map<std::string, SensorConfig> sensors;  // by name; the IMU is implicit (identity)
  std::vector<PluginConfig> plugins;
  std::vector<std::string> plugin_paths;  // extra directories searched for plugin libraries
  EstimatorConfig estimator;
  OutputConfig output;
};

// Parses and validates a deployment file. `${VAR}` and `${VAR:-default}` in string values are
// substituted from the environment; relative paths in source.path and plugin_paths are
// resolved against the file's directory. Throws ConfigError.
Deployment loadDeployment(const std::string& path);
// Same, from JSON text; `origin` names it in messages and `base_dir` resolves relative paths.
Deployment parseDeployment(const std::string& json_text, const std::string& origin,
                           const std::string& base_dir);

// Checks that the input named by source.path exists and has the right kind (a file for
// "rosbag", a file or a directory with metadata.yaml for "rosbag2", a directory for "euroc";
// nothing for "ros", a live input). Separate from parsing so that a deployment can be validated
// on a machine without its data; the CLI calls it before opening the source. Throws ConfigError
// "<file>: /source/path: ...".
void checkSourceExists(const Deployment& deployment);

// "none" | "huber" | "cauchy", the spelling used in the deployment file.
const char* robustLossName(RobustLoss loss);

}  // namespace superodom
