// ROS1 bag (format 2.0) input through Debian's rosbag_storage. Supported message types and what
// they become:
//   sensor_msgs/Imu          -> IMU (angular_velocity, linear_acceleration)
//   sensor_msgs/PointCloud2  -> point cloud (see point_cloud_decode.h for the layouts)
//   sensor_msgs/Image        -> image (mono8, bgr8, rgb8, mono16/16UC1, 8UC1; passed through)
//   sensor_msgs/CompressedImage -> image decoded from JPEG/PNG (mono8, mono16 or bgr8)
//   sensor_msgs/NavSatFix    -> GNSS fix
//   nav_msgs/Odometry        -> wheel body twist (twist in child_frame_id) with its covariance
//   geometry_msgs/TwistStamped -> wheel body twist, covariance unknown (zero)
//   anything else            -> generic payload (serialised bytes, stamped with the bag time)
// Time is header.stamp (the bag's receive time only for generic payloads). The ROS headers stay
// inside the .cpp files; the conversions are core/io/ros_message_convert.h, shared with the live
// node.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/io/source.h"
#include "core/io/trajectory_io.h"

namespace superodom {

std::unique_ptr<Source> makeRosbagSource(const SourceConfig& cfg,
                                         const std::map<std::string, double>& offsets_s);

struct BagTopicInfo {
  std::string topic;
  std::string datatype;
  uint64_t messages = 0;
};
// Topics of a bag with their types and message counts. Throws SourceError.
std::vector<BagTopicInfo> listBagTopics(const std::string& bag);

// Walks the record structure of a bag (magic, record and field lengths, the bag header's index
// position, chunk infos, index entries pointing into uncompressed chunks) without decoding
// messages, so that corrupt or truncated files are refused with the byte offset of the first
// inconsistency before rosbag_storage reads them. Throws SourceError.
void validateBagStructure(const std::string& bag);

// geometry_msgs/PoseStamped messages of `topic` as a trajectory (header.stamp, pose). Throws
// SourceError (missing topic, wrong type, corrupt bag).
std::vector<StampedPose> readGroundTruth(const std::string& bag, const std::string& topic);

// The poses of a geometry_msgs/PoseStamped, geometry_msgs/PoseWithCovarianceStamped or
// nav_msgs/Odometry topic as a trajectory (header.stamp, pose), in bag order. Throws SourceError
// (missing topic, another type, a message with a non-finite or zero-norm pose, corrupt bag).
std::vector<StampedPose> readPoseTrajectory(const std::string& bag, const std::string& topic);
// Every transform of the tf2_msgs/TFMessage (or tf/tfMessage) messages of `topic`, in bag
// order. Throws SourceError as readPoseTrajectory.
std::vector<StampedTransform> readTransforms(const std::string& bag, const std::string& topic);

struct StampedGnssFix {
  sod_time_ns t = 0;  // header.stamp [ns]
  GnssData fix;
};
// sensor_msgs/NavSatFix messages of `topic`, in bag order. Throws SourceError.
std::vector<StampedGnssFix> readNavSatFixes(const std::string& bag, const std::string& topic);

}  // namespace superodom
