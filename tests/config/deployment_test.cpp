// Deployment loader/validator: one test per rule of docs/deployment.md, with the exact message
// the user sees, plus every configs/*.json of the repository validating.
#include "core/config/deployment.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <sys/stat.h>

namespace fs = std::filesystem;
using nlohmann::json;
using superodom::ConfigError;
using superodom::Deployment;
using superodom::parseDeployment;

namespace {

// A small valid deployment; tests mutate one thing and check the one message it causes.
json validDeployment() {
  return json::parse(R"({
    "name": "test",
    "source": {"type": "rosbag", "path": "data/run.bag",
               "topics": {"/imu/data": "imu", "/points": "lidar", "/cam0/image": "cam0",
                          "/cam1/image": "cam1"}},
    "imu": {"noise": {"gyro_noise_density": 1.7e-4, "acc_noise_density": 2.0e-3,
                      "gyro_random_walk": 1.9e-5, "acc_random_walk": 3.0e-3}},
    "sensors": {
      "lidar": {"T_B_S": {"translation": [0.1, 0.0, 0.2], "rotation_xyzw": [0, 0, 0, 1]}},
      "cam0": {"T_B_S": {"translation": [0, 0, 0], "rpy": [0, 0, 0]}, "time_offset_s": 0.01},
      "cam1": {"T_B_S": {"translation": [0.11, 0, 0], "rpy": [0, 0, 0]}}
    },
    "plugins": [
      {"name": "lio", "library": "lidar", "inputs": ["lidar"], "params": {"voxel_size": 0.2}},
      {"name": "vio", "library": "visual", "inputs": ["cam0", "cam1", "imu"]}
    ]
  })");
}

Deployment parse(const json& j, const std::string& base = "/base") {
  return parseDeployment(j.dump(2), "test.json", base);
}

// The one-line message parseDeployment throws for `j`; fails the test if it does not throw.
std::string errorOf(const json& j) {
  try {
    parse(j);
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a ConfigError for " << j.dump();
  return "";
}

std::string errorOfText(const std::string& text) {
  try {
    parseDeployment(text, "test.json", "/base");
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a ConfigError";
  return "";
}

// A fresh temporary directory removed at the end of the test.
struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() /
           ("superodom_config_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
  fs::path write(const std::string& name, const std::string& text) const {
    const fs::path p = path / name;
    fs::create_directories(p.parent_path());
    std::ofstream(p) << text;
    return p;
  }
};

double angleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b);
}

}  // namespace

TEST(Deployment, ValidFileFillsStructsAndDefaults) {
  const Deployment d = parse(validDeployment());
  EXPECT_EQ(d.file, "test.json");
  EXPECT_EQ(d.name, "test");
  EXPECT_EQ(d.source.type, "rosbag");
  EXPECT_EQ(d.source.path, "/base/data/run.bag");
  EXPECT_EQ(d.source.topics.at("/imu/data"), "imu");
  EXPECT_DOUBLE_EQ(d.source.reorder_window_s, 0.2);
  EXPECT_EQ(d.imu.sensor, "imu");
  EXPECT_DOUBLE_EQ(d.imu.noise.acc_random_walk, 3.0e-3);
  EXPECT_DOUBLE_EQ(d.imu.gravity, 9.81);
  ASSERT_EQ(d.sensors.size(), 3u);
  EXPECT_EQ(d.sensors.at("lidar").name, "lidar");
  EXPECT_TRUE(d.sensors.at("lidar").T_B_S.translation.isApprox(Eigen::Vector3d(0.1, 0, 0.2)));
  EXPECT_DOUBLE_EQ(d.sensors.at("cam0").time_offset_s, 0.01);
  ASSERT_EQ(d.plugins.size(), 2u);
  EXPECT_EQ(d.plugins[0].name, "lio");
  EXPECT_EQ(d.plugins[0].params_json, R"({"voxel_size":0.2})");
  EXPECT_EQ(d.plugins[1].params_json, "{}");
  EXPECT_TRUE(d.plugins[1].enabled);
  EXPECT_EQ(d.plugins[1].inputs, (std::vector<std::string>{"cam0", "cam1", "imu"}));
  EXPECT_EQ(d.plugins[0].weighting.robust_loss, superodom::RobustLoss::kNone);
  EXPECT_EQ(d.estimator.mode, "replay");
  EXPECT_EQ(d.estimator.window_size, 10);
  EXPECT_EQ(d.output.directory, "out");
}

