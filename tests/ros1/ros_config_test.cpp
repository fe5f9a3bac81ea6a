// source.type "ros" in the deployment file: its defaults, its keys, the errors naming the JSON
// path, and that a bag deployment becomes a live one by swapping the source block only.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/config/deployment.h"
#include "core/config/deployment_io.h"

using nlohmann::json;
using superodom::ConfigError;
using superodom::Deployment;
using superodom::parseDeployment;

namespace {

json bagDeployment() {
  return json::parse(R"({
    "name": "live",
    "source": {"type": "rosbag", "path": "run.bag",
               "topics": {"/imu/data": "imu", "/points": "lidar"}},
    "imu": {"noise": {"gyro_noise_density": 1.7e-4, "acc_noise_density": 2.0e-3,
                      "gyro_random_walk": 1.9e-5, "acc_random_walk": 3.0e-3}},
    "sensors": {"lidar": {"T_B_S": {"translation": [0.1, 0.0, 0.2], "rotation_xyzw": [0, 0, 0, 1]}}},
    "plugins": [{"name": "lio", "library": "lidar", "inputs": ["lidar"]}]
  })");
}

json liveDeployment() {
  json j = bagDeployment();
  j["source"] = {{"type", "ros"}, {"topics", j["source"]["topics"]}};
  return j;
}

Deployment parse(const json& j) { return parseDeployment(j.dump(2), "live.json", "/base"); }

std::string errorOf(const json& j) {
  try {
    parse(j);
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no error for " << j.dump();
  return "";
}

}  // namespace

TEST(RosSource, SwappingTheSourceBlockKeepsSensorsAndPlugins) {
  const Deployment bag = parse(bagDeployment());
  const Deployment live = parse(liveDeployment());
  EXPECT_EQ(live.source.type, "ros");
  EXPECT_EQ(live.source.path, "");
  EXPECT_EQ(live.source.topics, bag.source.topics);
  EXPECT_EQ(live.plugins.size(), bag.plugins.size());
  EXPECT_EQ(live.sensors.at("lidar").T_B_S.translation, bag.sensors.at("lidar").T_B_S.translation);
  // Defaults.
  const auto& r = live.source.ros;
  EXPECT_FALSE(r.use_sim_time);
  EXPECT_EQ(r.odom_frame, "odom");
  EXPECT_EQ(r.body_frame, "base_link");
  EXPECT_TRUE(r.publish_tf);
  EXPECT_TRUE(r.publish_static_tf);
  EXPECT_EQ(r.odometry_topic, "/odometry");
  EXPECT_DOUBLE_EQ(r.master_timeout_s, 30.0);
  // A live source needs no file: checkSourceExists has nothing to check.
  EXPECT_NO_THROW(superodom::checkSourceExists(live));
}

TEST(RosSource, ReadsEveryKeyAndPrintsBackToTheSameDeployment) {
  json j = liveDeployment();
  j["source"]["use_sim_time"] = true;
  j["source"]["frames"] = {
      {"odom", "map"}, {"body", "imu_link"}, {"sensors", {{"lidar", "velodyne"}}}};
  j["source"]["publish_tf"] = false;
  j["source"]["odometry_topic"] = "/superodom/odometry";
  j["source"]["stale_timeout_s"] = 2.5;
  j["source"]["master_timeout_s"] = 4;
  j["source"]["queue_size"] = 7;
  const Deployment d = parse(j);
  EXPECT_TRUE(d.source.ros.use_sim_time);
  EXPECT_EQ(d.source.ros.odom_frame, "map");
  EXPECT_EQ(d.source.ros.body_frame, "imu_link");
  EXPECT_EQ(d.source.ros.sensor_frames.at("lidar"), "velodyne");
  EXPECT_FALSE(d.source.ros.publish_tf);
  EXPECT_EQ(d.source.ros.odometry_topic, "/superodom/odometry");
  EXPECT_DOUBLE_EQ(d.source.ros.stale_timeout_s, 2.5);
  EXPECT_DOUBLE_EQ(d.source.ros.master_timeout_s, 4.0);
  EXPECT_EQ(d.source.ros.queue_size, 7u);
  const Deployment again = parseDeployment(superodom::deploymentToJson(d), "printed", "/base");
  EXPECT_EQ(superodom::deploymentToJson(again), superodom::deploymentToJson(d));
  EXPECT_EQ(again.source.ros.sensor_frames, d.source.ros.sensor_frames);
  EXPECT_EQ(again.source.ros.queue_size, 7u);
}

TEST(RosSource, ErrorsNameTheKey) {
  json j = liveDeployment();
  j["source"]["path"] = "run.bag";
  EXPECT_NE(errorOf(j).find("/source/path: unknown key"), std::string::npos) << errorOf(j);

  j = liveDeployment();
  j["source"]["frames"] = {{"odom", "odom"}, {"body", "odom"}};
  EXPECT_NE(errorOf(j).find("/source/frames/body: the body frame must differ"), std::string::npos)
      << errorOf(j);

  j = liveDeployment();
  j["source"]["frames"] = {{"sensors", {{"lidr", "velodyne"}}}};
  EXPECT_NE(errorOf(j).find("/source/frames/sensors/lidr: unknown sensor \"lidr\""),
            std::string::npos)
      << errorOf(j);

  j = liveDeployment();
  j["source"]["odometry_topic"] = "odometry";
  EXPECT_NE(errorOf(j).find("/source/odometry_topic: expected a global topic name"),
            std::string::npos)
      << errorOf(j);

  j = liveDeployment();
  j["source"]["master_timeout_s"] = 0;
  EXPECT_NE(errorOf(j).find("/source/master_timeout_s"), std::string::npos) << errorOf(j);

  j = liveDeployment();
  j["source"]["type"] = "roz";
  EXPECT_NE(errorOf(j).find("(did you mean 'ros'?)"), std::string::npos) << errorOf(j);
}
