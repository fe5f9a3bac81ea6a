// CDR (XCDR1) encoding rules and the ROS 2 message layouts: alignment counted after the
// encapsulation header, big-endian input, strings, sequences, bounds; every message type
// round-trips; the type-name check and the ros2msg definitions.
#include <gtest/gtest.h>

#include <cmath>

#include "core/io/livox_convert.h"
#include "core/ros2/cdr.h"
#include "core/ros2/ros2_messages.h"

using namespace superodom;
using namespace superodom::ros2;

namespace {

ros::Time stamp(uint32_t s, uint32_t ns) { return ros::Time(s, ns); }

std::string errorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const CdrError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Cdr, AlignsRelativeToTheEndOfTheEncapsulationHeader) {
  CdrWriter w;
  w.u8(7);            // offset 0 (after the header)
  w.u32(0x01020304);  // padded to 4
  w.u8(1);            // 8
  w.f64(2.5);         // padded to 16
  w.string("ab");     // 24: length 3, "ab\0"
  w.u16(9);           // 31 -> 32
  const auto& b = w.data();
  ASSERT_EQ(b.size(), 4u + 34u);
  EXPECT_EQ(b[0], 0x00);
  EXPECT_EQ(b[1], 0x01);  // CDR_LE
  EXPECT_EQ(b[4 + 0], 7);
  EXPECT_EQ(b[4 + 1], 0);  // padding
  EXPECT_EQ(b[4 + 4], 0x04);
  EXPECT_EQ(b[4 + 8], 1);
  double d;
  std::memcpy(&d, b.data() + 4 + 16, 8);
  EXPECT_EQ(d, 2.5);
  EXPECT_EQ(b[4 + 24], 3);  // string length including the NUL
  EXPECT_EQ(b[4 + 28], 'a');
  EXPECT_EQ(b[4 + 30], 0);

  CdrReader r(b.data(), b.size());
  EXPECT_FALSE(r.bigEndian());
  EXPECT_EQ(r.u8(), 7);
  EXPECT_EQ(r.u32(), 0x01020304u);
  EXPECT_EQ(r.u8(), 1);
  EXPECT_EQ(r.f64(), 2.5);
  EXPECT_EQ(r.string(), "ab");
  EXPECT_EQ(r.u16(), 9);
  EXPECT_EQ(r.remaining(), 0u);
}

TEST(Cdr, ReadsBigEndianEncapsulation) {
  // CDR_BE: uint32 5 at 0, float64 -1.5 at 8 (4 bytes of padding), sequence<uint8> {1,2}.
  const uint8_t be[] = {0x00, 0x00, 0x00, 0x00,                          // header
                        0x00, 0x00, 0x00, 0x05,                          // u32
                        0x00, 0x00, 0x00, 0x00,                          // padding
                        0xBF, 0xF8, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // f64 -1.5
                        0x00, 0x00, 0x00, 0x02, 0x01, 0x02};             // seq
  CdrReader r(be, sizeof(be));
  EXPECT_TRUE(r.bigEndian());
  EXPECT_EQ(r.u32(), 5u);
  EXPECT_EQ(r.f64(), -1.5);
  uint32_t n = 0;
  const uint8_t* p = r.bytes(n);
  ASSERT_EQ(n, 2u);
  EXPECT_EQ(p[0], 1);
  EXPECT_EQ(p[1], 2);
  double arr[1];
  CdrReader r2(be, sizeof(be));
  r2.u32();
  r2.f64Array(arr, 1);  // the big-endian path of arrays
  EXPECT_EQ(arr[0], -1.5);
}

TEST(Cdr, RefusesWhatItCannotRead) {
  const uint8_t xcdr2[] = {0x00, 0x07, 0x00, 0x00, 1, 2, 3, 4};
  EXPECT_NE(errorOf([&] { CdrReader r(xcdr2, sizeof(xcdr2)); })
                .find("unsupported CDR encapsulation "
                      "0x0007"),
            std::string::npos);
  const uint8_t tiny[] = {0x00, 0x01};
  EXPECT_NE(errorOf([&] { CdrReader r(tiny, 2); }).find("shorter than its 4-byte"),
            std::string::npos);
  const uint8_t cut[] = {0x00, 0x01, 0x00, 0x00, 1, 2};
  const std::string e = errorOf([&] {
    CdrReader r(cut, sizeof(cut));
    r.u32();
  });
  EXPECT_NE(e.find("4 bytes needed, 2 left at CDR byte 4 of 6"), std::string::npos) << e;
  // A sequence claiming 2^31 elements of 8 bytes: refused before any allocation.
  const uint8_t huge[] = {0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0, 0, 0, 0};
  EXPECT_NE(errorOf([&] {
              CdrReader r(huge, sizeof(huge));
              r.sequenceLength(8);
            }).find("cannot fit"),
            std::string::npos);
  const uint8_t nonul[] = {0x00, 0x01, 0x00, 0x00, 2, 0, 0, 0, 'a', 'b'};
  EXPECT_NE(errorOf([&] {
              CdrReader r(nonul, sizeof(nonul));
              r.string();
            }).find("not NUL-terminated"),
            std::string::npos);
}