TEST(Deployment, EveryFieldIsRead) {
  json j = validDeployment();
  j["description"] = "all keys";
  j["source"]["stereo_pairs"] = {{"cam0", "cam1"}};
  j["source"]["reorder_window_s"] = 0.1;
  j["source"]["start_offset_s"] = 2.0;
  j["source"]["duration_s"] = 30.0;
  j["source"]["ground_truth_topic"] = "/gt";
  j["imu"]["gravity"] = 9.80665;
  j["imu"]["time_offset_s"] = -0.002;
  j["plugins"][0]["enabled"] = false;
  j["plugins"][0]["weighting"] = json::parse(R"({"covariance_scale": 2.5, "robust_loss": "cauchy",
      "robust_loss_param": 1.5, "gate_sigmas": 5,
      "covariance_floor": {"translation_m": 0.01, "rotation_rad": 0.002}})");
  j["estimator"] = json::parse(R"({"mode": "realtime", "window_size": 20,
      "imu_only_warning_s": 2, "static_init_duration_s": 0.5,
      "static_init_max_gyro": 0.03, "static_init_max_acc_std": 0.1,
      "rebias_threshold_gyro": 0.02, "rebias_threshold_acc": 0.2, "max_iterations": 4,
      "max_solve_time_s": 0.02, "estimate_enu_alignment": false,
      "use_imu_for_bias_feedback": false, "factor_commit_lag_s": 0.5, "node_snap_s": 0.001,
      "history_s": 4, "max_prediction_ahead_s": 0.3, "initial_acc_bias_sigma": 0.05,
      "moving_init_after_s": 3, "moving_init_velocity_sigma": 1.5, "imu_lookahead_s": 0.02})");
  j["output"] = {{"directory", "results"}, {"imu_rate_trajectory", false}, {"write_map", true}};
  const Deployment d = parse(j);
  EXPECT_EQ(d.description, "all keys");
  EXPECT_EQ(d.source.stereo_pairs.at("cam0"), "cam1");
  EXPECT_DOUBLE_EQ(d.source.reorder_window_s, 0.1);
  EXPECT_DOUBLE_EQ(d.source.start_offset_s, 2.0);
  EXPECT_DOUBLE_EQ(d.source.duration_s, 30.0);
  EXPECT_EQ(d.source.ground_truth_topic, "/gt");
  EXPECT_DOUBLE_EQ(d.imu.gravity, 9.80665);
  EXPECT_DOUBLE_EQ(d.imu.time_offset_s, -0.002);
  EXPECT_FALSE(d.plugins[0].enabled);
  const auto& w = d.plugins[0].weighting;
  EXPECT_DOUBLE_EQ(w.covariance_scale, 2.5);
  EXPECT_EQ(w.robust_loss, superodom::RobustLoss::kCauchy);
  EXPECT_DOUBLE_EQ(w.robust_loss_param, 1.5);
  EXPECT_DOUBLE_EQ(w.gate_sigmas, 5.0);
  EXPECT_DOUBLE_EQ(w.covariance_floor_translation, 0.01);
  EXPECT_DOUBLE_EQ(w.covariance_floor_rotation, 0.002);
  const auto& e = d.estimator;
  EXPECT_EQ(e.mode, "realtime");
  EXPECT_EQ(e.window_size, 20);
  EXPECT_DOUBLE_EQ(e.imu_only_warning_s, 2.0);
  EXPECT_DOUBLE_EQ(e.static_init_duration_s, 0.5);
  EXPECT_DOUBLE_EQ(e.static_init_max_gyro, 0.03);
  EXPECT_DOUBLE_EQ(e.static_init_max_acc_std, 0.1);
  EXPECT_DOUBLE_EQ(e.rebias_threshold_gyro, 0.02);
  EXPECT_DOUBLE_EQ(e.rebias_threshold_acc, 0.2);
  EXPECT_EQ(e.max_iterations, 4);
  EXPECT_DOUBLE_EQ(e.max_solve_time_s, 0.02);
  EXPECT_FALSE(e.estimate_enu_alignment);
  EXPECT_FALSE(e.use_imu_for_bias_feedback);
  EXPECT_DOUBLE_EQ(e.factor_commit_lag_s, 0.5);
  EXPECT_DOUBLE_EQ(e.node_snap_s, 0.001);
  EXPECT_DOUBLE_EQ(e.history_s, 4.0);
  EXPECT_DOUBLE_EQ(e.max_prediction_ahead_s, 0.3);
  EXPECT_DOUBLE_EQ(e.initial_acc_bias_sigma, 0.05);
  EXPECT_DOUBLE_EQ(e.moving_init_after_s, 3.0);
  EXPECT_DOUBLE_EQ(e.moving_init_velocity_sigma, 1.5);
  EXPECT_DOUBLE_EQ(e.imu_lookahead_s, 0.02);
  EXPECT_EQ(d.output.directory, "results");
  EXPECT_FALSE(d.output.imu_rate_trajectory);
  EXPECT_TRUE(d.output.write_map);
}

TEST(Deployment, MisspeltKeyGetsSuggestion) {
  json j = validDeployment();
  j["estimater"] = json::object();
  EXPECT_EQ(errorOf(j), "test.json: /estimater: unknown key (did you mean 'estimator'?)");
  j = validDeployment();
  j["estimator"]["window_sise"] = 5;
  EXPECT_EQ(errorOf(j),
            "test.json: /estimator/window_sise: unknown key (did you mean "
            "'window_size'?)");
  j = validDeployment();
  j["imu"]["noise"]["gyro_noise_densty"] = 1e-4;
  EXPECT_EQ(errorOf(j),
            "test.json: /imu/noise/gyro_noise_densty: unknown key (did you mean "
            "'gyro_noise_density'?)");
  j = validDeployment();
  j["plugins"][1]["weighting"] = {{"covariance_floor", {{"translation", 0.1}}}};
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/1/weighting/covariance_floor/translation: unknown "
            "key (did you mean 'translation_m'?)");
  j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"]["rotation"] = {0, 0, 0, 1};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/rotation: unknown key (did you mean "
            "'rotation_xyzw'?)");
}

TEST(Deployment, PluginParamsAreOpaqueButOtherKeysAreChecked) {
  json j = validDeployment();
  j["plugins"][0]["params"]["anything_goes"] = {{"nested", {1, 2, 3}}};
  EXPECT_NO_THROW(parse(j));
  j["plugins"][0]["parms"] = json::object();
  EXPECT_EQ(errorOf(j), "test.json: /plugins/0/parms: unknown key (did you mean 'params'?)");
  j = validDeployment();
  j["plugins"][0]["params"] = {1, 2};
  EXPECT_EQ(errorOf(j), "test.json: /plugins/0/params: expected an object, got array of 2");
}

