// deploymentToJson: the resolved deployment re-reads as the same deployment.
#include "core/config/deployment_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdlib>

using nlohmann::json;
using superodom::Deployment;

namespace {

void expectSame(const Deployment& a, const Deployment& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.description, b.description);
  EXPECT_EQ(a.source.type, b.source.type);
  EXPECT_EQ(a.source.path, b.source.path);
  EXPECT_EQ(a.source.topics, b.source.topics);
  EXPECT_EQ(a.source.stereo_pairs, b.source.stereo_pairs);
  EXPECT_EQ(a.source.reorder_window_s, b.source.reorder_window_s);
  EXPECT_EQ(a.source.start_offset_s, b.source.start_offset_s);
  EXPECT_EQ(a.source.duration_s, b.source.duration_s);
  EXPECT_EQ(a.source.ground_truth_topic, b.source.ground_truth_topic);
  EXPECT_EQ(a.imu.sensor, b.imu.sensor);
  EXPECT_EQ(a.imu.noise.gyro_noise_density, b.imu.noise.gyro_noise_density);
  EXPECT_EQ(a.imu.noise.acc_noise_density, b.imu.noise.acc_noise_density);
  EXPECT_EQ(a.imu.noise.gyro_random_walk, b.imu.noise.gyro_random_walk);
  EXPECT_EQ(a.imu.noise.acc_random_walk, b.imu.noise.acc_random_walk);
  EXPECT_EQ(a.imu.gravity, b.imu.gravity);
  EXPECT_EQ(a.imu.time_offset_s, b.imu.time_offset_s);
  ASSERT_EQ(a.sensors.size(), b.sensors.size());
  for (const auto& [name, s] : a.sensors) {
    const auto& t = b.sensors.at(name);
    EXPECT_EQ(s.name, t.name);
    EXPECT_EQ(s.time_offset_s, t.time_offset_s);
    EXPECT_EQ(s.T_B_S.translation, t.T_B_S.translation);
    EXPECT_LT(s.T_B_S.rotation.angularDistance(t.T_B_S.rotation), 1e-15);
  }
  ASSERT_EQ(a.plugins.size(), b.plugins.size());
  for (size_t i = 0; i < a.plugins.size(); ++i) {
    const auto& p = a.plugins[i];
    const auto& q = b.plugins[i];
    EXPECT_EQ(p.name, q.name);
    EXPECT_EQ(p.library, q.library);
    EXPECT_EQ(p.inputs, q.inputs);
    EXPECT_EQ(json::parse(p.params_json), json::parse(q.params_json));
    EXPECT_EQ(p.enabled, q.enabled);
    EXPECT_EQ(p.weighting.covariance_scale, q.weighting.covariance_scale);
    EXPECT_EQ(p.weighting.robust_loss, q.weighting.robust_loss);
    EXPECT_EQ(p.weighting.robust_loss_param, q.weighting.robust_loss_param);
    EXPECT_EQ(p.weighting.gate_sigmas, q.weighting.gate_sigmas);
    EXPECT_EQ(p.weighting.covariance_floor_translation, q.weighting.covariance_floor_translation);
    EXPECT_EQ(p.weighting.covariance_floor_rotation, q.weighting.covariance_floor_rotation);
    EXPECT_EQ(p.weighting.shared_information_with, q.weighting.shared_information_with);
    EXPECT_EQ(p.weighting.shared_information_rule, q.weighting.shared_information_rule);
    EXPECT_EQ(p.weighting.shared_information_factors, q.weighting.shared_information_factors);
  }
  EXPECT_EQ(a.plugin_paths, b.plugin_paths);
  EXPECT_EQ(a.estimator.mode, b.estimator.mode);
  EXPECT_EQ(a.estimator.window_size, b.estimator.window_size);
  EXPECT_EQ(a.estimator.imu_only_warning_s, b.estimator.imu_only_warning_s);
  EXPECT_EQ(a.estimator.static_init_duration_s, b.estimator.static_init_duration_s);
  EXPECT_EQ(a.estimator.static_init_max_gyro, b.estimator.static_init_max_gyro);
  EXPECT_EQ(a.estimator.static_init_max_acc_std, b.estimator.static_init_max_acc_std);
  EXPECT_EQ(a.estimator.rebias_threshold_gyro, b.estimator.rebias_threshold_gyro);
  EXPECT_EQ(a.estimator.rebias_threshold_acc, b.estimator.rebias_threshold_acc);
  EXPECT_EQ(a.estimator.max_iterations, b.estimator.max_iterations);
  EXPECT_EQ(a.estimator.max_solve_time_s, b.estimator.max_solve_time_s);
  EXPECT_EQ(a.estimator.estimate_enu_alignment, b.estimator.estimate_enu_alignment);
  EXPECT_EQ(a.estimator.enu_alignment_baseline_m, b.estimator.enu_alignment_baseline_m);
  EXPECT_EQ(a.estimator.use_imu_for_bias_feedback, b.estimator.use_imu_for_bias_feedback);
  EXPECT_EQ(a.estimator.factor_commit_lag_s, b.estimator.factor_commit_lag_s);
  EXPECT_EQ(a.estimator.node_snap_s, b.estimator.node_snap_s);
  EXPECT_EQ(a.estimator.history_s, b.estimator.history_s);
  EXPECT_EQ(a.estimator.max_prediction_ahead_s, b.estimator.max_prediction_ahead_s);
  EXPECT_EQ(a.estimator.initial_acc_bias_sigma, b.estimator.initial_acc_bias_sigma);
  EXPECT_EQ(a.estimator.moving_init_after_s, b.estimator.moving_init_after_s);
  EXPECT_EQ(a.estimator.moving_init_velocity_sigma, b.estimator.moving_init_velocity_sigma);
  EXPECT_EQ(a.estimator.imu_lookahead_s, b.estimator.imu_lookahead_s);
  EXPECT_EQ(a.output.directory, b.output.directory);
  EXPECT_EQ(a.output.imu_rate_trajectory, b.output.imu_rate_trajectory);
  EXPECT_EQ(a.output.write_map, b.output.write_map);
}

}  // namespace

