// Owning C++ form of the measurements that sources produce and the core routes to plugins.
// view() gives the borrowed SDK (C ABI) form, valid while the Measurement lives.
#pragma once

#include <superodom/plugin_abi.h>

#include <cstdint>
#include <string>
#include <vector>

namespace superodom {

struct ImuData {
  double gyro[3] = {0, 0, 0};  // omega_B [rad/s]
  double acc[3] = {0, 0, 0};   // specific force a_B [m/s^2]
};

struct PointCloudData {
  std::vector<float> xyz;            // 3*N, sensor frame [m]
  std::vector<int64_t> time_offset;  // N or empty [ns] relative to the stamp
  std::vector<uint16_t> ring;        // N or empty
  std::vector<float> intensity;      // N or empty
  size_t size() const { return xyz.size() / 3; }
};

struct ImageData {
  uint32_t width = 0, height = 0, stride = 0;
  sod_image_encoding encoding = SOD_IMAGE_MONO8;
  std::vector<uint8_t> data;  // height * stride bytes
};

struct WheelData {
  sod_wheel_kind kind = SOD_WHEEL_BODY_TWIST;
  double linear[3] = {0, 0, 0};
  double angular[3] = {0, 0, 0};
  double covariance[36] = {0};
  double wheel_speed_left = 0, wheel_speed_right = 0;
};

struct GnssData {
  int32_t status = SOD_GNSS_NO_FIX;
  double latitude_deg = 0, longitude_deg = 0, altitude_m = 0;
  double position_covariance[9] = {0};
  int32_t covariance_type = SOD_GNSS_COV_UNKNOWN;
};

struct GenericData {
  std::string type_name;
  std::vector<uint8_t> bytes;
};

// One time-stamped measurement of one sensor. Exactly the member named by `kind` is meaningful.
struct Measurement {
  sod_measurement_kind kind = SOD_MEAS_IMU;
  std::string sensor;  // name of the sensor in the deployment file
  sod_time_ns t = 0;   // host clock [ns], after the sensor's time offset
  ImuData imu;
  PointCloudData cloud;
  std::vector<ImageData> images;  // 1 (mono) or 2 (stereo, left first)
  WheelData wheel;
  GnssData gnss;
  GenericData generic;
};

// Borrowed C-ABI view of a Measurement. Holds the payload structs; pointers refer into the
// Measurement, which must outlive the view.
class MeasurementView {
 public:
  explicit MeasurementView(const Measurement& m);
  const sod_measurement* get() const { return &envelope_; }

 private:
  sod_measurement envelope_{};
  sod_imu_sample imu_{};
  sod_point_cloud cloud_{};
  sod_image_frame image_{};
  sod_wheel_odometry wheel_{};
  sod_gnss_fix gnss_{};
  sod_generic_payload generic_{};
};

// The owning copy of a borrowed C-ABI measurement (the inverse of MeasurementView). Throws
// std::invalid_argument for an unknown kind, a missing payload or sensor name, or array
// pointers missing for a non-empty cloud or image.
Measurement measurementFromView(const sod_measurement& m);

}  // namespace superodom