TEST(Deployment, CommentKeysAreAllowed) {
  json j = validDeployment();
  j["$schema"] = "https://example.org/superodom-deployment.json";
  j["// about"] = "top-level comment";
  j["imu"]["noise"]["// source"] = "Kalibr allan variance, inflated x10";
  j["sensors"]["// note"] = "not a sensor";
  EXPECT_NO_THROW(parse(j));
  EXPECT_EQ(parse(j).sensors.size(), 3u);
}

TEST(Deployment, WrongTypeNamesPathAndValue) {
  json j = validDeployment();
  j["imu"]["noise"]["gyro_noise_density"] = "abc";
  EXPECT_EQ(errorOf(j),
            "test.json: /imu/noise/gyro_noise_density: expected a number, got string "
            "\"abc\"");
  j = validDeployment();
  j["plugins"][0]["enabled"] = "yes";
  EXPECT_EQ(errorOf(j), "test.json: /plugins/0/enabled: expected a boolean, got string \"yes\"");
  j = validDeployment();
  j["estimator"]["window_size"] = 10.5;
  EXPECT_EQ(errorOf(j), "test.json: /estimator/window_size: expected an integer, got number 10.5");
  j = validDeployment();
  j["plugins"] = json::object();
  EXPECT_EQ(errorOf(j), "test.json: /plugins: expected an array of objects, got empty object");
  j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"]["translation"] = {1, 2};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/translation: expected an array of 3 "
            "numbers, got array of 2");
  j = validDeployment();
  j["source"]["topics"]["/points"] = 3;
  EXPECT_EQ(errorOf(j), "test.json: /source/topics/~1points: expected a string, got number 3");
}

TEST(Deployment, MissingRequiredField) {
  json j = validDeployment();
  j["plugins"][1].erase("name");
  EXPECT_EQ(errorOf(j), "test.json: /plugins/1/name: required field is missing");
  j = validDeployment();
  j.erase("imu");
  EXPECT_EQ(errorOf(j), "test.json: /imu: required field is missing");
  j = validDeployment();
  j["imu"]["noise"].erase("acc_random_walk");
  EXPECT_EQ(errorOf(j), "test.json: /imu/noise/acc_random_walk: required field is missing");
  j = validDeployment();
  j["source"].erase("type");
  EXPECT_EQ(errorOf(j),
            "test.json: /source/type: required field is missing (expected one of "
            "'rosbag', 'rosbag2', 'euroc', 'ros', 'ros2')");
  j = validDeployment();
  j["sensors"]["cam1"].erase("T_B_S");
  EXPECT_EQ(errorOf(j), "test.json: /sensors/cam1/T_B_S: required field is missing");
  j = validDeployment();
  j["name"] = "";
  EXPECT_EQ(errorOf(j), "test.json: /name: expected a non-empty string");
}

TEST(Deployment, BadEnumValue) {
  json j = validDeployment();
  j["estimator"]["mode"] = "fast";
  EXPECT_EQ(errorOf(j),
            "test.json: /estimator/mode: expected one of 'replay', 'realtime', got "
            "string \"fast\"");
  j = validDeployment();
  j["plugins"][0]["weighting"] = {{"robust_loss", "hubr"}};
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/0/weighting/robust_loss: expected one of 'none', "
            "'huber', 'cauchy', got string \"hubr\" (did you mean 'huber'?)");
  j = validDeployment();
  j["source"]["type"] = "bag";
  EXPECT_EQ(errorOf(j),
            "test.json: /source/type: expected one of 'rosbag', 'rosbag2', 'euroc', 'ros', 'ros2', "
            "got string \"bag\"");
}

TEST(Deployment, RangeChecks) {
  json j = validDeployment();
  j["imu"]["noise"]["acc_noise_density"] = -2e-3;
  EXPECT_EQ(errorOf(j),
            "test.json: /imu/noise/acc_noise_density: expected a value in [1e-06, 10], got "
            "-0.002");
  j = validDeployment();
  j["imu"]["noise"]["gyro_random_walk"] = 0;
  EXPECT_EQ(errorOf(j),
            "test.json: /imu/noise/gyro_random_walk: expected a value in [1e-09, 1], got 0");
  j = validDeployment();
  j["plugins"][0]["weighting"] = {{"gate_sigmas", -1}};
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/0/weighting/gate_sigmas: expected a value in [0, 1000000], got "
            "-1");
  j = validDeployment();
  j["estimator"]["window_size"] = 1;
  EXPECT_EQ(errorOf(j), "test.json: /estimator/window_size: expected a value in [2, 1000], got 1");
  j = validDeployment();
  j["source"]["duration_s"] = -5;
  EXPECT_EQ(errorOf(j), "test.json: /source/duration_s: expected a value in [0, 31536000], got -5");
}