TEST(Ros2Messages, EveryTypeRoundTrips) {
  sensor_msgs::Imu imu;
  imu.header.stamp = stamp(1700000000, 123456789);
  imu.header.frame_id = "imu_link";
  imu.orientation.w = 1;
  imu.orientation_covariance[0] = -1;
  imu.angular_velocity.x = 0.1, imu.angular_velocity.z = -0.3;
  imu.linear_acceleration.z = 9.81;
  imu.linear_acceleration_covariance[8] = 0.5;
  sensor_msgs::Imu imu2;
  const auto b = encode(imu);
  decode(b.data(), b.size(), imu2);
  EXPECT_EQ(imu2.header.stamp, imu.header.stamp);
  EXPECT_EQ(imu2.header.frame_id, "imu_link");
  EXPECT_EQ(imu2.orientation_covariance, imu.orientation_covariance);
  EXPECT_EQ(imu2.angular_velocity.z, -0.3);
  EXPECT_EQ(imu2.linear_acceleration.z, 9.81);
  EXPECT_EQ(imu2.linear_acceleration_covariance, imu.linear_acceleration_covariance);

  sensor_msgs::PointCloud2 pc;
  pc.header.stamp = stamp(5, 6);
  pc.height = 1;
  pc.width = 2;
  for (const char* n : {"x", "y", "z"}) {
    sensor_msgs::PointField f;
    f.name = n;
    f.offset = static_cast<uint32_t>(4 * pc.fields.size());
    f.datatype = 7;
    f.count = 1;
    pc.fields.push_back(f);
  }
  pc.is_bigendian = 0;
  pc.point_step = 12;
  pc.row_step = 24;
  pc.data.assign(24, 0x11);
  pc.is_dense = 1;
  sensor_msgs::PointCloud2 pc2;
  const auto bp = encode(pc);
  decode(bp.data(), bp.size(), pc2);
  ASSERT_EQ(pc2.fields.size(), 3u);
  EXPECT_EQ(pc2.fields[2].name, "z");
  EXPECT_EQ(pc2.fields[2].offset, 8u);
  EXPECT_EQ(pc2.data, pc.data);
  EXPECT_EQ(pc2.is_dense, 1);
  EXPECT_EQ(pc2.row_step, 24u);

  sensor_msgs::Image im;
  im.header.stamp = stamp(1, 2);
  im.width = 3, im.height = 2, im.step = 3, im.encoding = "mono8";
  im.data = {1, 2, 3, 4, 5, 6};
  sensor_msgs::Image im2;
  const auto bi = encode(im);
  decode(bi.data(), bi.size(), im2);
  EXPECT_EQ(im2.encoding, "mono8");
  EXPECT_EQ(im2.data, im.data);
  EXPECT_EQ(im2.step, 3u);

  sensor_msgs::NavSatFix fix;
  fix.header.stamp = stamp(9, 10);
  fix.status.status = -1;
  fix.status.service = 1;
  fix.latitude = 47.1, fix.longitude = 8.5, fix.altitude = 400;
  fix.position_covariance[4] = 2.0;
  fix.position_covariance_type = 2;
  sensor_msgs::NavSatFix fix2;
  const auto bf = encode(fix);
  decode(bf.data(), bf.size(), fix2);
  EXPECT_EQ(fix2.status.status, -1);
  EXPECT_EQ(fix2.status.service, 1);
  EXPECT_EQ(fix2.latitude, 47.1);
  EXPECT_EQ(fix2.position_covariance, fix.position_covariance);
  EXPECT_EQ(fix2.position_covariance_type, 2);

  nav_msgs::Odometry od;
  od.header.stamp = stamp(3, 4);
  od.header.frame_id = "odom";
  od.child_frame_id = "base_link";
  od.pose.pose.position.x = 1.5;
  od.pose.pose.orientation.w = 1;
  od.pose.covariance[35] = 0.25;
  od.twist.twist.linear.x = 0.7;
  od.twist.twist.angular.z = 0.2;
  od.twist.covariance[0] = 0.01;
  nav_msgs::Odometry od2;
  const auto bo = encode(od);
  decode(bo.data(), bo.size(), od2);
  EXPECT_EQ(od2.child_frame_id, "base_link");
  EXPECT_EQ(od2.pose.pose.position.x, 1.5);
  EXPECT_EQ(od2.pose.covariance, od.pose.covariance);
  EXPECT_EQ(od2.twist.twist.angular.z, 0.2);
  EXPECT_EQ(od2.twist.covariance, od.twist.covariance);

  geometry_msgs::TwistStamped tw;
  tw.header.stamp = stamp(7, 8);
  tw.twist.linear.y = -2;
  geometry_msgs::TwistStamped tw2;
  const auto bt = encode(tw);
  decode(bt.data(), bt.size(), tw2);
  EXPECT_EQ(tw2.twist.linear.y, -2);

  geometry_msgs::PoseWithCovarianceStamped pw;
  pw.header.frame_id = "map";
  pw.pose.pose.position.z = 3;
  pw.pose.pose.orientation.x = 1;
  pw.pose.covariance[7] = 4;
  geometry_msgs::PoseWithCovarianceStamped pw2;
  const auto bw = encode(pw);
  decode(bw.data(), bw.size(), pw2);
  EXPECT_EQ(pw2.header.frame_id, "map");
  EXPECT_EQ(pw2.pose.pose.orientation.x, 1);
  EXPECT_EQ(pw2.pose.covariance, pw.pose.covariance);

  geometry_msgs::PoseStamped ps;
  ps.pose.position.y = 5;
  geometry_msgs::PoseStamped ps2;
  const auto bs = encode(ps);
  decode(bs.data(), bs.size(), ps2);
  EXPECT_EQ(ps2.pose.position.y, 5);

  tf2_msgs::TFMessage tf;
  for (int k = 0; k < 3; ++k) {
    geometry_msgs::TransformStamped t;
    t.header.stamp = stamp(100 + k, 5);
    t.header.frame_id = "odom";
    t.child_frame_id = k == 2 ? "base_footprint" : "a";
    t.transform.translation.x = k;
    t.transform.rotation.w = 1;
    tf.transforms.push_back(t);
  }
  tf2_msgs::TFMessage tf2;
  const auto bx = encode(tf);
  decode(bx.data(), bx.size(), tf2);
  ASSERT_EQ(tf2.transforms.size(), 3u);
  EXPECT_EQ(tf2.transforms[2].child_frame_id, "base_footprint");
  EXPECT_EQ(tf2.transforms[2].transform.translation.x, 2);
  EXPECT_EQ(tf2.transforms[1].header.stamp, stamp(101, 5));

  sensor_msgs::CompressedImage ci;
  ci.format = "png";
  ci.data = {0x89, 'P', 'N', 'G'};
  sensor_msgs::CompressedImage ci2;
  const auto bc = encode(ci);
  decode(bc.data(), bc.size(), ci2);
  EXPECT_EQ(ci2.format, "png");
  EXPECT_EQ(ci2.data, ci.data);
}

