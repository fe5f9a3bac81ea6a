#include "core/config/deployment_io.h"

#include <nlohmann/json.hpp>

namespace superodom {

using nlohmann::json;

namespace {

// Inverse of the loader's substitution: "${" -> "$${", so the text re-reads as itself.
std::string escapeReferences(const std::string& s) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s.compare(i, 2, "${") == 0) out += '$';
    out += s[i];
  }
  return out;
}

void escapeAll(json& j) {
  if (j.is_string()) {
    j = escapeReferences(j.get<std::string>());
  } else if (j.is_object() || j.is_array()) {
    for (auto& v : j) escapeAll(v);
  }
}

json extrinsicToJson(const Extrinsic& e) {
  const Eigen::Quaterniond q = e.rotation.normalized();
  return json{{"translation", {e.translation.x(), e.translation.y(), e.translation.z()}},
              {"rotation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

}  // namespace

std::string deploymentToJson(const Deployment& d) {
  json j;
  j["name"] = d.name;
  j["description"] = d.description;

  json& src = j["source"];
  src["type"] = d.source.type;
  src["path"] = d.source.path;
  src["topics"] = d.source.topics;
  src["stereo_pairs"] = d.source.stereo_pairs;
  src["reorder_window_s"] = d.source.reorder_window_s;
  src["max_time_jump_s"] = d.source.max_time_jump_s;
  src["start_offset_s"] = d.source.start_offset_s;
  src["duration_s"] = d.source.duration_s;
  src["ground_truth_topic"] = d.source.ground_truth_topic;
  if (d.source.type == "ros" || d.source.type == "ros2") {
    // A live source has no recording keys; it re-reads as itself with its own.
    for (const char* k : {"path", "reorder_window_s", "start_offset_s", "duration_s",
                          "ground_truth_topic", "max_time_jump_s"})
      src.erase(k);
    const RosSourceConfig& r = d.source.ros;
    src["use_sim_time"] = r.use_sim_time;
    src["frames"] = {{"odom", r.odom_frame}, {"body", r.body_frame}, {"sensors", r.sensor_frames}};
    src["publish_tf"] = r.publish_tf;
    src["publish_static_tf"] = r.publish_static_tf;
    src["odometry_topic"] = r.odometry_topic;
    src["path_topic"] = r.path_topic;
    src["diagnostics_topic"] = r.diagnostics_topic;
    src["product_prefix"] = r.product_prefix;
    src["path_max_poses"] = r.path_max_poses;
    src["diagnostics_period_s"] = r.diagnostics_period_s;
    src["stale_timeout_s"] = r.stale_timeout_s;
    if (d.source.type == "ros") src["master_timeout_s"] = r.master_timeout_s;
    src["clock_jump_back_s"] = r.clock_jump_back_s;
    src["queue_size"] = r.queue_size;
    if (d.source.type == "ros2") {
      src["domain_id"] = r.domain_id;
      src["network_interface"] = r.network_interface;
      json qos = json::object();
      for (const auto& [topic, q] : r.qos) {
        json o = json::object();
        if (!q.reliability.empty()) o["reliability"] = q.reliability;
        if (!q.durability.empty()) o["durability"] = q.durability;
        if (q.depth > 0) o["depth"] = q.depth;
        qos[topic] = o;
      }
      src["qos"] = qos;
    }
  }

  json& imu = j["imu"];
  imu["sensor"] = d.imu.sensor;
  imu["noise"] = {{"gyro_noise_density", d.imu.noise.gyro_noise_density},
                  {"acc_noise_density", d.imu.noise.acc_noise_density},
                  {"gyro_random_walk", d.imu.noise.gyro_random_walk},
                  {"acc_random_walk", d.imu.noise.acc_random_walk}};
  imu["gravity"] = d.imu.gravity;
  imu["time_offset_s"] = d.imu.time_offset_s;

  j["sensors"] = json::object();
  for (const auto& [name, s] : d.sensors) {
    j["sensors"][name] = {{"T_B_S", extrinsicToJson(s.T_B_S)}, {"time_offset_s", s.time_offset_s}};
  }

  j["plugins"] = json::array();
  for (const PluginConfig& p : d.plugins) {
    const Weighting& w = p.weighting;
    json params = json::parse(p.params_json.empty() ? "{}" : p.params_json);
    j["plugins"].push_back({{"name", p.name},
                            {"library", p.library},
                            {"inputs", p.inputs},
                            {"enabled", p.enabled},
                            {"isolation", p.isolation},
                            {"restart", p.restart},
                            {"max_restarts", p.max_restarts},
                            {"call_timeout_s", p.call_timeout_s},
                            {"budget_ms", p.budget_ms},
                            {"params", params},
                            {"weighting",
                             {{"covariance_scale", w.covariance_scale},
                              {"robust_loss", robustLossName(w.robust_loss)},
                              {"robust_loss_param", w.robust_loss_param},
                              {"gate_sigmas", w.gate_sigmas},
                              {"covariance_floor",
                               {{"translation_m", w.covariance_floor_translation},
                                {"rotation_rad", w.covariance_floor_rotation}}},
                              {"shared_information",
                               {{"with", w.shared_information_with},
                                {"rule", w.shared_information_rule},
                                {"factors", w.shared_information_factors}}}}}});
  }
  j["plugin_paths"] = d.plugin_paths;

  const EstimatorConfig& e = d.estimator;
  j["estimator"] = {{"mode", e.mode},
                    {"window_size", e.window_size},
                    {"imu_only_warning_s", e.imu_only_warning_s},
                    {"static_init_duration_s", e.static_init_duration_s},
                    {"static_init_max_gyro", e.static_init_max_gyro},
                    {"static_init_max_acc_std", e.static_init_max_acc_std},
                    {"rebias_threshold_gyro", e.rebias_threshold_gyro},
                    {"rebias_threshold_acc", e.rebias_threshold_acc},
                    {"max_iterations", e.max_iterations},
                    {"max_solve_time_s", e.max_solve_time_s},
                    {"estimate_enu_alignment", e.estimate_enu_alignment},
                    {"enu_alignment_baseline_m", e.enu_alignment_baseline_m},
                    {"use_imu_for_bias_feedback", e.use_imu_for_bias_feedback},
                    {"factor_commit_lag_s", e.factor_commit_lag_s},
                    {"node_snap_s", e.node_snap_s},
                    {"gate_reset_after", e.gate_reset_after},
                    {"history_s", e.history_s},
                    {"max_prediction_ahead_s", e.max_prediction_ahead_s},
                    {"initial_acc_bias_sigma", e.initial_acc_bias_sigma},
                    {"moving_init_after_s", e.moving_init_after_s},
                    {"moving_init_velocity_sigma", e.moving_init_velocity_sigma},
                    {"imu_lookahead_s", e.imu_lookahead_s}};
  j["output"] = {{"directory", d.output.directory},
                 {"imu_rate_trajectory", d.output.imu_rate_trajectory},
                 {"write_map", d.output.write_map},
                 {"map_voxel_m", d.output.map_voxel_m}};
  escapeAll(j);
  return j.dump(2) + "\n";
}

}  // namespace superodom