// Noise densities or gravity of 1e-300 ran to exit 0 with kilometres of error; every number of
// the file now has a physical range, and the message names the key and the range.
TEST(Deployment, AbsurdValuesAreRejectedWithKeyAndRange) {
  const auto with = [](const std::string& ptr, double v) {
    json j = validDeployment();
    j[json::json_pointer(ptr)] = v;
    return j;
  };
  EXPECT_EQ(errorOf(with("/imu/noise/gyro_noise_density", 1e-300)),
            "test.json: /imu/noise/gyro_noise_density: expected a value in [1e-07, 1], got 1e-300");
  EXPECT_EQ(errorOf(with("/imu/noise/acc_noise_density", 1e-300)),
            "test.json: /imu/noise/acc_noise_density: expected a value in [1e-06, 10], got 1e-300");
  EXPECT_EQ(errorOf(with("/imu/noise/gyro_random_walk", 1e300)),
            "test.json: /imu/noise/gyro_random_walk: expected a value in [1e-09, 1], got 1e+300");
  EXPECT_EQ(errorOf(with("/imu/noise/acc_random_walk", 1e-300)),
            "test.json: /imu/noise/acc_random_walk: expected a value in [1e-08, 10], got 1e-300");
  EXPECT_EQ(errorOf(with("/imu/gravity", 1e-300)),
            "test.json: /imu/gravity: expected a value in [1, 30], got 1e-300");
  EXPECT_EQ(errorOf(with("/sensors/lidar/T_B_S/translation/0", 1e300)),
            "test.json: /sensors/lidar/T_B_S/translation: expected components within +-1000 m, "
            "got 1e+300");
  EXPECT_EQ(errorOf(with("/source/reorder_window_s", 1e300)),
            "test.json: /source/reorder_window_s: expected a value in [0, 86400], got 1e+300");
  EXPECT_EQ(errorOf(with("/source/duration_s", 1e300)),
            "test.json: /source/duration_s: expected a value in [0, 31536000], got 1e+300");
  EXPECT_EQ(errorOf(with("/plugins/0/weighting/covariance_scale", 1e-300)),
            "test.json: /plugins/0/weighting/covariance_scale: expected a value in [1e-06, "
            "1000000], got 1e-300");
  EXPECT_EQ(errorOf(with("/plugins/0/weighting/covariance_floor/translation_m", 1e300)),
            "test.json: /plugins/0/weighting/covariance_floor/translation_m: expected a value in "
            "[0, 10000], got 1e+300");
  EXPECT_EQ(errorOf(with("/estimator/initial_acc_bias_sigma", 1e-300)),
            "test.json: /estimator/initial_acc_bias_sigma: expected a value in [1e-06, 100], got "
            "1e-300");
  EXPECT_EQ(
      errorOf(with("/estimator/factor_commit_lag_s", 1e300)),
      "test.json: /estimator/factor_commit_lag_s: expected a value in [0, 86400], got 1e+300");
  EXPECT_EQ(errorOf(with("/estimator/history_s", 1e300)),
            "test.json: /estimator/history_s: expected a value in (0, 86400], got 1e+300");
  // The ends of the ranges are accepted: real IMUs from navigation grade to cheap MEMS.
  json j = validDeployment();
  j["imu"]["noise"] = {{"gyro_noise_density", 1e-7},
                       {"acc_noise_density", 10.0},
                       {"gyro_random_walk", 1e-9},
                       {"acc_random_walk", 10.0}};
  j["imu"]["gravity"] = 1.62;
  EXPECT_NO_THROW(parse(j));
}

TEST(Deployment, NaNAndOverflowAreErrors) {
  // NaN is not JSON: the parser stops at it and names line and column.
  std::string text = validDeployment().dump(2);
  const std::string needle = "\"gravity\"";
  ASSERT_EQ(text.find(needle), std::string::npos);
  text.insert(text.find("\"noise\""), "\"gravity\": NaN,\n    ");
  const std::string msg = errorOfText(text);
  EXPECT_EQ(msg.rfind("test.json:", 0), 0u) << msg;
  EXPECT_NE(msg.find(": malformed JSON: syntax error while parsing value - invalid literal"),
            std::string::npos)
      << msg;
  EXPECT_EQ(errorOfText(R"({"name": "x", "imu": {"gravity": 1e400}})"),
            "test.json: /: malformed JSON: number overflow parsing '1e400'");
}

TEST(Deployment, MalformedJsonReportsLineAndColumn) {
  EXPECT_EQ(errorOfText("{\n  \"name\": \"x\",\n}\n"),
            "test.json:3:1: malformed JSON: syntax error while parsing object key - unexpected "
            "'}'; expected string literal");
  // A missing comma: the position is the end of the token the parser did not expect.
  EXPECT_EQ(errorOfText("{\n  \"name\": \"x\"\n  \"imu\": {}\n}"),
            "test.json:3:7: malformed JSON: syntax error while parsing object - unexpected "
            "string literal; expected '}'");
  EXPECT_EQ(errorOfText(""),
            "test.json:1:1: malformed JSON: syntax error while parsing value - unexpected end of "
            "input; expected '[', '{', or a literal");
  EXPECT_EQ(errorOfText("[1, 2]"), "test.json: /: expected an object, got array of 2");
}

TEST(Deployment, DuplicateJsonKeyIsAnError) {
  const std::string text = R"({"name": "a", "sensors": {"lidar": {}, "lidar": {}}})";
  EXPECT_EQ(errorOfText(text),
            "test.json: /sensors/lidar: duplicate key (each key may appear "
            "once per object)");
}

TEST(Deployment, MissingFileIsOneClearMessage) {
  try {
    superodom::loadDeployment("/nonexistent/dir/husky.json");
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "/nonexistent/dir/husky.json: deployment file not found");
  }
  TempDir tmp;
  try {
    superodom::loadDeployment(tmp.path.string());
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()),
              tmp.path.string() + ": is a directory, expected a deployment file (.json)");
  }
}

