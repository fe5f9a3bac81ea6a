// ROS 2 DDS samples (idl/*.idl, compiled by idlc) to and from the ROS 1 message structs that
// core/io/ros_message_convert.h turns into measurements and that the live node fills for its
// outputs. The two generations' messages have the same fields for every type used here except
// the header (ROS 1's seq is not on a ROS 2 wire; builtin_interfaces/Time has sec/nanosec).
//
// Inputs are copied (toRos1). Outputs are *views* (Ros2View classes): the DDS sample borrows the
// ROS 1 message's strings and buffers, so the view must not outlive the message, and is only
// read by Writer::write (which serialises at once).
#pragma once

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TwistStamped.h>
#include <nav_msgs/Odometry.h>
#include <nav_msgs/Path.h>
#include <sensor_msgs/CompressedImage.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_msgs/TFMessage.h>

#include <vector>

#include "diagnostic_msgs.h"
#include "geometry_msgs.h"
#include "nav_msgs.h"
#include "sensor_msgs.h"
#include "tf2_msgs.h"

namespace superodom::dds {

void toRos1(const sensor_msgs_msg_dds__Imu_& in, sensor_msgs::Imu& out);
void toRos1(const sensor_msgs_msg_dds__PointCloud2_& in, sensor_msgs::PointCloud2& out);
void toRos1(const sensor_msgs_msg_dds__Image_& in, sensor_msgs::Image& out);
void toRos1(const sensor_msgs_msg_dds__CompressedImage_& in, sensor_msgs::CompressedImage& out);
void toRos1(const sensor_msgs_msg_dds__NavSatFix_& in, sensor_msgs::NavSatFix& out);
void toRos1(const nav_msgs_msg_dds__Odometry_& in, nav_msgs::Odometry& out);
void toRos1(const geometry_msgs_msg_dds__TwistStamped_& in, geometry_msgs::TwistStamped& out);
void toRos1(const geometry_msgs_msg_dds__PoseWithCovarianceStamped_& in,
            geometry_msgs::PoseWithCovarianceStamped& out);
void toRos1(const tf2_msgs_msg_dds__TFMessage_& in, tf2_msgs::TFMessage& out);

// Views of the input types too: what a ROS 2 publisher of sensor data (a driver, the tests' bag
// player) sends.
class ImuView {
 public:
  explicit ImuView(const sensor_msgs::Imu& in);
  const sensor_msgs_msg_dds__Imu_* sample() const { return &msg_; }

 private:
  sensor_msgs_msg_dds__Imu_ msg_{};
};

class ImageView {
 public:
  explicit ImageView(const sensor_msgs::Image& in);
  const sensor_msgs_msg_dds__Image_* sample() const { return &msg_; }

 private:
  sensor_msgs_msg_dds__Image_ msg_{};
};

class NavSatFixView {
 public:
  explicit NavSatFixView(const sensor_msgs::NavSatFix& in);
  const sensor_msgs_msg_dds__NavSatFix_* sample() const { return &msg_; }

 private:
  sensor_msgs_msg_dds__NavSatFix_ msg_{};
};

class TwistStampedView {
 public:
  explicit TwistStampedView(const geometry_msgs::TwistStamped& in);
  const geometry_msgs_msg_dds__TwistStamped_* sample() const { return &msg_; }

 private:
  geometry_msgs_msg_dds__TwistStamped_ msg_{};
};

class OdometryView {
 public:
  explicit OdometryView(const nav_msgs::Odometry& in);
  const nav_msgs_msg_dds__Odometry_* sample() const { return &msg_; }

 private:
  nav_msgs_msg_dds__Odometry_ msg_{};
};

class TfView {
 public:
  explicit TfView(const tf2_msgs::TFMessage& in);
  const tf2_msgs_msg_dds__TFMessage_* sample() const { return &msg_; }

 private:
  std::vector<geometry_msgs_msg_dds__TransformStamped_> transforms_;
  tf2_msgs_msg_dds__TFMessage_ msg_{};
};

class PathView {
 public:
  explicit PathView(const nav_msgs::Path& in);
  const nav_msgs_msg_dds__Path_* sample() const { return &msg_; }

 private:
  std::vector<geometry_msgs_msg_dds__PoseStamped_> poses_;
  nav_msgs_msg_dds__Path_ msg_{};
};

class PointCloud2View {
 public:
  explicit PointCloud2View(const sensor_msgs::PointCloud2& in);
  const sensor_msgs_msg_dds__PointCloud2_* sample() const { return &msg_; }

 private:
  std::vector<sensor_msgs_msg_dds__PointField_> fields_;
  sensor_msgs_msg_dds__PointCloud2_ msg_{};
};

class DiagnosticArrayView {
 public:
  explicit DiagnosticArrayView(const diagnostic_msgs::DiagnosticArray& in);
  const diagnostic_msgs_msg_dds__DiagnosticArray_* sample() const { return &msg_; }

 private:
  std::vector<std::vector<diagnostic_msgs_msg_dds__KeyValue_>> values_;
  std::vector<diagnostic_msgs_msg_dds__DiagnosticStatus_> status_;
  diagnostic_msgs_msg_dds__DiagnosticArray_ msg_{};
};

}  // namespace superodom::dds
