#include "core/io/measurement.h"

#include <algorithm>
#include <cstring>

namespace superodom {

MeasurementView::MeasurementView(const Measurement& m) {
  envelope_.struct_size = sizeof(envelope_);
  envelope_.kind = m.kind;
  envelope_.sensor = m.sensor.c_str();
  switch (m.kind) {
    case SOD_MEAS_IMU:
      imu_.struct_size = sizeof(imu_);
      imu_.t = m.t;
      std::copy(m.imu.gyro, m.imu.gyro + 3, imu_.gyro);
      std::copy(m.imu.acc, m.imu.acc + 3, imu_.acc);
      envelope_.payload = &imu_;
      break;
    case SOD_MEAS_POINT_CLOUD:
      cloud_.struct_size = sizeof(cloud_);
      cloud_.t = m.t;
      cloud_.num_points = static_cast<uint32_t>(m.cloud.size());
      cloud_.xyz = m.cloud.xyz.data();
      cloud_.time_offset = m.cloud.time_offset.empty() ? nullptr : m.cloud.time_offset.data();
      cloud_.ring = m.cloud.ring.empty() ? nullptr : m.cloud.ring.data();
      cloud_.intensity = m.cloud.intensity.empty() ? nullptr : m.cloud.intensity.data();
      envelope_.payload = &cloud_;
      break;
    case SOD_MEAS_IMAGE:
      image_.struct_size = sizeof(image_);
      image_.t = m.t;
      image_.num_views = static_cast<uint32_t>(std::min<size_t>(m.images.size(), 2));
      for (uint32_t i = 0; i < image_.num_views; ++i) {
        sod_image_view& v = image_.views[i];
        v.struct_size = sizeof(v);
        v.width = m.images[i].width;
        v.height = m.images[i].height;
        v.stride = m.images[i].stride;
        v.encoding = m.images[i].encoding;
        v.data = m.images[i].data.data();
      }
      envelope_.payload = &image_;
      break;
    case SOD_MEAS_WHEEL:
      wheel_.struct_size = sizeof(wheel_);
      wheel_.t = m.t;
      wheel_.kind = m.wheel.kind;
      std::copy(m.wheel.linear, m.wheel.linear + 3, wheel_.linear);
      std::copy(m.wheel.angular, m.wheel.angular + 3, wheel_.angular);
      std::copy(m.wheel.covariance, m.wheel.covariance + 36, wheel_.covariance);
      wheel_.wheel_speed_left = m.wheel.wheel_speed_left;
      wheel_.wheel_speed_right = m.wheel.wheel_speed_right;
      envelope_.payload = &wheel_;
      break;
    case SOD_MEAS_GNSS:
      gnss_.struct_size = sizeof(gnss_);
      gnss_.t = m.t;
      gnss_.status = m.gnss.status;
      gnss_.latitude_deg = m.gnss.latitude_deg;
      gnss_.longitude_deg = m.gnss.longitude_deg;
      gnss_.altitude_m = m.gnss.altitude_m;
      std::copy(m.gnss.position_covariance, m.gnss.position_covariance + 9,
                gnss_.position_covariance);
      gnss_.covariance_type = m.gnss.covariance_type;
      envelope_.payload = &gnss_;
      break;
    case SOD_MEAS_GENERIC:
      generic_.struct_size = sizeof(generic_);
      generic_.t = m.t;
      generic_.type_name = m.generic.type_name.c_str();
      generic_.data = m.generic.bytes.data();
      generic_.size = m.generic.bytes.size();
      envelope_.payload = &generic_;
      break;
  }
}

}  // namespace superodom