// A FIFO blocked the reader until a writer appeared, /dev/zero never ended and a 100 MB file was
// read whole: each is one clear line now, before anything is read.
TEST(Deployment, NonRegularAndHugeFilesAreRefusedWithoutReading) {
  TempDir tmp;
  const fs::path fifo = tmp.path / "pipe.json";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const auto errorOfFile = [](const std::string& path) -> std::string {
    try {
      superodom::loadDeployment(path);
    } catch (const ConfigError& e) {
      return e.what();
    }
    ADD_FAILURE() << "expected a ConfigError for " << path;
    return "";
  };
  EXPECT_EQ(
      errorOfFile(fifo.string()),
      fifo.string() + ": is a FIFO (named pipe), expected a deployment file (a regular file)");
  EXPECT_EQ(errorOfFile("/dev/zero"),
            "/dev/zero: is a character device, expected a deployment file (a regular file)");
  // 100 MB, sparse: nothing is written, and the loader must not read it either.
  const fs::path big = tmp.path / "big.json";
  std::ofstream(big).put('{');
  fs::resize_file(big, 100u << 20);
  EXPECT_EQ(errorOfFile(big.string()),
            big.string() + ": is 104857600 bytes, larger than any deployment file (limit 16 MiB)");
}

TEST(Deployment, LoadFromFileNamesTheFileInErrors) {
  TempDir tmp;
  const fs::path p = tmp.write("bad.json", "{\n\n   \"name\": x\n}");
  try {
    superodom::loadDeployment(p.string());
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), p.string() +
                                         ":3:12: malformed JSON: syntax error while "
                                         "parsing value - invalid literal; last read: "
                                         "'\"name\": x'");
  }
}

TEST(Deployment, EnvironmentSubstitution) {
  ::setenv("SUPERODOM_TEST_ROOT", "/data/root", 1);
  ::setenv("SUPERODOM_TEST_EMPTY", "", 1);
  ::unsetenv("SUPERODOM_TEST_UNSET");
  json j = validDeployment();
  j["source"]["path"] = "${SUPERODOM_TEST_ROOT}/run.bag";
  j["description"] =
      "${SUPERODOM_TEST_UNSET:-fallback} and ${SUPERODOM_TEST_EMPTY:-empty} "
      "and [${SUPERODOM_TEST_EMPTY}] and $${literal}";
  j["plugins"][0]["params"]["map_file"] = "${SUPERODOM_TEST_ROOT}/map.pcd";
  Deployment d = parse(j);
  EXPECT_EQ(d.source.path, "/data/root/run.bag");
  EXPECT_EQ(d.description, "fallback and empty and [] and ${literal}");
  EXPECT_EQ(json::parse(d.plugins[0].params_json)["map_file"], "/data/root/map.pcd");

  j["source"]["path"] = "${SUPERODOM_TEST_UNSET:-../shared}/run.bag";  // default, then resolved
  EXPECT_EQ(parse(j).source.path, "/shared/run.bag");

  j["source"]["path"] = "${SUPERODOM_TEST_UNSET}/run.bag";
  EXPECT_EQ(errorOf(j),
            "test.json: /source/path: environment variable 'SUPERODOM_TEST_UNSET' is "
            "not set (in \"${SUPERODOM_TEST_UNSET}/run.bag\"; write "
            "${SUPERODOM_TEST_UNSET:-default} to give a default)");
  j = validDeployment();
  j["plugins"][1]["inputs"][0] = "${SUPERODOM_TEST_UNSET";
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/1/inputs/0: unterminated '${' in "
            "\"${SUPERODOM_TEST_UNSET\" (write $${ for a literal ${)");
}

TEST(Deployment, RelativePathsResolveAgainstTheFile) {
  json j = validDeployment();
  j["source"]["path"] = "../bags/./run.bag";
  j["plugin_paths"] = {"plugins", "/opt/superodom/plugins"};
  j["plugins"][0]["library"] = "./build/libsuperodom_mine.so";
  Deployment d = parse(j, "/work/deploy");
  EXPECT_EQ(d.source.path, "/work/bags/run.bag");
  EXPECT_EQ(d.plugin_paths,
            (std::vector<std::string>{"/work/deploy/plugins", "/opt/superodom/plugins"}));
  EXPECT_EQ(d.plugins[0].library, "/work/deploy/build/libsuperodom_mine.so");
  EXPECT_EQ(d.plugins[1].library, "visual");  // an id: the host searches for it
  EXPECT_EQ(d.output.directory, "out");       // relative to the working directory, like --out

  // loadDeployment uses the file's own directory, whatever the working directory is.
  TempDir tmp;
  const fs::path p = tmp.write("sub/deploy.json", j.dump());
  d = superodom::loadDeployment(p.string());
  EXPECT_EQ(d.source.path, (tmp.path / "bags/run.bag").string());
  EXPECT_EQ(d.plugin_paths[0], (tmp.path / "sub/plugins").string());
  EXPECT_EQ(d.file, p.string());
}

