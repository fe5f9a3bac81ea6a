#include "core/io/rosbag_writer.h"

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <sensor_msgs/PointCloud2.h>

#include <cstdio>
#include <cstring>

#include "core/io/atomic_file.h"

namespace superodom {

struct RosbagWriter::Impl {
  rosbag::Bag bag;
  std::string path, temp;
  bool open = false;
  sod_time_ns record_t = 0;  // 0: record at the stamp

  ros::Time stamp(sod_time_ns t) const {
    if (t <= 0) {
      throw BagWriteError(path + ": ROS time must be > 0 ns, got " + std::to_string(t));
    }
    ros::Time rt;
    rt.fromNSec(static_cast<uint64_t>(t));
    return rt;
  }
  template <typename Msg>
  void write(const std::string& topic, sod_time_ns t, const Msg& msg) {
    if (!open) throw BagWriteError("RosbagWriter: write to " + topic + " without an open bag");
    try {
      bag.write(topic, stamp(record_t > 0 ? record_t : t), msg);
    } catch (const BagWriteError&) {
      throw;
    } catch (const std::exception& e) {
      throw BagWriteError(path + ": writing " + topic + " failed: " + e.what());
    }
  }
  std_msgs::Header header(const std::string& frame, sod_time_ns t) const {
    std_msgs::Header h;
    h.stamp = stamp(t);
    h.frame_id = frame;
    return h;
  }
  void abandon() noexcept {
    if (!open) return;
    try {
      bag.close();
    } catch (...) {
    }
    std::remove(temp.c_str());
    unregisterTempFile(temp);
    open = false;
  }
};

RosbagWriter::RosbagWriter() : impl_(std::make_unique<Impl>()) {}
RosbagWriter::RosbagWriter(const std::string& path) : RosbagWriter() { open(path); }
RosbagWriter::~RosbagWriter() { impl_->abandon(); }

bool RosbagWriter::isOpen() const { return impl_->open; }

void RosbagWriter::open(const std::string& path) {
  if (impl_->open) throw BagWriteError("RosbagWriter: '" + impl_->path + "' is still open");
  impl_->path = path;
  impl_->temp = atomicTempPath(path);
  removeDeadTempFiles(path);
  registerTempFile(impl_->temp);  // removed if a signal ends the process
  try {
    impl_->bag.open(impl_->temp, rosbag::bagmode::Write);
  } catch (const std::exception& e) {
    std::remove(impl_->temp.c_str());
    unregisterTempFile(impl_->temp);
    throw BagWriteError(path + ": cannot create bag: " + e.what());
  }
  impl_->open = true;
}

void RosbagWriter::close() {
  if (!impl_->open) throw BagWriteError("RosbagWriter: close without an open bag");
  try {
    impl_->bag.close();
  } catch (const std::exception& e) {
    impl_->abandon();
    throw BagWriteError(impl_->path + ": closing bag failed: " + e.what());
  }
  impl_->open = false;
  try {
    commitTempFile(impl_->temp, impl_->path);
  } catch (const FileWriteError& e) {
    throw BagWriteError(e.what());
  }
}

void RosbagWriter::writeImu(const std::string& topic, const std::string& frame, const ImuData& imu,
                            sod_time_ns t) {
  sensor_msgs::Imu msg;
  msg.header = impl_->header(frame, t);
  msg.orientation.w = 1.0;
  msg.orientation_covariance[0] = -1.0;  // orientation not provided
  msg.angular_velocity.x = imu.gyro[0];
  msg.angular_velocity.y = imu.gyro[1];
  msg.angular_velocity.z = imu.gyro[2];
  msg.linear_acceleration.x = imu.acc[0];
  msg.linear_acceleration.y = imu.acc[1];
  msg.linear_acceleration.z = imu.acc[2];
  impl_->write(topic, t, msg);
}

void RosbagWriter::writePointCloud(const std::string& topic, const std::string& frame,
                                   const PointCloudData& cloud, sod_time_ns t) {
  const size_t n = cloud.size();
  if ((!cloud.intensity.empty() && cloud.intensity.size() != n) ||
      (!cloud.ring.empty() && cloud.ring.size() != n) ||
      (!cloud.time_offset.empty() && cloud.time_offset.size() != n)) {
    throw BagWriteError(impl_->path + ": point cloud arrays on " + topic + " differ in length");
  }
  sensor_msgs::PointCloud2 msg;
  msg.header = impl_->header(frame, t);
  const struct {
    const char* name;
    uint32_t offset;
    uint8_t type;
  } layout[] = {{"x", 0, sensor_msgs::PointField::FLOAT32},
                {"y", 4, sensor_msgs::PointField::FLOAT32},
                {"z", 8, sensor_msgs::PointField::FLOAT32},
                {"intensity", 16, sensor_msgs::PointField::FLOAT32},
                {"ring", 20, sensor_msgs::PointField::UINT16},
                {"time", 24, sensor_msgs::PointField::FLOAT32}};
  for (const auto& l : layout) {
    sensor_msgs::PointField f;
    f.name = l.name;
    f.offset = l.offset;
    f.datatype = l.type;
    f.count = 1;
    msg.fields.push_back(f);
  }
  msg.height = 1;
  msg.width = static_cast<uint32_t>(n);
  msg.point_step = 32;
  msg.row_step = msg.point_step * msg.width;
  msg.is_bigendian = false;
  msg.is_dense = true;
  msg.data.assign(static_cast<size_t>(msg.row_step), 0);
  for (size_t i = 0; i < n; ++i) {
    uint8_t* p = msg.data.data() + i * msg.point_step;
    std::memcpy(p, &cloud.xyz[3 * i], 12);
    const float inten = cloud.intensity.empty() ? 0.0f : cloud.intensity[i];
    const uint16_t ring = cloud.ring.empty() ? 0 : cloud.ring[i];
    const float time =
        cloud.time_offset.empty() ? 0.0f : static_cast<float>(cloud.time_offset[i] * 1e-9);
    std::memcpy(p + 16, &inten, 4);
    std::memcpy(p + 20, &ring, 2);
    std::memcpy(p + 24, &time, 4);
  }
  impl_->write(topic, t, msg);
}

void RosbagWriter::writeImage(const std::string& topic, const ImageData& image, sod_time_ns t,
                              const std::string& frame) {
  static const char* kNames[] = {"mono8", "bgr8", "rgb8", "mono16"};
  static const uint32_t kBpp[] = {1, 3, 3, 2};
  const int e = static_cast<int>(image.encoding);
  if (e < 0 || e > 3) throw BagWriteError(impl_->path + ": unknown image encoding on " + topic);
  if (image.stride < image.width * kBpp[e] ||
      image.data.size() < static_cast<size_t>(image.stride) * image.height) {
    throw BagWriteError(impl_->path + ": image on " + topic + " has too little data for " +
                        std::to_string(image.width) + "x" + std::to_string(image.height));
  }
  sensor_msgs::Image msg;
  msg.header = impl_->header(frame, t);
  msg.width = image.width;
  msg.height = image.height;
  msg.step = image.stride;
  msg.encoding = kNames[e];
  msg.is_bigendian = 0;
  msg.data.assign(image.data.begin(),
                  image.data.begin() + static_cast<size_t>(image.stride) * image.height);
  impl_->write(topic, t, msg);
}

void RosbagWriter::writeNavSatFix(const std::string& topic, const std::string& frame,
                                  const GnssData& fix, sod_time_ns t) {
  sensor_msgs::NavSatFix msg;
  msg.header = impl_->header(frame, t);
  msg.status.status = static_cast<int8_t>(fix.status);
  msg.status.service = sensor_msgs::NavSatStatus::SERVICE_GPS;
  msg.latitude = fix.latitude_deg;
  msg.longitude = fix.longitude_deg;
  msg.altitude = fix.altitude_m;
  std::copy(fix.position_covariance, fix.position_covariance + 9, msg.position_covariance.begin());
  msg.position_covariance_type = static_cast<uint8_t>(fix.covariance_type);
  impl_->write(topic, t, msg);
}

void RosbagWriter::writeOdometry(const std::string& topic, const std::string& frame,
                                 const std::string& child, const Eigen::Vector3d& p,
                                 const Eigen::Quaterniond& q, const Eigen::Vector3d& v,
                                 const Eigen::Vector3d& omega,
                                 const std::array<double, 36>& covariance, sod_time_ns t) {
  nav_msgs::Odometry msg;
  msg.header = impl_->header(frame, t);
  msg.child_frame_id = child;
  msg.pose.pose.position.x = p.x();
  msg.pose.pose.position.y = p.y();
  msg.pose.pose.position.z = p.z();
  const Eigen::Quaterniond qn = q.normalized();
  msg.pose.pose.orientation.x = qn.x();
  msg.pose.pose.orientation.y = qn.y();
  msg.pose.pose.orientation.z = qn.z();
  msg.pose.pose.orientation.w = qn.w();
  msg.twist.twist.linear.x = v.x();
  msg.twist.twist.linear.y = v.y();
  msg.twist.twist.linear.z = v.z();
  msg.twist.twist.angular.x = omega.x();
  msg.twist.twist.angular.y = omega.y();
  msg.twist.twist.angular.z = omega.z();
  std::copy(covariance.begin(), covariance.end(), msg.twist.covariance.begin());
  std::copy(covariance.begin(), covariance.end(), msg.pose.covariance.begin());
  impl_->write(topic, t, msg);
}

void RosbagWriter::writePoseStamped(const std::string& topic, const std::string& frame,
                                    const Eigen::Vector3d& p, const Eigen::Quaterniond& q,
                                    sod_time_ns t) {
  geometry_msgs::PoseStamped msg;
  msg.header = impl_->header(frame, t);
  msg.pose.position.x = p.x();
  msg.pose.position.y = p.y();
  msg.pose.position.z = p.z();
  const Eigen::Quaterniond qn = q.normalized();
  msg.pose.orientation.x = qn.x();
  msg.pose.orientation.y = qn.y();
  msg.pose.orientation.z = qn.z();
  msg.pose.orientation.w = qn.w();
  impl_->write(topic, t, msg);
}

void RosbagWriter::setRecordTime(sod_time_ns t) { impl_->record_t = t; }

}  // namespace superodom