TEST(Ros2Messages, ViewsDecodeLikeTheStructsWithoutCopying) {
  sensor_msgs::PointCloud2 pc;
  pc.header.stamp = stamp(1700000000, 5);
  pc.header.frame_id = "velodyne";
  pc.height = 1;
  pc.width = 3;
  for (const char* n : {"x", "y", "z", "ring"}) {
    sensor_msgs::PointField f;
    f.name = n;
    f.offset = static_cast<uint32_t>(4 * pc.fields.size());
    f.datatype = std::string(n) == "ring" ? 4 : 7;
    f.count = 1;
    pc.fields.push_back(f);
  }
  pc.point_step = 16;
  pc.row_step = 48;
  for (int k = 0; k < 48; ++k) pc.data.push_back(static_cast<uint8_t>(k));
  const auto b = encode(pc);
  PointCloud2View v;
  decodeView(b.data(), b.size(), v);
  EXPECT_EQ(v.stamp, 1700000000000000005LL);
  ASSERT_EQ(v.fields.size(), 4u);
  EXPECT_EQ(v.fields[3].name, "ring");
  EXPECT_EQ(v.fields[3].datatype, 4);
  EXPECT_EQ(v.point_step, 16u);
  EXPECT_EQ(v.data_size, 48u);
  EXPECT_GE(v.data, b.data());  // inside the CDR buffer
  EXPECT_LE(v.data + v.data_size, b.data() + b.size());
  EXPECT_EQ(std::vector<uint8_t>(v.data, v.data + v.data_size), pc.data);
  Measurement a, c;
  std::string why;
  ASSERT_TRUE(rosmsg::fromPointCloud2(pc, a, why)) << why;
  ASSERT_TRUE(rosmsg::fromPointCloud2(v, c, why)) << why;
  EXPECT_EQ(a.t, c.t);
  EXPECT_EQ(a.cloud.xyz, c.cloud.xyz);
  EXPECT_EQ(a.cloud.ring, c.cloud.ring);

  sensor_msgs::Image im;
  im.header.stamp = stamp(3, 4);
  im.width = 2, im.height = 2, im.step = 4, im.encoding = "mono16", im.is_bigendian = 1;
  im.data = {1, 2, 3, 4, 5, 6, 7, 8};
  const auto bi = encode(im);
  rosmsg::ImageView iv;
  decodeView(bi.data(), bi.size(), iv);
  EXPECT_EQ(iv.encoding, "mono16");
  EXPECT_TRUE(iv.is_bigendian);
  ASSERT_TRUE(rosmsg::fromImage(im, a, why)) << why;
  ASSERT_TRUE(rosmsg::fromImage(iv, c, why)) << why;
  EXPECT_EQ(a.t, c.t);
  EXPECT_EQ(a.images[0].data, c.images[0].data);
  EXPECT_EQ(c.images[0].data[0], 2);  // big-endian mono16 swapped to host order
  for (size_t n = 0; n < b.size(); ++n) EXPECT_THROW(decodeView(b.data(), n, v), CdrError);
}