TEST(Deployment, ExtrinsicFormsAgree) {
  // T_B_S with roll 0.3, pitch -0.4, yaw 1.2 and t = (0.5, -0.25, 1), written three ways. The
  // quaternion and matrix are the closed forms of Rz(yaw)*Ry(pitch)*Rx(roll), written out here
  // independently of the loader's Eigen AngleAxis products.
  const double r = 0.3, p = -0.4, y = 1.2;
  const double cr = std::cos(r / 2), sr = std::sin(r / 2), cp = std::cos(p / 2),
               sp = std::sin(p / 2), cy = std::cos(y / 2), sy = std::sin(y / 2);
  const double qx = sr * cp * cy - cr * sp * sy, qy = cr * sp * cy + sr * cp * sy,
               qz = cr * cp * sy - sr * sp * cy, qw = cr * cp * cy + sr * sp * sy;
  const double Cr = std::cos(r), Sr = std::sin(r), Cp = std::cos(p), Sp = std::sin(p),
               Cy = std::cos(y), Sy = std::sin(y);
  const json matrix = {{Cy * Cp, Cy * Sp * Sr - Sy * Cr, Cy * Sp * Cr + Sy * Sr, 0.5},
                       {Sy * Cp, Sy * Sp * Sr + Cy * Cr, Sy * Sp * Cr - Cy * Sr, -0.25},
                       {-Sp, Cp * Sr, Cp * Cr, 1.0},
                       {0, 0, 0, 1}};
  json j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"] = {{"translation", {0.5, -0.25, 1.0}},
                                    {"rotation_xyzw", {qx, qy, qz, qw}}};
  j["sensors"]["cam0"]["T_B_S"] = {{"translation", {0.5, -0.25, 1.0}}, {"rpy", {r, p, y}}};
  j["sensors"]["cam1"]["T_B_S"] = {{"matrix", matrix}};
  const Deployment d = parse(j);
  const auto& a = d.sensors.at("lidar").T_B_S;
  const auto& b = d.sensors.at("cam0").T_B_S;
  const auto& c = d.sensors.at("cam1").T_B_S;
  EXPECT_LT(angleBetween(a.rotation, b.rotation), 1e-12);
  EXPECT_LT(angleBetween(a.rotation, c.rotation), 1e-12);
  EXPECT_LT((a.translation - Eigen::Vector3d(0.5, -0.25, 1.0)).norm(), 1e-15);
  EXPECT_LT((c.translation - a.translation).norm(), 1e-15);
  EXPECT_LT((b.translation - a.translation).norm(), 1e-15);
  // And the convention itself: yaw of +90 deg maps the sensor's x axis onto the body's y axis.
  j["sensors"]["cam0"]["T_B_S"]["rpy"] = {0, 0, M_PI / 2};
  const Eigen::Vector3d x_in_b =
      parse(j).sensors.at("cam0").T_B_S.rotation * Eigen::Vector3d::UnitX();
  EXPECT_LT((x_in_b - Eigen::Vector3d::UnitY()).norm(), 1e-12);
}

TEST(Deployment, QuaternionNormIsChecked) {
  json j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"]["rotation_xyzw"] = {0, 0, 0.7071, 0.7071};  // |q| = 0.99999
  const Eigen::Quaterniond q = parse(j).sensors.at("lidar").T_B_S.rotation;
  EXPECT_NEAR(q.norm(), 1.0, 1e-15);
  EXPECT_NEAR(q.z(), std::sqrt(0.5), 1e-15);
  j["sensors"]["lidar"]["T_B_S"]["rotation_xyzw"] = {0, 0, 0, 0.9};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/rotation_xyzw: not a unit quaternion "
            "(norm 0.9; expected 1 within 1e-3; component order is x, y, z, w)");
  j["sensors"]["lidar"]["T_B_S"]["rotation_xyzw"] = {0, 0, 0, 0};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/rotation_xyzw: not a unit quaternion "
            "(norm 0; expected 1 within 1e-3; component order is x, y, z, w)");
}

TEST(Deployment, ExtrinsicFormErrors) {
  json j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"]["rpy"] = {0, 0, 0};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S: give one of \"rotation_xyzw\" and "
            "\"rpy\", not both");
  j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"] = {{"translation", {0, 0, 0}}};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S: missing the rotation: give "
            "\"rotation_xyzw\" [x, y, z, w] or \"rpy\" [roll, pitch, yaw] in radians");
  j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"] = {{"rotation_xyzw", {0, 0, 0, 1}}};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/translation: required field is missing "
            "(or give the 4x4 \"matrix\" form)");
  j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"]["matrix"] = json::array();
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S: give either \"matrix\" or "
            "\"translation\" with one of \"rotation_xyzw\" and \"rpy\", not both");
  const json scaled = {{1.1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}};
  j = validDeployment();
  j["sensors"]["lidar"]["T_B_S"] = {{"matrix", scaled}};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/matrix: rotation block is not "
            "orthonormal (max |R^T R - I| = 0.21, tolerance 1e-3)");
  const json mirror = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, -1, 0}, {0, 0, 0, 1}};
  j["sensors"]["lidar"]["T_B_S"] = {{"matrix", mirror}};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/matrix: rotation block has determinant "
            "-1 (a reflection, not a rotation)");
  const json bottom = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 1, 1}};
  j["sensors"]["lidar"]["T_B_S"] = {{"matrix", bottom}};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/matrix/3: expected the homogeneous row "
            "[0, 0, 0, 1]");
  const json three = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  j["sensors"]["lidar"]["T_B_S"] = {{"matrix", three}};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/lidar/T_B_S/matrix: expected an array of 4 arrays of "
            "4 numbers, got array of 3");
}

