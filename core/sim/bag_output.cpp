#include "core/sim/bag_output.h"

#include "core/io/atomic_file.h"

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <sensor_msgs/PointCloud2.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "core/io/livox_ros1_msg.h"
#include "core/ros2/rosbag2_writer.h"

namespace superodom::sim {
namespace {

ros::Time rosTime(sod_time_ns t) {
  ros::Time r;
  r.fromNSec(static_cast<uint64_t>(t));
  return r;
}

std_msgs::Header header(sod_time_ns t, const std::string& frame, uint32_t seq) {
  std_msgs::Header h;
  h.seq = seq;
  h.stamp = rosTime(t);
  h.frame_id = frame;
  return h;
}

sensor_msgs::PointField field(const std::string& name, uint32_t offset, uint8_t type) {
  sensor_msgs::PointField f;
  f.name = name;
  f.offset = offset;
  f.datatype = type;
  f.count = 1;
  return f;
}

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

BagFormat resolveBagFormat(const std::string& out, const std::string& format,
                           const std::string& compression, double split_duration_s) {
  BagFormat f;
  const bool mcap_name = endsWith(out, ".mcap"), db3_name = endsWith(out, ".db3");
  f.kind = !format.empty() ? format : mcap_name ? "mcap" : db3_name ? "db3" : "bag";
  if (f.kind != "bag" && f.kind != "mcap" && f.kind != "db3") {
    throw std::invalid_argument("--format '" + f.kind + "' is not bag, mcap or db3");
  }
  if ((f.kind == "bag" && (mcap_name || db3_name)) || (f.kind == "mcap" && db3_name) ||
      (f.kind == "db3" && mcap_name)) {
    throw std::invalid_argument("--format " + f.kind + " does not write '" + out + "'");
  }
  f.directory = (f.kind == "mcap" && !mcap_name) || (f.kind == "db3" && !db3_name);
  f.compression = compression.empty() ? "none" : compression;
  ros2::Compression c;
  if (!ros2::parseCompression(f.compression, c)) {
    throw std::invalid_argument("--compression '" + f.compression + "' is not zstd, lz4 or none");
  }
  if (f.kind != "mcap" && !compression.empty() && f.compression != "none") {
    throw std::invalid_argument("--compression applies to --format mcap only");
  }
  if (!(split_duration_s >= 0.0)) throw std::invalid_argument("--split-duration must be >= 0");
  if (split_duration_s > 0.0 && !f.directory) {
    throw std::invalid_argument(
        "--split-duration needs a bag directory (--out without .mcap or "
        ".db3)");
  }
  f.split_duration_s = split_duration_s;
  return f;
}

namespace {

// One writer call for both bag kinds: ROS 1 keeps seq in the header, ROS 2 has none.
struct Writer {
  rosbag::Bag* ros1 = nullptr;
  ros2::Rosbag2Writer* ros2 = nullptr;
  template <typename Msg>
  void write(const std::string& topic, const ros::Time& rec, const Msg& msg) {
    if (ros1) {
      ros1->write(topic, rec, msg);
    } else {
      ros2->write(topic, static_cast<int64_t>(rec.toNSec()), msg);
    }
  }
};

}  // namespace

struct BagSink::Impl {
  std::string path, tmp;
  rosbag::Bag bag;
  std::unique_ptr<ros2::Rosbag2Writer> bag2;
  bool open = false;
  uint32_t seq[6] = {0, 0, 0, 0, 0, 0};
  std::string lidar_frame = "velodyne";
  bool ouster_layout = false;
  // A Livox LiDAR (cloud_layout "livox"): its driver's topics, the IMU being the LiDAR's own.
  bool livox = false;
  std::string imu_topic = topicFor("imu"), imu_frame = "imu", lidar_topic = topicFor("lidar");
  Writer writer() { return bag2 ? Writer{nullptr, bag2.get()} : Writer{&bag, nullptr}; }
};

void BagSink::onStart(const SimulationInfo& info) {
  impl_->lidar_frame = info.rig.lidar.frame_id;
  impl_->ouster_layout = info.rig.lidar.cloud_layout == "ouster";
  impl_->livox = info.rig.lidar.cloud_layout == "livox";
  if (impl_->livox) {
    // livox_ros_driver2's defaults: both on frame livox_frame.
    impl_->imu_topic = "/livox/imu";
    impl_->imu_frame = impl_->lidar_frame;
    impl_->lidar_topic = "/livox/lidar";
  }
}

BagSink::BagSink(const std::string& path, const BagFormat& format)
    : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  if (format.kind != "bag") {
    ros2::Rosbag2WriteOptions o;
    o.storage = format.kind == "mcap" ? "mcap" : "sqlite3";
    ros2::parseCompression(format.compression, o.compression);
    o.directory = format.directory;
    o.split_duration_s = format.split_duration_s;
    try {
      impl_->bag2 = std::make_unique<ros2::Rosbag2Writer>(path, o);
    } catch (const std::exception& e) {
      throw std::runtime_error("cannot create bag '" + path + "': " + e.what());
    }
    impl_->open = true;
    return;
  }
  impl_->tmp = atomicTempPath(path);
  removeDeadTempFiles(path);     // what a simulator killed while writing `path` left
  registerTempFile(impl_->tmp);  // removed if a signal ends the process
  try {
    impl_->bag.open(impl_->tmp, rosbag::bagmode::Write);
  } catch (const std::exception& e) {
    std::remove(impl_->tmp.c_str());
    unregisterTempFile(impl_->tmp);
    throw std::runtime_error("cannot create bag '" + path + "': " + e.what());
  }
  impl_->open = true;
}

BagSink::~BagSink() {
  if (impl_ && impl_->open && !impl_->bag2) {
    try {
      impl_->bag.close();
    } catch (...) {
    }
    std::remove(impl_->tmp.c_str());
    unregisterTempFile(impl_->tmp);
  }
  // A ROS 2 writer destroyed without close() removes its own temporaries.
}

void BagSink::onMeasurement(const Measurement& m, sod_time_ns arrival) {
  Writer bag = impl_->writer();
  const ros::Time rec = rosTime(arrival);
  switch (m.kind) {
    case SOD_MEAS_IMU: {
      sensor_msgs::Imu msg;
      msg.header = header(m.t, impl_->imu_frame, impl_->seq[0]++);
      msg.orientation_covariance[0] = -1.0;  // no orientation estimate
      msg.angular_velocity.x = m.imu.gyro[0];
      msg.angular_velocity.y = m.imu.gyro[1];
      msg.angular_velocity.z = m.imu.gyro[2];
      msg.linear_acceleration.x = m.imu.acc[0];
      msg.linear_acceleration.y = m.imu.acc[1];
      msg.linear_acceleration.z = m.imu.acc[2];
      bag.write(impl_->imu_topic, rec, msg);
      break;
    }
    case SOD_MEAS_POINT_CLOUD: {
      if (impl_->livox) {
        // livox_ros_driver2/CustomMsg: timebase = the stamp (the first point), offset_time [ns]
        // after it, line = the laser, reflectivity = the intensity, tag 0 (a normal return).
        const uint32_t seq = impl_->seq[1]++;
        LivoxCustomMsg lm;
        lm.stamp = m.t;
        lm.frame_id = impl_->lidar_frame;
        lm.timebase = static_cast<uint64_t>(m.t);
        const size_t n = m.cloud.size();
        lm.point_num = static_cast<uint32_t>(n);
        lm.points.resize(n);
        for (size_t i = 0; i < n; ++i) {
          LivoxCustomPoint& p = lm.points[i];
          p.offset_time = static_cast<uint32_t>(m.cloud.time_offset[i]);
          p.x = m.cloud.xyz[3 * i];
          p.y = m.cloud.xyz[3 * i + 1];
          p.z = m.cloud.xyz[3 * i + 2];
          p.reflectivity = static_cast<uint8_t>(std::clamp(m.cloud.intensity[i], 0.0f, 255.0f));
          p.line = static_cast<uint8_t>(m.cloud.ring[i]);
        }
        if (bag.ros1) {
          bag.ros1->write(impl_->lidar_topic, rec, livox_ros_driver2::CustomMsg(toRos1(lm, seq)));
        } else {
          bag.ros2->write(impl_->lidar_topic, static_cast<int64_t>(rec.toNSec()), lm);
        }
        break;
      }
      sensor_msgs::PointCloud2 msg;
      msg.header = header(m.t, impl_->lidar_frame, impl_->seq[1]++);
      const uint32_t n = static_cast<uint32_t>(m.cloud.size());
      msg.height = 1;
      msg.width = n;
      msg.is_bigendian = false;
      msg.is_dense = true;
      if (!impl_->ouster_layout) {
        // The velodyne_pointcloud PointXYZIRT layout: x, y, z float32 (0/4/8, padded to 16),
        // intensity float32 (16), ring uint16 (20), time float32 [s since the stamp] (24); 32 B.
        msg.fields = {field("x", 0, sensor_msgs::PointField::FLOAT32),
                      field("y", 4, sensor_msgs::PointField::FLOAT32),
                      field("z", 8, sensor_msgs::PointField::FLOAT32),
                      field("intensity", 16, sensor_msgs::PointField::FLOAT32),
                      field("ring", 20, sensor_msgs::PointField::UINT16),
                      field("time", 24, sensor_msgs::PointField::FLOAT32)};
        msg.point_step = 32;
      } else {
        // ouster_ros's point layout: x, y, z float32 (0/4/8, padded to 16), intensity float32
        // (16), t uint32 [ns since the stamp] (20), reflectivity uint16 (24), ring uint16 (26),
        // ambient uint16 (28), range uint32 [mm] (32); 48 bytes.
        msg.fields = {field("x", 0, sensor_msgs::PointField::FLOAT32),
                      field("y", 4, sensor_msgs::PointField::FLOAT32),
                      field("z", 8, sensor_msgs::PointField::FLOAT32),
                      field("intensity", 16, sensor_msgs::PointField::FLOAT32),
                      field("t", 20, sensor_msgs::PointField::UINT32),
                      field("reflectivity", 24, sensor_msgs::PointField::UINT16),
                      field("ring", 26, sensor_msgs::PointField::UINT16),
                      field("ambient", 28, sensor_msgs::PointField::UINT16),
                      field("range", 32, sensor_msgs::PointField::UINT32)};
        msg.point_step = 48;
      }
      msg.row_step = msg.point_step * n;
      msg.data.assign(static_cast<size_t>(msg.row_step), 0);
      for (uint32_t i = 0; i < n; ++i) {
        uint8_t* p = msg.data.data() + static_cast<size_t>(i) * msg.point_step;
        std::memcpy(p, &m.cloud.xyz[3 * i], 12);
        std::memcpy(p + 16, &m.cloud.intensity[i], 4);
        if (!impl_->ouster_layout) {
          std::memcpy(p + 20, &m.cloud.ring[i], 2);
          const float t = static_cast<float>(m.cloud.time_offset[i] * 1e-9);
          std::memcpy(p + 24, &t, 4);
        } else {
          const uint32_t t = static_cast<uint32_t>(m.cloud.time_offset[i]);
          const uint16_t reflectivity = static_cast<uint16_t>(m.cloud.intensity[i]);
          const float* xyz = &m.cloud.xyz[3 * i];
          const uint32_t range_mm = static_cast<uint32_t>(
              std::lround(1000.0 * std::sqrt(double(xyz[0]) * xyz[0] + double(xyz[1]) * xyz[1] +
                                             double(xyz[2]) * xyz[2])));
          std::memcpy(p + 20, &t, 4);
          std::memcpy(p + 24, &reflectivity, 2);
          std::memcpy(p + 26, &m.cloud.ring[i], 2);
          std::memcpy(p + 32, &range_mm, 4);
        }
      }
      bag.write(impl_->lidar_topic, rec, msg);
      break;
    }
    case SOD_MEAS_IMAGE: {
      const ImageData& im = m.images.at(0);
      sensor_msgs::Image msg;
      msg.header = header(m.t, "camera", impl_->seq[2]++);
      msg.width = im.width;
      msg.height = im.height;
      msg.step = im.stride;
      msg.encoding = "mono8";
      msg.is_bigendian = 0;
      msg.data = im.data;
      bag.write(topicFor("camera"), rec, msg);
      break;
    }
    case SOD_MEAS_WHEEL: {
      nav_msgs::Odometry msg;
      msg.header = header(m.t, "odom", impl_->seq[3]++);
      msg.child_frame_id = "wheel";
      msg.pose.covariance[0] = -1.0;  // pose not provided: twist only
      msg.twist.twist.linear.x = m.wheel.linear[0];
      msg.twist.twist.linear.y = m.wheel.linear[1];
      msg.twist.twist.linear.z = m.wheel.linear[2];
      msg.twist.twist.angular.x = m.wheel.angular[0];
      msg.twist.twist.angular.y = m.wheel.angular[1];
      msg.twist.twist.angular.z = m.wheel.angular[2];
      for (int i = 0; i < 36; ++i) msg.twist.covariance[i] = m.wheel.covariance[i];
      bag.write(topicFor("wheel"), rec, msg);
      break;
    }
    case SOD_MEAS_GNSS: {
      sensor_msgs::NavSatFix msg;
      msg.header = header(m.t, "gnss", impl_->seq[4]++);
      msg.status.status = static_cast<int8_t>(m.gnss.status);
      msg.status.service = sensor_msgs::NavSatStatus::SERVICE_GPS;
      msg.latitude = m.gnss.latitude_deg;
      msg.longitude = m.gnss.longitude_deg;
      msg.altitude = m.gnss.altitude_m;
      for (int i = 0; i < 9; ++i) msg.position_covariance[i] = m.gnss.position_covariance[i];
      msg.position_covariance_type = static_cast<uint8_t>(m.gnss.covariance_type);
      bag.write(topicFor("gnss"), rec, msg);
      break;
    }
    default:
      throw std::invalid_argument("BagSink: unsupported measurement kind " +
                                  std::to_string(m.kind));
  }
}

void BagSink::onGroundTruth(const GroundTruthSample& g) {
  geometry_msgs::PoseStamped msg;
  msg.header = header(g.t, "world", impl_->seq[5]++);
  msg.pose.position.x = g.p_W.x();
  msg.pose.position.y = g.p_W.y();
  msg.pose.position.z = g.p_W.z();
  msg.pose.orientation.x = g.q_W_B.x();
  msg.pose.orientation.y = g.q_W_B.y();
  msg.pose.orientation.z = g.q_W_B.z();
  msg.pose.orientation.w = g.q_W_B.w();
  impl_->writer().write(topicFor("ground_truth"), rosTime(g.t), msg);
}

void BagSink::close() {
  if (!impl_->open) return;
  if (impl_->bag2) {
    impl_->open = false;
    try {
      impl_->bag2->close();
    } catch (const std::exception& e) {
      throw std::runtime_error(e.what());
    }
    return;
  }
  impl_->bag.close();
  impl_->open = false;
  commitTempFile(impl_->tmp, impl_->path);  // fsync, rename; the temporary leaves the registry
}

}  // namespace superodom::sim
