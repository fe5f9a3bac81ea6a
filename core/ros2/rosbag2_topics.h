// Reading poses and transforms out of ROS 2 bags (for evaluation: `BAG:TOPIC` trajectories and
// TF chains), without ROS types in the interface. Bags are what rosbag2_reader.h opens: a
// directory with metadata.yaml, or one .mcap / .db3 file. Every function throws SourceError
// (core/io/source.h) naming the bag: a missing topic (with the list of topics), a type that is not
// the one needed, a corrupt file (with the byte offset), a message whose CDR does not decode.
#pragma once

#include <superodom/plugin_abi.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <string>
#include <vector>

#include "core/io/trajectory_io.h"

namespace superodom::ros2 {

struct BagTopicSummary {
  std::string topic, type;  // "/odom", "nav_msgs/msg/Odometry"
  uint64_t messages = 0;
  sod_time_ns first_log_time = 0, last_log_time = 0;  // receive times [ns]
};
std::vector<BagTopicSummary> listRos2Topics(const std::string& bag);

// One geometry_msgs/TransformStamped of a tf2_msgs/msg/TFMessage: the pose of `child` in
// `parent` (T_parent_child), as stored (the quaternion is not normalised).
struct BagTransform {
  std::string topic;                                             // "/tf" or "/tf_static"
  sod_time_ns stamp = 0;                                         // header.stamp [ns]
  sod_time_ns log_time = 0;                                      // receive time of the message [ns]
  std::string parent, child;                                     // header.frame_id, child_frame_id
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();         // p_parent_child [m]
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // q_parent_child
};

// The pose of geometry_msgs/msg/PoseStamped, geometry_msgs/msg/PoseWithCovarianceStamped or
// nav_msgs/msg/Odometry (T_frame_child; child is child_frame_id for Odometry, else empty).
struct BagPose {
  sod_time_ns stamp = 0, log_time = 0;  // header.stamp, receive time [ns]
  std::string frame, child;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // as stored
};

struct BagTopicMessage {
  std::string topic, type;
  sod_time_ns log_time = 0;
  std::vector<BagTransform> transforms;  // tf2_msgs/msg/TFMessage
  bool has_pose = false;                 // PoseStamped, PoseWithCovarianceStamped, Odometry
  BagPose pose;
};

// Every message of `topics` in log-time order (split by split), decoded for the types above
// (others come with topic, type and log time only). `fn` returns false to stop early.
void forEachRos2Message(const std::string& bag, const std::vector<std::string>& topics,
                        const std::function<bool(const BagTopicMessage&)>& fn);

// The poses of a PoseStamped / PoseWithCovarianceStamped / Odometry topic, in log-time order.
std::vector<BagPose> readRos2Poses(const std::string& bag, const std::string& topic);

// Every transform of these TFMessage topics (default /tf and /tf_static; a topic the bag does
// not have is skipped, but at least one must be there), in log-time order.
std::vector<BagTransform> readRos2Transforms(const std::string& bag,
                                             const std::vector<std::string>& topics = {
                                                 "/tf", "/tf_static"});

// The ROS 2 forms of readPoseTrajectory / readTransforms of core/io/rosbag_source.h, through the
// same conversions (rosmsg::fromPoseStamped, fromPoseWithCovarianceStamped, fromOdometryPose,
// fromTfMessage), so a trajectory reads the same from either bag kind:
// the poses of a PoseStamped / PoseWithCovarianceStamped / Odometry topic (header.stamp, the
// pose, quaternion normalised), and every transform of a TFMessage topic, in log-time order.
std::vector<StampedPose> readPoseTrajectory(const std::string& bag, const std::string& topic);
std::vector<StampedTransform> readTransforms(const std::string& bag, const std::string& topic);

}  // namespace superodom::ros2