TEST(DeploymentIo, RoundTripsThroughJson) {
  ::setenv("SUPERODOM_IO_TEST", "/mnt/data", 1);
  const std::string text = R"({
    "name": "roundtrip", "description": "costs $${5} and ${SUPERODOM_IO_TEST}",
    "source": {"type": "euroc", "path": "${SUPERODOM_IO_TEST}/V1_01/mav0",
               "topics": {"imu0": "imu", "cam0": "cam0", "cam1": "cam1"},
               "stereo_pairs": {"cam0": "cam1"}, "start_offset_s": 1.5},
    "imu": {"sensor": "imu", "noise": {"gyro_noise_density": 1.6968e-4,
            "acc_noise_density": 2.0e-3, "gyro_random_walk": 1.9393e-5,
            "acc_random_walk": 3.0e-3}, "gravity": 9.80766, "time_offset_s": 0.001},
    "sensors": {
      "cam0": {"T_B_S": {"matrix": [[0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
                                    [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
                                    [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949],
                                    [0.0, 0.0, 0.0, 1.0]]}, "time_offset_s": 0.002},
      "cam1": {"T_B_S": {"translation": [-0.0198, 0.0453, 0.0079], "rpy": [0.01, -0.02, 1.57]}}
    },
    "plugins": [{"name": "vio", "library": "plugins/libsuperodom_visual.so",
                 "inputs": ["cam0", "cam1"], "enabled": false,
                 "params": {"features": 150, "pattern": "a$${b}", "nested": {"x": [1, 2.5]}},
                 "weighting": {"covariance_scale": 3, "robust_loss": "huber",
                               "robust_loss_param": 1.345, "gate_sigmas": 4,
                               "covariance_floor": {"translation_m": 0.02, "rotation_rad": 0.001}}}],
    "plugin_paths": ["lib"],
    "estimator": {"mode": "realtime", "window_size": 15, "max_solve_time_s": 0.03,
                  "history_s": 5.5},
    "output": {"directory": "results/run1", "write_map": true}
  })";
  const Deployment a = superodom::parseDeployment(text, "a.json", "/etc/superodom");
  EXPECT_EQ(a.description, "costs ${5} and /mnt/data");
  EXPECT_EQ(a.plugins[0].library, "/etc/superodom/plugins/libsuperodom_visual.so");
  const std::string printed = superodom::deploymentToJson(a);
  // Re-reading from anywhere gives the same deployment: all paths are already absolute, and the
  // literal "${5}" was escaped so it is not substituted a second time.
  ::unsetenv("SUPERODOM_IO_TEST");
  const Deployment b = superodom::parseDeployment(printed, "b.json", "/somewhere/else");
  expectSame(a, b);
  EXPECT_EQ(b.description, "costs ${5} and /mnt/data");
  EXPECT_EQ(json::parse(b.plugins[0].params_json)["pattern"], "a${b}");
  // The printed form is a fixed point.
  EXPECT_EQ(superodom::deploymentToJson(b), printed);
  // Every default is spelled out.
  const json j = json::parse(printed);
  EXPECT_EQ(j["estimator"]["factor_commit_lag_s"], 0.3);
  EXPECT_EQ(j["output"]["imu_rate_trajectory"], true);
  EXPECT_EQ(j["plugins"][0]["weighting"]["robust_loss"], "huber");
  EXPECT_EQ(j["sensors"]["cam1"]["T_B_S"].count("rotation_xyzw"), 1u);
}
