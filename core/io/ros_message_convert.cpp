#include "core/io/ros_message_convert.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/io/point_cloud_decode.h"

namespace superodom::rosmsg {
namespace {

bool imageEncoding(const std::string& enc, sod_image_encoding& out, uint32_t& bpp) {
  if (enc == "mono8" || enc == "8UC1") {
    out = SOD_IMAGE_MONO8;
    bpp = 1;
  } else if (enc == "bgr8" || enc == "8UC3") {
    out = SOD_IMAGE_BGR8;
    bpp = 3;
  } else if (enc == "rgb8") {
    out = SOD_IMAGE_RGB8;
    bpp = 3;
  } else if (enc == "mono16" || enc == "16UC1") {
    out = SOD_IMAGE_MONO16;
    bpp = 2;
  } else {
    return false;
  }
  return true;
}

void setTwist(const geometry_msgs::Twist& tw, Measurement& out) {
  out.kind = SOD_MEAS_WHEEL;
  out.wheel.kind = SOD_WHEEL_BODY_TWIST;
  out.wheel.linear[0] = tw.linear.x, out.wheel.linear[1] = tw.linear.y;
  out.wheel.linear[2] = tw.linear.z;
  out.wheel.angular[0] = tw.angular.x, out.wheel.angular[1] = tw.angular.y;
  out.wheel.angular[2] = tw.angular.z;
}

// Position and orientation of a pose or transform; false with the reason when not usable.
bool toPose(double x, double y, double z, const geometry_msgs::Quaternion& o, Eigen::Vector3d& p,
            Eigen::Quaterniond& q, std::string& why) {
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
    why = "non-finite position";
    return false;
  }
  const Eigen::Quaterniond raw(o.w, o.x, o.y, o.z);
  const double n = raw.norm();
  if (!std::isfinite(n) || n < 1e-9) {
    why = "orientation quaternion of norm " + std::to_string(n) + " (zero or non-finite)";
    return false;
  }
  p = {x, y, z};
  q = Eigen::Quaterniond(raw.coeffs() / n);
  return true;
}

bool poseOf(const std_msgs::Header& h, const geometry_msgs::Pose& pose, StampedPose& out,
            std::string& why) {
  out.t = stampNs(h.stamp);
  return toPose(pose.position.x, pose.position.y, pose.position.z, pose.orientation, out.p, out.q,
                why);
}

}  // namespace

bool fromImu(const sensor_msgs::Imu& msg, Measurement& out, std::string& why) {
  out.kind = SOD_MEAS_IMU;
  out.t = stampNs(msg.header.stamp);
  const auto& w = msg.angular_velocity;
  const auto& a = msg.linear_acceleration;
  out.imu.gyro[0] = w.x, out.imu.gyro[1] = w.y, out.imu.gyro[2] = w.z;
  out.imu.acc[0] = a.x, out.imu.acc[1] = a.y, out.imu.acc[2] = a.z;
  for (double v : {w.x, w.y, w.z, a.x, a.y, a.z}) {
    if (!std::isfinite(v)) {
      why = "non-finite IMU value";
      return false;
    }
  }
  return true;
}

bool fromPointCloud2(const PointCloud2View& v, Measurement& out, std::string& why) {
  out.kind = SOD_MEAS_POINT_CLOUD;
  out.t = v.stamp;
  return decodePointCloud2(v, out.cloud, why);
}

bool fromPointCloud2(const sensor_msgs::PointCloud2& msg, Measurement& out, std::string& why) {
  PointCloud2View v;
  v.width = msg.width;
  v.height = msg.height;
  v.point_step = msg.point_step;
  v.row_step = msg.row_step;
  v.is_bigendian = msg.is_bigendian;
  v.data = msg.data.data();
  v.data_size = msg.data.size();
  v.stamp = stampNs(msg.header.stamp);
  for (const auto& f : msg.fields) v.fields.push_back({f.name, f.offset, f.datatype, f.count});
  return fromPointCloud2(v, out, why);
}

bool fromImage(const ImageView& msg, Measurement& out, std::string& why) {
  out.kind = SOD_MEAS_IMAGE;
  out.t = msg.stamp;
  ImageData img;
  uint32_t bpp = 1;
  if (!imageEncoding(msg.encoding, img.encoding, bpp)) {
    why = "unsupported image encoding '" + msg.encoding + "'";
    return false;
  }
  img.width = msg.width;
  img.height = msg.height;
  img.stride = msg.step;
  if (static_cast<uint64_t>(msg.step) < static_cast<uint64_t>(msg.width) * bpp ||
      static_cast<uint64_t>(msg.step) * msg.height > msg.size) {
    why = "image data (" + std::to_string(msg.size) + " bytes, step " + std::to_string(msg.step) +
          ") too small for " + std::to_string(msg.width) + "x" + std::to_string(msg.height);
    return false;
  }
  img.data.assign(msg.data, msg.data + static_cast<size_t>(msg.step) * msg.height);
  if (img.encoding == SOD_IMAGE_MONO16 && msg.is_bigendian) {
    for (size_t k = 0; k + 1 < img.data.size(); k += 2) std::swap(img.data[k], img.data[k + 1]);
  }
  out.images.push_back(std::move(img));
  return true;
}

bool fromImage(const sensor_msgs::Image& msg, Measurement& out, std::string& why) {
  ImageView v;
  v.stamp = stampNs(msg.header.stamp);
  v.height = msg.height;
  v.width = msg.width;
  v.step = msg.step;
  v.encoding = msg.encoding;
  v.is_bigendian = msg.is_bigendian != 0;
  v.data = msg.data.data();
  v.size = msg.data.size();
  return fromImage(v, out, why);
}