TEST(Deployment, DuplicateAndReservedNames) {
  json j = validDeployment();
  j["plugins"][1]["name"] = "lio";
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/1/name: duplicate plugin name 'lio' (also at "
            "/plugins/0/name); instance names must be unique");
  j = validDeployment();
  j["sensors"]["imu"] = {{"T_B_S", {{"translation", {0, 0, 0}}, {"rpy", {0, 0, 0}}}}};
  EXPECT_EQ(errorOf(j),
            "test.json: /sensors/imu: 'imu' is the IMU (/imu/sensor); the IMU "
            "defines the body frame B and takes no extrinsic");
  j = validDeployment();
  j["plugins"][0]["name"] = "my plugin";
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/0/name: invalid plugin name \"my plugin\" (use "
            "letters, digits, '_', '-', '.'; not starting with '.')");
  j = validDeployment();
  j["source"]["topics"]["/imu/raw"] = "imu";
  EXPECT_EQ(errorOf(j),
            "test.json: /source/topics/~1imu~1raw: sensor 'imu' is already fed by "
            "topic \"/imu/data\" (one topic per sensor)");
  j = validDeployment();
  j["plugins"][1]["inputs"] = {"cam0", "cam0"};
  EXPECT_EQ(errorOf(j), "test.json: /plugins/1/inputs/1: sensor 'cam0' is listed twice");
}

TEST(Deployment, UnknownSensorReferences) {
  json j = validDeployment();
  j["plugins"][0]["inputs"] = {"lidr"};
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/0/inputs/0: unknown sensor \"lidr\" (did you mean "
            "'lidar'?); known sensors: 'imu' (the IMU, /imu/sensor), 'cam0', 'cam1', "
            "'lidar'");
  j = validDeployment();
  j["source"]["topics"]["/gps/fix"] = "gps";
  EXPECT_EQ(errorOf(j),
            "test.json: /source/topics/~1gps~1fix: unknown sensor \"gps\"; known "
            "sensors: 'imu' (the IMU, /imu/sensor), 'cam0', 'cam1', 'lidar'");
  j = validDeployment();
  j["source"]["topics"].erase("/points");
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/0/inputs/0: sensor 'lidar' is not fed by any topic "
            "in /source/topics");
  j = validDeployment();
  j["source"]["topics"].erase("/imu/data");
  EXPECT_EQ(errorOf(j),
            "test.json: /source/topics: no topic feeds the IMU sensor 'imu' (the IMU "
            "is required; map its topic to \"imu\")");
  j = validDeployment();
  j["source"]["stereo_pairs"] = {{"cam0", "cam2"}};
  EXPECT_EQ(errorOf(j),
            "test.json: /source/stereo_pairs/cam0: unknown sensor \"cam2\" (did you "
            "mean 'cam0'?); known sensors: 'imu' (the IMU, /imu/sensor), 'cam0', "
            "'cam1', 'lidar'");
  j = validDeployment();
  j["plugins"][0]["inputs"] = json::array();
  EXPECT_EQ(errorOf(j), "test.json: /plugins/0/inputs: expected at least one input sensor");
}

TEST(Deployment, RenamedImuSensor) {
  json j = validDeployment();
  j["imu"]["sensor"] = "imu0";
  j["source"]["topics"]["/imu/data"] = "imu0";
  j["plugins"][1]["inputs"] = {"cam0", "imu0"};
  const Deployment d = parse(j);
  EXPECT_EQ(d.imu.sensor, "imu0");
  j["plugins"][1]["inputs"] = {"cam0", "imu"};
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/1/inputs/1: unknown sensor \"imu\" (did you mean "
            "'imu0'?); known sensors: 'imu0' (the IMU, /imu/sensor), 'cam0', 'cam1', "
            "'lidar'");
}

TEST(Deployment, ImuOnlyDeploymentIsValid) {
  json j = validDeployment();
  j.erase("sensors");
  j.erase("plugins");
  j["source"]["topics"] = {{"/imu/data", "imu"}};
  const Deployment d = parse(j);
  EXPECT_TRUE(d.sensors.empty());
  EXPECT_TRUE(d.plugins.empty());
}

TEST(Deployment, CheckSourceExists) {
  TempDir tmp;
  json j = validDeployment();
  j["source"]["path"] = "run.bag";
  Deployment d = parse(j, tmp.path.string());
  try {
    superodom::checkSourceExists(d);
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), "test.json: /source/path: no such file or directory: " +
                                         (tmp.path / "run.bag").string());
  }
  tmp.write("run.bag", "not really a bag");
  EXPECT_NO_THROW(superodom::checkSourceExists(d));
  d.source.type = "euroc";
  EXPECT_THROW(superodom::checkSourceExists(d), ConfigError);
}

