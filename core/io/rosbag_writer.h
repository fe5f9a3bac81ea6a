// Writes ROS1 bags (used by the simulator and by tests). The bag is written to "<path>.tmp.<pid>"
// and renamed onto `path` by close(); a writer destroyed without close() removes the temporary,
// so a half-written bag never appears under its final name. Stamps are header.stamp and the
// bag's record time. The ROS headers stay in the .cpp.
#pragma once

#include <superodom/plugin_abi.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <memory>
#include <stdexcept>
#include <string>

#include "core/io/measurement.h"

namespace superodom {

class BagWriteError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class RosbagWriter {
 public:
  RosbagWriter();
  explicit RosbagWriter(const std::string& path);  // opens
  ~RosbagWriter();
  RosbagWriter(const RosbagWriter&) = delete;
  RosbagWriter& operator=(const RosbagWriter&) = delete;

  void open(const std::string& path);
  bool isOpen() const;

  // Every writer needs t > 0 [ns] (ROS time starts at 1 ns) and an open bag; otherwise throws
  // BagWriteError.
  // sensor_msgs/Imu: angular_velocity and linear_acceleration; orientation marked unknown
  // (covariance[0] = -1, the ROS convention).
  void writeImu(const std::string& topic, const std::string& frame, const ImuData& imu,
                sod_time_ns t);
  void writeImu(const std::string& topic, const std::string& frame, const Measurement& m) {
    writeImu(topic, frame, m.imu, m.t);
  }
  // sensor_msgs/PointCloud2 in the Velodyne layout: x, y, z, intensity (float32, offsets
  // 0/4/8/16), ring (uint16, 20), time (float32 seconds relative to the stamp, 24),
  // point_step 32. Missing optional arrays are written as zeros.
  void writePointCloud(const std::string& topic, const std::string& frame,
                       const PointCloudData& cloud, sod_time_ns t);
  // sensor_msgs/Image with the encoding's ROS name (mono8, bgr8, rgb8, mono16).
  void writeImage(const std::string& topic, const ImageData& image, sod_time_ns t,
                  const std::string& frame = "camera");
  // sensor_msgs/NavSatFix (status, service GPS, lat/lon/alt, ENU covariance and its type).
  void writeNavSatFix(const std::string& topic, const std::string& frame, const GnssData& fix,
                      sod_time_ns t);
  // nav_msgs/Odometry: pose of `child` in `frame` (p, q), twist of `child` expressed in `child`
  // (v [m/s], omega [rad/s]); `covariance` (6x6 row-major, [linear, angular]) is written as the
  // twist covariance and as the pose covariance.
  void writeOdometry(const std::string& topic, const std::string& frame, const std::string& child,
                     const Eigen::Vector3d& p, const Eigen::Quaterniond& q,
                     const Eigen::Vector3d& v, const Eigen::Vector3d& omega,
                     const std::array<double, 36>& covariance, sod_time_ns t);
  // geometry_msgs/PoseStamped (ground truth).
  void writePoseStamped(const std::string& topic, const std::string& frame,
                        const Eigen::Vector3d& p, const Eigen::Quaterniond& q, sod_time_ns t);

  // Bag (receive) time of the following writes [ns]; 0 (the default) = each message's stamp.
  // A recorder stores receive time, which may disagree with the header stamp: this writes a
  // message whose stamp is wrong at its right place in the file.
  void setRecordTime(sod_time_ns t);

  // Closes the bag and publishes it atomically. Throws BagWriteError.
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace superodom
