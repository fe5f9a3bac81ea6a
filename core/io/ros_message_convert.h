// ROS 1 message -> Measurement conversions, shared by the bag source (core/io/rosbag_source.cpp)
// and the live node (core/ros1/), so that a message means the same thing recorded or live.
// This header includes the ROS message headers: only code that links them includes it.
//   sensor_msgs/Imu               -> IMU (angular_velocity, linear_acceleration)
//   sensor_msgs/PointCloud2       -> point cloud (point_cloud_decode.h for the field layouts)
//   sensor_msgs/Image             -> image (mono8/8UC1, bgr8/8UC3, rgb8, mono16/16UC1)
//   sensor_msgs/CompressedImage   -> image decoded by OpenCV (JPEG, PNG): one channel mono8 or
//                                    mono16, three bgr8 (alpha dropped)
//   sensor_msgs/NavSatFix         -> GNSS fix
//   nav_msgs/Odometry             -> wheel body twist (twist in child_frame_id), its covariance
//   geometry_msgs/TwistStamped    -> wheel body twist without covariance (all zero: unknown)
// and, for trajectories (superodom eval), the pose of
//   geometry_msgs/PoseStamped, geometry_msgs/PoseWithCovarianceStamped, nav_msgs/Odometry
//   tf2_msgs/TFMessage            -> its transforms (T_parent_child)
// Time is header.stamp [ns] on the sensor's clock (the caller applies the time offset).
#pragma once

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TwistStamped.h>
#include <nav_msgs/Odometry.h>
#include <sensor_msgs/CompressedImage.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_msgs/TFMessage.h>

#include <string>

#include "core/io/measurement.h"
#include "core/io/point_cloud_decode.h"
#include "core/io/trajectory_io.h"

namespace superodom::rosmsg {

inline sod_time_ns stampNs(const ros::Time& t) { return static_cast<sod_time_ns>(t.toNSec()); }

// Each fills kind, t and the payload of `out` (not its sensor name) and returns false with the
// reason in `why` for a message that cannot be used.
bool fromImu(const sensor_msgs::Imu& msg, Measurement& out, std::string& why);

// The fields of a sensor_msgs/Image that fromImage reads, over bytes held elsewhere: the ROS 2
// reader decodes CDR into this (and into PointCloud2View) without copying the payload first.
struct ImageView {
  sod_time_ns stamp = 0;  // header.stamp [ns]
  uint32_t height = 0, width = 0, step = 0;
  std::string encoding;
  bool is_bigendian = false;
  const uint8_t* data = nullptr;
  size_t size = 0;
};
bool fromImage(const ImageView& msg, Measurement& out, std::string& why);
bool fromPointCloud2(const PointCloud2View& msg, Measurement& out, std::string& why);
bool fromPointCloud2(const sensor_msgs::PointCloud2& msg, Measurement& out, std::string& why);
bool fromImage(const sensor_msgs::Image& msg, Measurement& out, std::string& why);
bool fromCompressedImage(const sensor_msgs::CompressedImage& msg, Measurement& out,
                         std::string& why);
bool fromNavSatFix(const sensor_msgs::NavSatFix& msg, Measurement& out, std::string& why);
bool fromOdometry(const nav_msgs::Odometry& msg, Measurement& out, std::string& why);
bool fromTwistStamped(const geometry_msgs::TwistStamped& msg, Measurement& out, std::string& why);

// Poses: header.stamp and the pose (for Odometry pose.pose, in header.frame_id), the quaternion
// normalised. False with the reason for a non-finite value or a quaternion of norm < 1e-9.
bool fromPoseStamped(const geometry_msgs::PoseStamped& msg, StampedPose& out, std::string& why);
bool fromPoseWithCovarianceStamped(const geometry_msgs::PoseWithCovarianceStamped& msg,
                                   StampedPose& out, std::string& why);
bool fromOdometryPose(const nav_msgs::Odometry& msg, StampedPose& out, std::string& why);
// Appends every transform of `msg` to `out`; false (nothing appended) with the reason when one is
// unusable as fromPoseStamped would refuse it, or has an empty frame id.
bool fromTfMessage(const tf2_msgs::TFMessage& msg, std::vector<StampedTransform>& out,
                   std::string& why);

}  // namespace superodom::rosmsg