bool fromCompressedImage(const sensor_msgs::CompressedImage& msg, Measurement& out,
                         std::string& why) {
  out.kind = SOD_MEAS_IMAGE;
  out.t = stampNs(msg.header.stamp);
  if (msg.data.empty()) {
    why = "compressed image without data (format '" + msg.format + "')";
    return false;
  }
  cv::Mat img;
  try {
    const cv::Mat buf(1, static_cast<int>(msg.data.size()), CV_8UC1,
                      const_cast<uint8_t*>(msg.data.data()));
    img = cv::imdecode(buf, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    why = "compressed image (format '" + msg.format + "') cannot be decoded: " + e.what();
    return false;
  }
  if (img.empty()) {
    why = "compressed image (format '" + msg.format + "', " + std::to_string(msg.data.size()) +
          " bytes) is no JPEG or PNG that OpenCV decodes";
    return false;
  }
  ImageData out_img;
  if (img.depth() == CV_8U && img.channels() == 1) {
    out_img.encoding = SOD_IMAGE_MONO8;
  } else if (img.depth() == CV_16U && img.channels() == 1) {
    out_img.encoding = SOD_IMAGE_MONO16;
  } else if (img.depth() == CV_8U && (img.channels() == 3 || img.channels() == 4)) {
    if (img.channels() == 4) {
      cv::Mat bgr(img.rows, img.cols, CV_8UC3);
      const int from_to[] = {0, 0, 1, 1, 2, 2};
      cv::mixChannels(&img, 1, &bgr, 1, from_to, 3);
      img = bgr;
    }
    out_img.encoding = SOD_IMAGE_BGR8;  // OpenCV decodes colour as BGR
  } else {
    why = "compressed image decodes to " + std::to_string(img.channels()) + " channels of depth " +
          std::to_string(img.depth()) + " (mono8, mono16 or bgr8 expected)";
    return false;
  }
  out_img.width = static_cast<uint32_t>(img.cols);
  out_img.height = static_cast<uint32_t>(img.rows);
  out_img.stride = static_cast<uint32_t>(img.cols * img.elemSize());
  out_img.data.resize(static_cast<size_t>(out_img.stride) * out_img.height);
  for (int r = 0; r < img.rows; ++r) {
    std::copy(img.ptr<uint8_t>(r), img.ptr<uint8_t>(r) + out_img.stride,
              out_img.data.data() + static_cast<size_t>(r) * out_img.stride);
  }
  out.images.push_back(std::move(out_img));
  return true;
}

bool fromNavSatFix(const sensor_msgs::NavSatFix& msg, Measurement& out, std::string&) {
  out.kind = SOD_MEAS_GNSS;
  out.t = stampNs(msg.header.stamp);
  out.gnss.status = msg.status.status;
  out.gnss.latitude_deg = msg.latitude;
  out.gnss.longitude_deg = msg.longitude;
  out.gnss.altitude_m = msg.altitude;
  std::copy(msg.position_covariance.begin(), msg.position_covariance.end(),
            out.gnss.position_covariance);
  out.gnss.covariance_type = msg.position_covariance_type;
  return true;
}

bool fromOdometry(const nav_msgs::Odometry& msg, Measurement& out, std::string&) {
  out.t = stampNs(msg.header.stamp);
  setTwist(msg.twist.twist, out);
  std::copy(msg.twist.covariance.begin(), msg.twist.covariance.end(), out.wheel.covariance);
  return true;
}

bool fromTwistStamped(const geometry_msgs::TwistStamped& msg, Measurement& out, std::string&) {
  out.t = stampNs(msg.header.stamp);
  setTwist(msg.twist, out);
  std::fill(std::begin(out.wheel.covariance), std::end(out.wheel.covariance), 0.0);
  return true;
}

bool fromPoseStamped(const geometry_msgs::PoseStamped& msg, StampedPose& out, std::string& why) {
  return poseOf(msg.header, msg.pose, out, why);
}

bool fromPoseWithCovarianceStamped(const geometry_msgs::PoseWithCovarianceStamped& msg,
                                   StampedPose& out, std::string& why) {
  return poseOf(msg.header, msg.pose.pose, out, why);
}

bool fromOdometryPose(const nav_msgs::Odometry& msg, StampedPose& out, std::string& why) {
  return poseOf(msg.header, msg.pose.pose, out, why);
}

bool fromTfMessage(const tf2_msgs::TFMessage& msg, std::vector<StampedTransform>& out,
                   std::string& why) {
  std::vector<StampedTransform> got;
  got.reserve(msg.transforms.size());
  for (const auto& tf : msg.transforms) {
    StampedTransform st;
    st.t = stampNs(tf.header.stamp);
    st.parent = tf.header.frame_id;
    st.child = tf.child_frame_id;
    if (st.parent.empty() || st.child.empty()) {
      why = "a transform with an empty frame id ('" + st.parent + "' -> '" + st.child + "')";
      return false;
    }
    const auto& v = tf.transform.translation;
    if (!toPose(v.x, v.y, v.z, tf.transform.rotation, st.p, st.q, why)) {
      why = st.parent + " -> " + st.child + ": " + why;
      return false;
    }
    got.push_back(std::move(st));
  }
  out.insert(out.end(), got.begin(), got.end());
  return true;
}

}  // namespace superodom::rosmsg