TEST(Ros2Messages, DecodesTheTfExampleBytesRecordedByRealTooling) {
  // The first /tf_static message of ../shared/data/ros_bags_evo/tf_example/tf_example.db3.
  const char* hex =
      "0001000001000000ACDE34660AB3E3020F000000626173655F666F6F747072696E7400000A000000626173655F"
      "6C696E6B000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
      "000000000000000000000000000000F03F";
  std::vector<uint8_t> b;
  for (const char* p = hex; *p; p += 2)
    b.push_back(static_cast<uint8_t>(std::stoi(std::string(p, 2), nullptr, 16)));
  tf2_msgs::TFMessage tf;
  decode(b.data(), b.size(), tf);
  ASSERT_EQ(tf.transforms.size(), 1u);
  EXPECT_EQ(tf.transforms[0].header.frame_id, "base_footprint");
  EXPECT_EQ(tf.transforms[0].child_frame_id, "base_link");
  EXPECT_EQ(tf.transforms[0].header.stamp.sec, 0x6634DEACu);
  EXPECT_EQ(tf.transforms[0].transform.rotation.w, 1.0);
  // Our encoder writes the same bytes.
  EXPECT_EQ(encode(tf), b);
}

TEST(Ros2Messages, MalformedMessagesAreCdrErrors) {
  sensor_msgs::Imu imu;
  imu.header.stamp = stamp(10, 0);
  auto b = encode(imu);
  sensor_msgs::Imu out;
  // Cut anywhere: an error, never a read past the end.
  for (size_t n = 0; n < b.size(); ++n) {
    EXPECT_THROW(decode(b.data(), n, out), CdrError) << n;
  }
  // A negative second is no ros::Time.
  b[4] = 0xFF, b[5] = 0xFF, b[6] = 0xFF, b[7] = 0xFF;
  EXPECT_NE(errorOf([&] { decode(b.data(), b.size(), out); }).find("negative stamp"),
            std::string::npos);
  // Nanoseconds >= 1e9.
  b = encode(imu);
  const uint32_t ns = 1000000000u;
  std::memcpy(b.data() + 8, &ns, 4);
  EXPECT_NE(errorOf([&] { decode(b.data(), b.size(), out); }).find("nanoseconds"),
            std::string::npos);
  // A stamp beyond int32 seconds cannot be written.
  imu.header.stamp.sec = 3000000000u;
  EXPECT_THROW(encode(imu), CdrError);
}

