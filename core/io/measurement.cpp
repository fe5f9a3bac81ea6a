#include "core/io/measurement.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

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

Measurement measurementFromView(const sod_measurement& v) {
  if (!v.payload) throw std::invalid_argument("measurement without a payload");
  if (!v.sensor || !v.sensor[0]) throw std::invalid_argument("measurement without a sensor name");
  Measurement m;
  m.sensor = v.sensor;
  m.kind = static_cast<sod_measurement_kind>(v.kind);
  switch (v.kind) {
    case SOD_MEAS_IMU: {
      const auto& s = *static_cast<const sod_imu_sample*>(v.payload);
      m.t = s.t;
      std::copy(s.gyro, s.gyro + 3, m.imu.gyro);
      std::copy(s.acc, s.acc + 3, m.imu.acc);
      break;
    }
    case SOD_MEAS_POINT_CLOUD: {
      const auto& c = *static_cast<const sod_point_cloud*>(v.payload);
      m.t = c.t;
      const size_t n = c.num_points;
      if (n > 0 && !c.xyz) throw std::invalid_argument("point cloud with points but no xyz");
      if (n > 0) m.cloud.xyz.assign(c.xyz, c.xyz + 3 * n);
      if (n > 0 && c.time_offset) m.cloud.time_offset.assign(c.time_offset, c.time_offset + n);
      if (n > 0 && c.ring) m.cloud.ring.assign(c.ring, c.ring + n);
      if (n > 0 && c.intensity) m.cloud.intensity.assign(c.intensity, c.intensity + n);
      break;
    }
    case SOD_MEAS_IMAGE: {
      const auto& f = *static_cast<const sod_image_frame*>(v.payload);
      m.t = f.t;
      if (f.num_views < 1 || f.num_views > 2)
        throw std::invalid_argument("image frame with " + std::to_string(f.num_views) +
                                    " views (1 or 2 expected)");
      for (uint32_t i = 0; i < f.num_views; ++i) {
        const sod_image_view& iv = f.views[i];
        ImageData d;
        d.width = iv.width;
        d.height = iv.height;
        d.stride = iv.stride;
        d.encoding = iv.encoding;
        const size_t bytes = static_cast<size_t>(iv.height) * iv.stride;
        if (bytes > 0 && !iv.data) throw std::invalid_argument("image view without data");
        if (bytes > 0) d.data.assign(iv.data, iv.data + bytes);
        m.images.push_back(std::move(d));
      }
      break;
    }
    case SOD_MEAS_WHEEL: {
      const auto& w = *static_cast<const sod_wheel_odometry*>(v.payload);
      m.t = w.t;
      m.wheel.kind = w.kind;
      std::copy(w.linear, w.linear + 3, m.wheel.linear);
      std::copy(w.angular, w.angular + 3, m.wheel.angular);
      std::copy(w.covariance, w.covariance + 36, m.wheel.covariance);
      m.wheel.wheel_speed_left = w.wheel_speed_left;
      m.wheel.wheel_speed_right = w.wheel_speed_right;
      break;
    }
    case SOD_MEAS_GNSS: {
      const auto& g = *static_cast<const sod_gnss_fix*>(v.payload);
      m.t = g.t;
      m.gnss.status = g.status;
      m.gnss.latitude_deg = g.latitude_deg;
      m.gnss.longitude_deg = g.longitude_deg;
      m.gnss.altitude_m = g.altitude_m;
      std::copy(g.position_covariance, g.position_covariance + 9, m.gnss.position_covariance);
      m.gnss.covariance_type = g.covariance_type;
      break;
    }
    case SOD_MEAS_GENERIC: {
      const auto& g = *static_cast<const sod_generic_payload*>(v.payload);
      m.t = g.t;
      m.generic.type_name = g.type_name ? g.type_name : "";
      if (g.size > 0 && !g.data) throw std::invalid_argument("generic payload without data");
      const auto* b = static_cast<const uint8_t*>(g.data);
      if (g.size > 0) m.generic.bytes.assign(b, b + g.size);
      break;
    }
    default:
      throw std::invalid_argument("unknown measurement kind " + std::to_string(v.kind));
  }
  return m;
}

}  // namespace superodom