// Every deployment shipped in configs/ must validate, with its data where the tests find it.
// Deployments over recorded data (under $SUPERODOM_DATA) must also find that data; those over
// simulated bags (sim_*.json) take their bag from `superodom run --input`.
TEST(Deployment, RepositoryConfigsValidate) {
  const fs::path configs = fs::path(SUPERODOM_SOURCE_DIR) / "configs";
  if (std::getenv("SUPERODOM_DATA") == nullptr) {
    ::setenv("SUPERODOM_DATA", (std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data").c_str(), 1);
  }
  std::vector<fs::path> files;
  if (fs::is_directory(configs)) {
    for (const auto& entry : fs::recursive_directory_iterator(configs)) {
      if (entry.is_regular_file() && entry.path().extension() == ".json") {
        files.push_back(entry.path());
      }
    }
  }
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files) {
    SCOPED_TRACE(f.string());
    try {
      const Deployment d = superodom::loadDeployment(f.string());
      const std::string data = std::getenv("SUPERODOM_DATA");
      if (d.source.path.compare(0, data.size(), data) == 0) superodom::checkSourceExists(d);
    } catch (const ConfigError& e) {
      ADD_FAILURE() << e.what();
    }
  }
  std::cout << "validated " << files.size() << " deployment file(s) under " << configs << "\n";
}

// The complete example in docs/deployment.md (each ```json block after a
// "<!-- validated-example -->" marker) is a valid deployment, so the reference cannot rot.
TEST(Deployment, DocumentedExampleValidates) {
  const fs::path doc = fs::path(SUPERODOM_SOURCE_DIR) / "docs" / "deployment.md";
  std::ifstream in(doc);
  ASSERT_TRUE(in) << "cannot read " << doc;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string marker = "<!-- validated-example -->";
  size_t examples = 0;
  for (size_t at = text.find(marker); at != std::string::npos; at = text.find(marker, at + 1)) {
    const size_t open = text.find("```json\n", at);
    ASSERT_NE(open, std::string::npos);
    const size_t begin = open + 8;
    const size_t end = text.find("\n```", begin);
    ASSERT_NE(end, std::string::npos);
    const Deployment d =
        parseDeployment(text.substr(begin, end - begin), doc.string(), doc.parent_path().string());
    EXPECT_FALSE(d.name.empty());
    ++examples;
  }
  EXPECT_GE(examples, 1u);
}

TEST(Deployment, MessagesStayOnOneLine) {
  json j = validDeployment();
  j["estimator"]["bad\nkey"] = 1;
  const std::string msg = errorOf(j);
  EXPECT_EQ(msg.rfind("test.json: /estimator/bad\\u000akey: unknown key (known keys: ", 0), 0u)
      << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos);
  j = validDeployment();
  j["name"] = 42;
  j["description"] = "line one\nline two";
  EXPECT_EQ(errorOf(j), "test.json: /name: expected a string, got number 42");
  j = validDeployment();
  j["source"]["type"] = "ros\nbag";
  EXPECT_EQ(errorOf(j),
            "test.json: /source/type: expected one of 'rosbag', 'rosbag2', 'euroc', 'ros', 'ros2', "
            "got string \"ros\\nbag\" (did you mean 'rosbag'?)");
}

TEST(Deployment, AbsurdNestingIsRefused) {
  std::string deep = R"({"name": "x", "plugins": [{"params": {"a": )";
  for (int i = 0; i < 100000; ++i) deep += "[";
  const std::string msg = errorOfText(deep);
  EXPECT_EQ(msg.rfind("test.json: /plugins/0/params/a/0/0/", 0), 0u) << msg.substr(0, 80);
  EXPECT_NE(msg.find(": nesting deeper than 64 levels"), std::string::npos);
}

// Whatever the bytes, the loader answers with a ConfigError or a Deployment: no other exception
// type and no crash. Fixed-seed mutations of a valid file: byte deletions, insertions of JSON
// punctuation, and replacements.
TEST(Deployment, MutatedFilesGiveConfigErrorsOnly) {
  json base = validDeployment();
  base["source"]["stereo_pairs"] = {{"cam0", "cam1"}};
  base["plugins"][0]["weighting"] = {{"gate_sigmas", 5}, {"robust_loss", "huber"}};
  const std::string text = base.dump(1);
  const std::string alphabet = "{}[]\":,0123456789.-eE+ntfalsru\\/ $\n";
  uint64_t state = 0x9E3779B97F4A7C15ull;  // splitmix64, fixed seed
  auto next = [&state] {
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  };
  int accepted = 0, rejected = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    std::string t = text;
    const int edits = 1 + static_cast<int>(next() % 3);
    for (int k = 0; k < edits; ++k) {
      const size_t pos = next() % t.size();
      const char c = alphabet[next() % alphabet.size()];
      switch (next() % 3) {
        case 0:
          t.erase(pos, 1);
          break;
        case 1:
          t.insert(pos, 1, c);
          break;
        default:
          t[pos] = c;
      }
    }
    try {
      parseDeployment(t, "fuzz.json", "/base");
      ++accepted;
    } catch (const ConfigError& e) {
      const std::string msg = e.what();
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
      EXPECT_EQ(msg.rfind("fuzz.json", 0), 0u) << msg;
      ++rejected;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "non-ConfigError exception: " << e.what() << "\nfor input:\n" << t;
    }
  }
  // Most single-byte edits break something the validator must notice; some (digits inside
  // numbers, whitespace) are still valid files.
  EXPECT_GT(rejected, 2000);
  EXPECT_GT(accepted, 10);
}

namespace {

TEST(Deployment, SharedInformationNamesAnotherPlugin) {
  json j = validDeployment();
  EXPECT_TRUE(parse(j).plugins[1].weighting.shared_information_with.empty());  // off by default
  j["plugins"][1]["weighting"] = {{"shared_information", {{"with", "lio"}}}};
  const Deployment d = parse(j);
  const auto& w = d.plugins[1].weighting;
  EXPECT_EQ(w.shared_information_with, "lio");
  EXPECT_EQ(w.shared_information_rule, "ellipsoidal_intersection");
  EXPECT_EQ(w.shared_information_factors, "flagged");
  j["plugins"][1]["weighting"]["shared_information"]["rule"] = "covariance_intersection";
  EXPECT_EQ(parse(j).plugins[1].weighting.shared_information_rule, "covariance_intersection");
  j["plugins"][1]["weighting"]["shared_information"]["factors"] = "all";
  EXPECT_EQ(parse(j).plugins[1].weighting.shared_information_factors, "all");
  j["plugins"][1]["weighting"]["shared_information"]["with"] = "lidar";
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/1/weighting/shared_information/with: no plugin instance named "
            "'lidar'");
  j["plugins"][1]["weighting"]["shared_information"]["with"] = "vio";
  EXPECT_EQ(errorOf(j),
            "test.json: /plugins/1/weighting/shared_information/with: a plugin cannot share "
            "information with itself");
}

}  // namespace
