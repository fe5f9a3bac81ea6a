#include "core/dds/ros2_convert.h"

#include <algorithm>
#include <cstring>

namespace superodom::dds {
namespace {

// --- inputs: DDS -> ROS 1 --------------------------------------------------------------------
std::string str(const char* s) { return s ? std::string(s) : std::string(); }

void header(const std_msgs_msg_dds__Header_& in, std_msgs::Header& out) {
  out.seq = 0;
  // ROS 1 time is unsigned: a negative ROS 2 stamp (before 1970) clamps to 0, which the
  // sources' time checks then reject as "no stamp".
  out.stamp.sec = in.stamp.sec < 0 ? 0u : static_cast<uint32_t>(in.stamp.sec);
  out.stamp.nsec = in.stamp.sec < 0 ? 0u : in.stamp.nanosec;
  out.frame_id = str(in.frame_id);
}
void vec(const geometry_msgs_msg_dds__Vector3_& in, geometry_msgs::Vector3& out) {
  out.x = in.x, out.y = in.y, out.z = in.z;
}
void quat(const geometry_msgs_msg_dds__Quaternion_& in, geometry_msgs::Quaternion& out) {
  out.x = in.x, out.y = in.y, out.z = in.z, out.w = in.w;
}
void pose(const geometry_msgs_msg_dds__Pose_& in, geometry_msgs::Pose& out) {
  out.position.x = in.position.x, out.position.y = in.position.y, out.position.z = in.position.z;
  quat(in.orientation, out.orientation);
}
void twist(const geometry_msgs_msg_dds__Twist_& in, geometry_msgs::Twist& out) {
  vec(in.linear, out.linear);
  vec(in.angular, out.angular);
}
template <size_t N, class A>
void array(const double (&in)[N], A& out) {
  std::copy(in, in + N, out.begin());
}
void bytes(const dds_sequence_octet& in, std::vector<uint8_t>& out) {
  out.assign(in._buffer, in._buffer + in._length);
}

// --- outputs: ROS 1 -> DDS views ---------------------------------------------------------------
char* cstr(const std::string& s) { return const_cast<char*>(s.c_str()); }

void header(const std_msgs::Header& in, std_msgs_msg_dds__Header_& out) {
  out.stamp.sec = static_cast<int32_t>(in.stamp.sec);
  out.stamp.nanosec = in.stamp.nsec;
  out.frame_id = cstr(in.frame_id);
}
void vec(const geometry_msgs::Vector3& in, geometry_msgs_msg_dds__Vector3_& out) {
  out.x = in.x, out.y = in.y, out.z = in.z;
}
void quat(const geometry_msgs::Quaternion& in, geometry_msgs_msg_dds__Quaternion_& out) {
  out.x = in.x, out.y = in.y, out.z = in.z, out.w = in.w;
}
void pose(const geometry_msgs::Pose& in, geometry_msgs_msg_dds__Pose_& out) {
  out.position.x = in.position.x, out.position.y = in.position.y, out.position.z = in.position.z;
  quat(in.orientation, out.orientation);
}
template <class A, size_t N>
void array(const A& in, double (&out)[N]) {
  std::copy(in.begin(), in.begin() + N, out);
}
template <class Seq, class T>
void borrow(Seq& seq, T* data, size_t n) {
  seq._maximum = seq._length = static_cast<uint32_t>(n);
  seq._buffer = data;
  seq._release = false;  // the sample does not own the buffer
}

}  // namespace

void toRos1(const sensor_msgs_msg_dds__Imu_& in, sensor_msgs::Imu& out) {
  header(in.header, out.header);
  quat(in.orientation, out.orientation);
  array(in.orientation_covariance, out.orientation_covariance);
  vec(in.angular_velocity, out.angular_velocity);
  array(in.angular_velocity_covariance, out.angular_velocity_covariance);
  vec(in.linear_acceleration, out.linear_acceleration);
  array(in.linear_acceleration_covariance, out.linear_acceleration_covariance);
}

void toRos1(const sensor_msgs_msg_dds__PointCloud2_& in, sensor_msgs::PointCloud2& out) {
  header(in.header, out.header);
  out.height = in.height;
  out.width = in.width;
  out.fields.resize(in.fields._length);
  for (uint32_t i = 0; i < in.fields._length; ++i) {
    const auto& f = in.fields._buffer[i];
    out.fields[i].name = str(f.name);
    out.fields[i].offset = f.offset;
    out.fields[i].datatype = f.datatype;
    out.fields[i].count = f.count;
  }
  out.is_bigendian = in.is_bigendian;
  out.point_step = in.point_step;
  out.row_step = in.row_step;
  bytes(in.data, out.data);
  out.is_dense = in.is_dense;
}

void toRos1(const sensor_msgs_msg_dds__Image_& in, sensor_msgs::Image& out) {
  header(in.header, out.header);
  out.height = in.height;
  out.width = in.width;
  out.encoding = str(in.encoding);
  out.is_bigendian = in.is_bigendian;
  out.step = in.step;
  bytes(in.data, out.data);
}

void toRos1(const sensor_msgs_msg_dds__CompressedImage_& in, sensor_msgs::CompressedImage& out) {
  header(in.header, out.header);
  out.format = str(in.format);
  bytes(in.data, out.data);
}

void toRos1(const sensor_msgs_msg_dds__NavSatFix_& in, sensor_msgs::NavSatFix& out) {
  header(in.header, out.header);
  out.status.status = in.status.status;
  out.status.service = in.status.service;
  out.latitude = in.latitude;
  out.longitude = in.longitude;
  out.altitude = in.altitude;
  array(in.position_covariance, out.position_covariance);
  out.position_covariance_type = in.position_covariance_type;
}

void toRos1(const nav_msgs_msg_dds__Odometry_& in, nav_msgs::Odometry& out) {
  header(in.header, out.header);
  out.child_frame_id = str(in.child_frame_id);
  pose(in.pose.pose, out.pose.pose);
  array(in.pose.covariance, out.pose.covariance);
  twist(in.twist.twist, out.twist.twist);
  array(in.twist.covariance, out.twist.covariance);
}

void toRos1(const geometry_msgs_msg_dds__TwistStamped_& in, geometry_msgs::TwistStamped& out) {
  header(in.header, out.header);
  twist(in.twist, out.twist);
}

void toRos1(const geometry_msgs_msg_dds__PoseWithCovarianceStamped_& in,
            geometry_msgs::PoseWithCovarianceStamped& out) {
  header(in.header, out.header);
  pose(in.pose.pose, out.pose.pose);
  array(in.pose.covariance, out.pose.covariance);
}

void toRos1(const tf2_msgs_msg_dds__TFMessage_& in, tf2_msgs::TFMessage& out) {
  out.transforms.resize(in.transforms._length);
  for (uint32_t i = 0; i < in.transforms._length; ++i) {
    const auto& t = in.transforms._buffer[i];
    auto& o = out.transforms[i];
    header(t.header, o.header);
    o.child_frame_id = str(t.child_frame_id);
    vec(t.transform.translation, o.transform.translation);
    quat(t.transform.rotation, o.transform.rotation);
  }
}

ImuView::ImuView(const sensor_msgs::Imu& in) {
  header(in.header, msg_.header);
  quat(in.orientation, msg_.orientation);
  array(in.orientation_covariance, msg_.orientation_covariance);
  vec(in.angular_velocity, msg_.angular_velocity);
  array(in.angular_velocity_covariance, msg_.angular_velocity_covariance);
  vec(in.linear_acceleration, msg_.linear_acceleration);
  array(in.linear_acceleration_covariance, msg_.linear_acceleration_covariance);
}

ImageView::ImageView(const sensor_msgs::Image& in) {
  header(in.header, msg_.header);
  msg_.height = in.height;
  msg_.width = in.width;
  msg_.encoding = cstr(in.encoding);
  msg_.is_bigendian = in.is_bigendian;
  msg_.step = in.step;
  borrow(msg_.data, const_cast<uint8_t*>(in.data.data()), in.data.size());
}

NavSatFixView::NavSatFixView(const sensor_msgs::NavSatFix& in) {
  header(in.header, msg_.header);
  msg_.status.status = in.status.status;
  msg_.status.service = in.status.service;
  msg_.latitude = in.latitude;
  msg_.longitude = in.longitude;
  msg_.altitude = in.altitude;
  array(in.position_covariance, msg_.position_covariance);
  msg_.position_covariance_type = in.position_covariance_type;
}

TwistStampedView::TwistStampedView(const geometry_msgs::TwistStamped& in) {
  header(in.header, msg_.header);
  vec(in.twist.linear, msg_.twist.linear);
  vec(in.twist.angular, msg_.twist.angular);
}

OdometryView::OdometryView(const nav_msgs::Odometry& in) {
  header(in.header, msg_.header);
  msg_.child_frame_id = cstr(in.child_frame_id);
  pose(in.pose.pose, msg_.pose.pose);
  array(in.pose.covariance, msg_.pose.covariance);
  vec(in.twist.twist.linear, msg_.twist.twist.linear);
  vec(in.twist.twist.angular, msg_.twist.twist.angular);
  array(in.twist.covariance, msg_.twist.covariance);
}

TfView::TfView(const tf2_msgs::TFMessage& in) : transforms_(in.transforms.size()) {
  for (size_t i = 0; i < in.transforms.size(); ++i) {
    const auto& t = in.transforms[i];
    auto& o = transforms_[i];
    header(t.header, o.header);
    o.child_frame_id = cstr(t.child_frame_id);
    vec(t.transform.translation, o.transform.translation);
    quat(t.transform.rotation, o.transform.rotation);
  }
  borrow(msg_.transforms, transforms_.data(), transforms_.size());
}

PathView::PathView(const nav_msgs::Path& in) : poses_(in.poses.size()) {
  header(in.header, msg_.header);
  for (size_t i = 0; i < in.poses.size(); ++i) {
    header(in.poses[i].header, poses_[i].header);
    pose(in.poses[i].pose, poses_[i].pose);
  }
  borrow(msg_.poses, poses_.data(), poses_.size());
}

PointCloud2View::PointCloud2View(const sensor_msgs::PointCloud2& in) : fields_(in.fields.size()) {
  header(in.header, msg_.header);
  msg_.height = in.height;
  msg_.width = in.width;
  for (size_t i = 0; i < in.fields.size(); ++i) {
    fields_[i].name = cstr(in.fields[i].name);
    fields_[i].offset = in.fields[i].offset;
    fields_[i].datatype = in.fields[i].datatype;
    fields_[i].count = in.fields[i].count;
  }
  borrow(msg_.fields, fields_.data(), fields_.size());
  msg_.is_bigendian = in.is_bigendian;
  msg_.point_step = in.point_step;
  msg_.row_step = in.row_step;
  borrow(msg_.data, const_cast<uint8_t*>(in.data.data()), in.data.size());
  msg_.is_dense = in.is_dense;
}

DiagnosticArrayView::DiagnosticArrayView(const diagnostic_msgs::DiagnosticArray& in)
    : values_(in.status.size()), status_(in.status.size()) {
  header(in.header, msg_.header);
  for (size_t i = 0; i < in.status.size(); ++i) {
    const auto& s = in.status[i];
    auto& o = status_[i];
    o.level = static_cast<uint8_t>(s.level);
    o.name = cstr(s.name);
    o.message = cstr(s.message);
    o.hardware_id = cstr(s.hardware_id);
    values_[i].resize(s.values.size());
    for (size_t k = 0; k < s.values.size(); ++k) {
      values_[i][k].key = cstr(s.values[k].key);
      values_[i][k].value = cstr(s.values[k].value);
    }
    borrow(o.values, values_[i].data(), values_[i].size());
  }
  borrow(msg_.status, status_.data(), status_.size());
}

}  // namespace superodom::dds