TEST(Ros2Messages, LivoxCustomMsgBecomesACloudWithOffsetTimesAndLines) {
  LivoxCustomMsg m;
  m.stamp = 1700000000000000000LL;
  m.frame_id = "livox_frame";
  m.timebase = static_cast<uint64_t>(m.stamp) + 500;  // first point 500 ns after the stamp
  m.lidar_id = 3;
  for (uint32_t k = 0; k < 4; ++k) {
    LivoxCustomPoint p;
    p.offset_time = 1000 * k;
    p.x = 1.0f + k, p.y = -1.0f, p.z = 0.5f;
    p.reflectivity = static_cast<uint8_t>(10 * k);
    p.line = static_cast<uint8_t>(k % 4);
    m.points.push_back(p);
  }
  m.points[2].y = std::nanf("");
  m.point_num = 4;
  const auto b = encode(m);
  LivoxCustomMsg m2;
  decode(b.data(), b.size(), m2);
  EXPECT_EQ(m2.stamp, m.stamp);
  EXPECT_EQ(m2.timebase, m.timebase);
  EXPECT_EQ(m2.lidar_id, 3);
  ASSERT_EQ(m2.points.size(), 4u);
  EXPECT_EQ(m2.points[3].offset_time, 3000u);
  EXPECT_EQ(m2.points[3].line, 3);
  Measurement meas;
  std::string why;
  ASSERT_TRUE(fromLivoxCustomMsg(m2, meas, why)) << why;
  EXPECT_EQ(meas.kind, SOD_MEAS_POINT_CLOUD);
  EXPECT_EQ(meas.t, m.stamp);
  ASSERT_EQ(meas.cloud.size(), 3u);  // the NaN point dropped
  EXPECT_EQ(meas.cloud.time_offset[0], 500);
  EXPECT_EQ(meas.cloud.time_offset[2], 3500);
  EXPECT_EQ(meas.cloud.ring[2], 3);
  EXPECT_EQ(meas.cloud.intensity[1], 10.0f);
  m2.point_num = 5;
  EXPECT_FALSE(fromLivoxCustomMsg(m2, meas, why));
  EXPECT_NE(why.find("point_num 5"), std::string::npos);
}

TEST(Ros2Messages, TypeNamesAreCheckedAgainstTheRos2Names) {
  EXPECT_EQ(checkTypeName("sensor_msgs/msg/Imu"), "");
  EXPECT_EQ(checkTypeName("my_robot_msgs/msg/Status"), "");  // unknown but well-formed
  EXPECT_EQ(checkTypeName("sensor_msgs/Imu"),
            "'sensor_msgs/Imu' is a ROS 1 type name; a ROS 2 bag names it 'sensor_msgs/msg/Imu'");
  EXPECT_EQ(checkTypeName("sensor_msgs/msg/IMU"),
            "'sensor_msgs/msg/IMU' is not 'sensor_msgs/msg/Imu' (letter case)");
  EXPECT_NE(checkTypeName("sensor_msgs::msg::Imu").find("not a ROS 2 message type name"),
            std::string::npos);
  EXPECT_NE(checkTypeName("").find("not a ROS 2 message type name"), std::string::npos);
  EXPECT_NE(checkTypeName("a/srv/B").find("not a ROS 2 message type name"), std::string::npos);
  EXPECT_EQ(kindOfType("livox_ros_driver2/msg/CustomMsg"), MsgKind::kLivoxCustomMsg);
  EXPECT_EQ(kindOfType("tf2_msgs/msg/TFMessage"), MsgKind::kTFMessage);
}

TEST(Ros2Messages, DefinitionsCarryTheirDependenciesOnce) {
  const std::string d = messageDefinition(MsgKind::kOdometry);
  EXPECT_EQ(d.rfind("std_msgs/Header header\nstring child_frame_id\n", 0), 0u);
  for (const char* dep :
       {"MSG: std_msgs/msg/Header", "MSG: builtin_interfaces/msg/Time",
        "MSG: geometry_msgs/msg/PoseWithCovariance", "MSG: geometry_msgs/msg/Pose",
        "MSG: geometry_msgs/msg/Point", "MSG: geometry_msgs/msg/Quaternion",
        "MSG: geometry_msgs/msg/TwistWithCovariance", "MSG: geometry_msgs/msg/Twist",
        "MSG: geometry_msgs/msg/Vector3"}) {
    const std::string line = std::string(dep) + "\n";
    const size_t at = d.find(line);
    EXPECT_NE(at, std::string::npos) << dep;
    EXPECT_EQ(d.find(line, at + 1), std::string::npos) << dep << " twice";
  }
  EXPECT_NE(
      messageDefinition(MsgKind::kLivoxCustomMsg).find("MSG: livox_ros_driver2/msg/CustomPoint"),
      std::string::npos);
}
