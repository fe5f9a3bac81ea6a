// source.type "ros2" in the deployment file: the ROS 2 keys (domain, interface, per-topic QoS
// overrides), their errors naming the JSON path, the round trip through deploymentToJson; and
// the ROS 2 type names the node reports.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/config/deployment.h"
#include "core/config/deployment_io.h"
#include "core/dds/dds_transport.h"

using nlohmann::json;
using superodom::ConfigError;
using superodom::Deployment;
using superodom::parseDeployment;

namespace {

json liveDeployment(const json& extra = json::object()) {
  json j = json::parse(R"({
    "name": "live",
    "source": {"type": "ros2", "topics": {"/imu/data": "imu", "/points": "lidar"}},
    "imu": {"noise": {"gyro_noise_density": 1.7e-4, "acc_noise_density": 2.0e-3,
                      "gyro_random_walk": 1.9e-5, "acc_random_walk": 3.0e-3}},
    "sensors": {"lidar": {"T_B_S": {"translation": [0.1, 0.0, 0.2], "rotation_xyzw": [0, 0, 0, 1]}}},
    "plugins": [{"name": "lio", "library": "lidar", "inputs": ["lidar"]}]
  })");
  for (auto& [k, v] : extra.items()) j["source"][k] = v;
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

TEST(Ros2Source, DefaultsAndOverrides) {
  const Deployment d = parse(liveDeployment());
  EXPECT_EQ(d.source.type, "ros2");
  EXPECT_EQ(d.source.path, "");
  EXPECT_EQ(d.source.ros.domain_id, -1);  // ROS_DOMAIN_ID, else 0
  EXPECT_EQ(d.source.ros.network_interface, "lo");
  EXPECT_TRUE(d.source.ros.qos.empty());
  EXPECT_EQ(d.source.ros.odometry_topic, "/odometry");

  const Deployment o =
      parse(liveDeployment({{"domain_id", 42},
                            {"network_interface", "eth0"},
                            {"qos",
                             {{"/points", {{"reliability", "reliable"}, {"depth", 20}}},
                              {"/imu/data", {{"durability", "transient_local"}}}}}}));
  EXPECT_EQ(o.source.ros.domain_id, 42);
  EXPECT_EQ(o.source.ros.network_interface, "eth0");
  EXPECT_EQ(o.source.ros.qos.at("/points").reliability, "reliable");
  EXPECT_EQ(o.source.ros.qos.at("/points").depth, 20);
  EXPECT_EQ(o.source.ros.qos.at("/points").durability, "");
  EXPECT_EQ(o.source.ros.qos.at("/imu/data").durability, "transient_local");

  // deploymentToJson re-reads as itself.
  const Deployment again = parseDeployment(superodom::deploymentToJson(o), "again.json", "/base");
  EXPECT_EQ(again.source.ros.domain_id, 42);
  EXPECT_EQ(again.source.ros.qos.at("/points").depth, 20);
  EXPECT_EQ(again.source.ros.qos.at("/imu/data").durability, "transient_local");
}

TEST(Ros2Source, BadKeysNameTheirPath) {
  EXPECT_NE(errorOf(liveDeployment({{"domain_id", 233}})).find("/source/domain_id"),
            std::string::npos);
  EXPECT_NE(errorOf(liveDeployment({{"network_interface", "lo\"/><x"}}))
                .find("/source/network_interface: expected an interface name"),
            std::string::npos);
  EXPECT_NE(errorOf(liveDeployment({{"qos", {{"/nope", {{"depth", 3}}}}}}))
                .find("/source/qos/~1nope: topic \"/nope\" is not in /source/topics"),
            std::string::npos);
  EXPECT_NE(errorOf(liveDeployment({{"qos", {{"/points", {{"reliability", "reliabel"}}}}}}))
                .find("/source/qos/~1points/reliability: expected one of"),
            std::string::npos);
  EXPECT_NE(errorOf(liveDeployment({{"qos", {{"/points", {{"depht", 3}}}}}}))
                .find("/source/qos/~1points/depht: unknown key"),
            std::string::npos);
  // ROS 1's master does not exist on ROS 2.
  EXPECT_NE(errorOf(liveDeployment({{"master_timeout_s", 3}})).find("/source/master_timeout_s"),
            std::string::npos);
  // ...and the ROS 2 keys not on ROS 1.
  json ros1 = liveDeployment({{"domain_id", 3}});
  ros1["source"]["type"] = "ros";
  EXPECT_NE(errorOf(ros1).find("/source/domain_id: unknown key"), std::string::npos);
}

TEST(Ros2Source, TypeNamesAsRos2ShowsThem) {
  using superodom::dds::ros2TypeName;
  EXPECT_EQ(ros2TypeName("sensor_msgs::msg::dds_::Imu_"), "sensor_msgs/msg/Imu");
  EXPECT_EQ(ros2TypeName("tf2_msgs::msg::dds_::TFMessage_"), "tf2_msgs/msg/TFMessage");
  EXPECT_EQ(ros2TypeName("livox_ros_driver2::msg::dds_::CustomMsg_"),
            "livox_ros_driver2/msg/CustomMsg");
  EXPECT_EQ(ros2TypeName("SomeVendorType"), "SomeVendorType");
}
