#include "core/ros2/ros2_messages.h"

#include <algorithm>
#include <cctype>
#include <functional>
#include <limits>
#include <map>
#include <set>

namespace superodom::ros2 {
namespace {

// ------------------------------------------------------------------ one layout, two directions
// Each message's layout is written once, as a template over the stream: In decodes into the
// struct, Out encodes from it (then M is const).
struct In {
  CdrReader& r;
  void u8(uint8_t& v) { v = r.u8(); }
  void i8(int8_t& v) { v = r.i8(); }
  void boolean(uint8_t& v) { v = r.u8() != 0 ? 1 : 0; }  // ROS 1 bools are uint8
  void u16(uint16_t& v) { v = r.u16(); }
  void u32(uint32_t& v) { v = r.u32(); }
  void u64(uint64_t& v) { v = r.u64(); }
  void f32(float& v) { v = r.f32(); }
  void f64(double& v) { v = r.f64(); }
  void str(std::string& v) { v = r.string(); }
  template <size_t N>
  void f64s(boost::array<double, N>& a) {
    r.f64Array(a.data(), N);
  }
  void bytes(std::vector<uint8_t>& v) {
    uint32_t n = 0;
    const uint8_t* p = r.bytes(n);
    v.assign(p, p + n);
  }
  void stamp(ros::Time& t) {
    const int32_t sec = r.i32();
    const uint32_t nsec = r.u32();
    if (sec < 0) r.fail("negative stamp (" + std::to_string(sec) + " s) ");
    if (nsec >= 1000000000u) r.fail("stamp nanoseconds " + std::to_string(nsec) + " >= 1e9");
    t.sec = static_cast<uint32_t>(sec);
    t.nsec = nsec;
  }
  template <typename V, typename Fn>
  void seq(V& v, size_t min_element_size, Fn each) {
    v.resize(r.sequenceLength(min_element_size));
    for (auto& e : v) each(e);
  }
};

struct Out {
  CdrWriter& w;
  void u8(uint8_t v) { w.u8(v); }
  void i8(int8_t v) { w.i8(v); }
  void boolean(uint8_t v) { w.u8(v ? 1 : 0); }
  void u16(uint16_t v) { w.u16(v); }
  void u32(uint32_t v) { w.u32(v); }
  void u64(uint64_t v) { w.u64(v); }
  void f32(float v) { w.f32(v); }
  void f64(double v) { w.f64(v); }
  void str(const std::string& v) { w.string(v); }
  template <size_t N>
  void f64s(const boost::array<double, N>& a) {
    w.f64Array(a.data(), N);
  }
  void bytes(const std::vector<uint8_t>& v) { w.bytes(v.data(), v.size()); }
  void stamp(const ros::Time& t) {
    if (t.sec > static_cast<uint32_t>(std::numeric_limits<int32_t>::max())) {
      throw CdrError("stamp " + std::to_string(t.sec) +
                     " s does not fit in builtin_interfaces/Time (int32 seconds)");
    }
    w.i32(static_cast<int32_t>(t.sec));
    w.u32(t.nsec);
  }
  template <typename V, typename Fn>
  void seq(const V& v, size_t, Fn each) {
    w.u32(static_cast<uint32_t>(v.size()));
    for (const auto& e : v) each(e);
  }
};

template <class S, class M>
void header(S& s, M& h) {  // std_msgs/Header: stamp, frame_id (no seq in ROS 2)
  s.stamp(h.stamp);
  s.str(h.frame_id);
}
template <class S, class M>
void vector3(S& s, M& v) {
  s.f64(v.x);
  s.f64(v.y);
  s.f64(v.z);
}
template <class S, class M>
void quaternion(S& s, M& q) {
  s.f64(q.x);
  s.f64(q.y);
  s.f64(q.z);
  s.f64(q.w);
}
template <class S, class M>
void pose(S& s, M& p) {
  vector3(s, p.position);
  quaternion(s, p.orientation);
}
template <class S, class M>
void twist(S& s, M& t) {
  vector3(s, t.linear);
  vector3(s, t.angular);
}

template <class S, class M>
void imu(S& s, M& m) {
  header(s, m.header);
  quaternion(s, m.orientation);
  s.f64s(m.orientation_covariance);
  vector3(s, m.angular_velocity);
  s.f64s(m.angular_velocity_covariance);
  vector3(s, m.linear_acceleration);
  s.f64s(m.linear_acceleration_covariance);
}

template <class S, class M>
void pointCloud2(S& s, M& m) {
  header(s, m.header);
  s.u32(m.height);
  s.u32(m.width);
  // PointField: string name (>= 4 bytes), uint32 offset, uint8 datatype, uint32 count.
  s.seq(m.fields, 13, [&](auto& f) {
    s.str(f.name);
    s.u32(f.offset);
    s.u8(f.datatype);
    s.u32(f.count);
  });
  s.boolean(m.is_bigendian);
  s.u32(m.point_step);
  s.u32(m.row_step);
  s.bytes(m.data);
  s.boolean(m.is_dense);
}

template <class S, class M>
void image(S& s, M& m) {
  header(s, m.header);
  s.u32(m.height);
  s.u32(m.width);
  s.str(m.encoding);
  s.u8(m.is_bigendian);
  s.u32(m.step);
  s.bytes(m.data);
}

template <class S, class M>
void compressedImage(S& s, M& m) {
  header(s, m.header);
  s.str(m.format);
  s.bytes(m.data);
}

template <class S, class M>
void navSatFix(S& s, M& m) {
  header(s, m.header);
  s.i8(m.status.status);
  s.u16(m.status.service);
  s.f64(m.latitude);
  s.f64(m.longitude);
  s.f64(m.altitude);
  s.f64s(m.position_covariance);
  s.u8(m.position_covariance_type);
}

template <class S, class M>
void odometry(S& s, M& m) {
  header(s, m.header);
  s.str(m.child_frame_id);
  pose(s, m.pose.pose);
  s.f64s(m.pose.covariance);
  twist(s, m.twist.twist);
  s.f64s(m.twist.covariance);
}

template <class S, class M>
void twistStamped(S& s, M& m) {
  header(s, m.header);
  twist(s, m.twist);
}

template <class S, class M>
void poseStamped(S& s, M& m) {
  header(s, m.header);
  pose(s, m.pose);
}

template <class S, class M>
void poseWithCovarianceStamped(S& s, M& m) {
  header(s, m.header);
  pose(s, m.pose.pose);
  s.f64s(m.pose.covariance);
}

template <class S, class M>
void tfMessage(S& s, M& m) {
  // TransformStamped: Header (>= 12 bytes), string child_frame_id, 7 doubles.
  s.seq(m.transforms, 12 + 4 + 56, [&](auto& t) {
    header(s, t.header);
    s.str(t.child_frame_id);
    vector3(s, t.transform.translation);
    quaternion(s, t.transform.rotation);
  });
}

// Livox: the header is ROS-free here (stamp in ns).
void livoxHeader(In& s, LivoxCustomMsg& m) {
  ros::Time t;
  s.stamp(t);
  m.stamp = static_cast<sod_time_ns>(t.toNSec());
  s.str(m.frame_id);
}
void livoxHeader(Out& s, const LivoxCustomMsg& m) {
  if (m.stamp < 0) throw CdrError("negative Livox stamp");
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(m.stamp));
  s.stamp(t);
  s.str(m.frame_id);
}
template <class S, class M>
void livoxCustom(S& s, M& m) {
  livoxHeader(s, m);
  s.u64(m.timebase);
  s.u32(m.point_num);
  s.u8(m.lidar_id);
  for (int k = 0; k < 3; ++k) s.u8(m.rsvd[k]);
  // CustomPoint: uint32 offset_time, float32 x y z, uint8 reflectivity tag line (19 bytes).
  s.seq(m.points, 19, [&](auto& p) {
    s.u32(p.offset_time);
    s.f32(p.x);
    s.f32(p.y);
    s.f32(p.z);
    s.u8(p.reflectivity);
    s.u8(p.tag);
    s.u8(p.line);
  });
}

template <typename M, typename Fn>
void decodeWith(const uint8_t* data, size_t size, M& out, Fn layout) {
  CdrReader r(data, size);
  In in{r};
  out = M{};
  layout(in, out);
}

template <typename M, typename Fn>
std::vector<uint8_t> encodeWith(const M& msg, Fn layout, size_t payload_hint = 0) {
  CdrWriter w;
  w.reserve(payload_hint + 128);
  Out out{w};
  layout(out, msg);
  return w.take();
}

// ------------------------------------------------------------------ names and definitions
struct TypeInfo {
  MsgKind kind;
  const char* ros2;
  const char* ros1;
};
const TypeInfo kTypes[] = {
    {MsgKind::kImu, "sensor_msgs/msg/Imu", "sensor_msgs/Imu"},
    {MsgKind::kPointCloud2, "sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2"},
    {MsgKind::kImage, "sensor_msgs/msg/Image", "sensor_msgs/Image"},
    {MsgKind::kCompressedImage, "sensor_msgs/msg/CompressedImage", "sensor_msgs/CompressedImage"},
    {MsgKind::kNavSatFix, "sensor_msgs/msg/NavSatFix", "sensor_msgs/NavSatFix"},
    {MsgKind::kOdometry, "nav_msgs/msg/Odometry", "nav_msgs/Odometry"},
    {MsgKind::kTwistStamped, "geometry_msgs/msg/TwistStamped", "geometry_msgs/TwistStamped"},
    {MsgKind::kPoseStamped, "geometry_msgs/msg/PoseStamped", "geometry_msgs/PoseStamped"},
    {MsgKind::kPoseWithCovarianceStamped, "geometry_msgs/msg/PoseWithCovarianceStamped",
     "geometry_msgs/PoseWithCovarianceStamped"},
    {MsgKind::kTFMessage, "tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage"},
    {MsgKind::kLivoxCustomMsg, "livox_ros_driver2/msg/CustomMsg", "livox_ros_driver/CustomMsg"},
};

// Field lists of the public ROS 2 interface definitions (without comments), with the types they
// depend on.
struct Definition {
  const char* text;
  std::vector<const char*> deps;
};
const std::map<std::string, Definition>& definitions() {
  static const std::map<std::string, Definition> defs = {
      {"builtin_interfaces/msg/Time", {"int32 sec\nuint32 nanosec\n", {}}},
      {"std_msgs/msg/Header",
       {"builtin_interfaces/Time stamp\nstring frame_id\n", {"builtin_interfaces/msg/Time"}}},
      {"geometry_msgs/msg/Vector3", {"float64 x\nfloat64 y\nfloat64 z\n", {}}},
      {"geometry_msgs/msg/Point", {"float64 x\nfloat64 y\nfloat64 z\n", {}}},
      {"geometry_msgs/msg/Quaternion",
       {"float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n", {}}},
      {"geometry_msgs/msg/Pose",
       {"Point position\nQuaternion orientation\n",
        {"geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion"}}},
      {"geometry_msgs/msg/Twist",
       {"Vector3 linear\nVector3 angular\n", {"geometry_msgs/msg/Vector3"}}},
      {"geometry_msgs/msg/PoseWithCovariance",
       {"Pose pose\nfloat64[36] covariance\n", {"geometry_msgs/msg/Pose"}}},
      {"geometry_msgs/msg/TwistWithCovariance",
       {"Twist twist\nfloat64[36] covariance\n", {"geometry_msgs/msg/Twist"}}},
      {"geometry_msgs/msg/Transform",
       {"Vector3 translation\nQuaternion rotation\n",
        {"geometry_msgs/msg/Vector3", "geometry_msgs/msg/Quaternion"}}},
      {"geometry_msgs/msg/TransformStamped",
       {"std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
        {"std_msgs/msg/Header", "geometry_msgs/msg/Transform"}}},
      {"geometry_msgs/msg/PoseStamped",
       {"std_msgs/Header header\nPose pose\n", {"std_msgs/msg/Header", "geometry_msgs/msg/Pose"}}},
      {"geometry_msgs/msg/PoseWithCovarianceStamped",
       {"std_msgs/Header header\nPoseWithCovariance pose\n",
        {"std_msgs/msg/Header", "geometry_msgs/msg/PoseWithCovariance"}}},
      {"geometry_msgs/msg/TwistStamped",
       {"std_msgs/Header header\nTwist twist\n",
        {"std_msgs/msg/Header", "geometry_msgs/msg/Twist"}}},
      {"nav_msgs/msg/Odometry",
       {"std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n",
        {"std_msgs/msg/Header", "geometry_msgs/msg/PoseWithCovariance",
         "geometry_msgs/msg/TwistWithCovariance"}}},
      {"sensor_msgs/msg/Imu",
       {"std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n"
        "float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n"
        "float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n"
        "float64[9] linear_acceleration_covariance\n",
        {"std_msgs/msg/Header", "geometry_msgs/msg/Quaternion", "geometry_msgs/msg/Vector3"}}},
      {"sensor_msgs/msg/PointField",
       {"uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n"
        "uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\n"
        "uint8 datatype\nuint32 count\n",
        {}}},
      {"sensor_msgs/msg/PointCloud2",
       {"std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n"
        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        {"std_msgs/msg/Header", "sensor_msgs/msg/PointField"}}},
      {"sensor_msgs/msg/Image",
       {"std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n",
        {"std_msgs/msg/Header"}}},
      {"sensor_msgs/msg/CompressedImage",
       {"std_msgs/Header header\nstring format\nuint8[] data\n", {"std_msgs/msg/Header"}}},
      {"sensor_msgs/msg/NavSatStatus",
       {"int8 STATUS_NO_FIX=-1\nint8 STATUS_FIX=0\nint8 STATUS_SBAS_FIX=1\n"
        "int8 STATUS_GBAS_FIX=2\nint8 status\nuint16 SERVICE_GPS=1\nuint16 SERVICE_GLONASS=2\n"
        "uint16 SERVICE_COMPASS=4\nuint16 SERVICE_GALILEO=8\nuint16 service\n",
        {}}},
      {"sensor_msgs/msg/NavSatFix",
       {"std_msgs/Header header\nNavSatStatus status\nfloat64 latitude\nfloat64 longitude\n"
        "float64 altitude\nfloat64[9] position_covariance\n"
        "uint8 COVARIANCE_TYPE_UNKNOWN=0\nuint8 COVARIANCE_TYPE_APPROXIMATED=1\n"
        "uint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2\nuint8 COVARIANCE_TYPE_KNOWN=3\n"
        "uint8 position_covariance_type\n",
        {"std_msgs/msg/Header", "sensor_msgs/msg/NavSatStatus"}}},
      {"tf2_msgs/msg/TFMessage",
       {"geometry_msgs/TransformStamped[] transforms\n", {"geometry_msgs/msg/TransformStamped"}}},
      {"livox_ros_driver2/msg/CustomPoint",
       {"uint32 offset_time\nfloat32 x\nfloat32 y\nfloat32 z\nuint8 reflectivity\nuint8 tag\n"
        "uint8 line\n",
        {}}},
      {"livox_ros_driver2/msg/CustomMsg",
       {"std_msgs/Header header\nuint64 timebase\nuint32 point_num\nuint8 lidar_id\n"
        "uint8[3] rsvd\nCustomPoint[] points\n",
        {"std_msgs/msg/Header", "livox_ros_driver2/msg/CustomPoint"}}},
  };
  return defs;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool isIdentifier(const std::string& s) {
  if (s.empty() || !std::isalpha(static_cast<unsigned char>(s[0]))) return false;
  for (char c : s) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') return false;
  }
  return true;
}

}  // namespace

MsgKind kindOfType(const std::string& type) {
  for (const auto& t : kTypes) {
    if (type == t.ros2) return t.kind;
  }
  return MsgKind::kUnknown;
}

const char* ros2TypeName(MsgKind kind) {
  for (const auto& t : kTypes) {
    if (t.kind == kind) return t.ros2;
  }
  return "";
}

const char* ros1TypeName(MsgKind kind) {
  for (const auto& t : kTypes) {
    if (t.kind == kind) return t.ros1;
  }
  return "";
}

std::string checkTypeName(const std::string& type) {
  const std::string low = lower(type);
  for (const auto& t : kTypes) {
    if (type == t.ros2) return "";
    if (type == t.ros1) {
      return "'" + type + "' is a ROS 1 type name; a ROS 2 bag names it '" + t.ros2 + "'";
    }
    if (low == lower(t.ros2)) return "'" + type + "' is not '" + t.ros2 + "' (letter case)";
  }
  // package/msg/Name (ROS 2 also has srv and action interfaces; a topic carries messages).
  const size_t a = type.find('/');
  const size_t b = a == std::string::npos ? a : type.find('/', a + 1);
  const bool ok = b != std::string::npos && type.find('/', b + 1) == std::string::npos &&
                  isIdentifier(type.substr(0, a)) && type.substr(a + 1, b - a - 1) == "msg" &&
                  isIdentifier(type.substr(b + 1));
  if (!ok) return "'" + type + "' is not a ROS 2 message type name (package/msg/Name)";
  return "";
}

std::string messageDefinition(MsgKind kind) {
  const std::string root = ros2TypeName(kind);
  const auto& defs = definitions();
  if (!defs.count(root)) return "";
  std::string out = defs.at(root).text;
  // Dependencies once each, depth first in the order they are named.
  std::vector<std::string> order;
  std::set<std::string> seen{root};
  std::function<void(const std::string&)> visit = [&](const std::string& name) {
    for (const char* d : defs.at(name).deps) {
      if (!seen.insert(d).second) continue;
      order.push_back(d);
      visit(d);
    }
  };
  visit(root);
  for (const auto& d : order) {
    out += std::string(80, '=') + "\nMSG: " + d + "\n" + defs.at(d).text;
  }
  return out;
}

// ------------------------------------------------------------------ decoders and encoders
#define SUPERODOM_ROS2_CODEC(Type, layout, hint)                       \
  void decode(const uint8_t* data, size_t size, Type& out) {           \
    decodeWith(data, size, out, [](In& s, Type& m) { layout(s, m); }); \
  }                                                                    \
  std::vector<uint8_t> encode(const Type& msg) {                       \
    return encodeWith(                                                 \
        msg, [](Out& s, const Type& m) { layout(s, m); }, hint);       \
  }

SUPERODOM_ROS2_CODEC(sensor_msgs::Imu, imu, 0)
SUPERODOM_ROS2_CODEC(sensor_msgs::PointCloud2, pointCloud2, msg.data.size())
SUPERODOM_ROS2_CODEC(sensor_msgs::Image, image, msg.data.size())
SUPERODOM_ROS2_CODEC(sensor_msgs::CompressedImage, compressedImage, msg.data.size())
SUPERODOM_ROS2_CODEC(sensor_msgs::NavSatFix, navSatFix, 0)
SUPERODOM_ROS2_CODEC(nav_msgs::Odometry, odometry, 0)
SUPERODOM_ROS2_CODEC(geometry_msgs::TwistStamped, twistStamped, 0)
SUPERODOM_ROS2_CODEC(geometry_msgs::PoseStamped, poseStamped, 0)
SUPERODOM_ROS2_CODEC(geometry_msgs::PoseWithCovarianceStamped, poseWithCovarianceStamped, 0)
SUPERODOM_ROS2_CODEC(tf2_msgs::TFMessage, tfMessage, 80 * msg.transforms.size())
SUPERODOM_ROS2_CODEC(LivoxCustomMsg, livoxCustom, 20 * msg.points.size())

#undef SUPERODOM_ROS2_CODEC

void decodeView(const uint8_t* data, size_t size, PointCloud2View& out) {
  // The layout of pointCloud2() above, with the data left in place.
  CdrReader r(data, size);
  In s{r};
  out = PointCloud2View{};
  ros::Time stamp;
  std::string frame;
  s.stamp(stamp);
  s.str(frame);
  out.stamp = static_cast<sod_time_ns>(stamp.toNSec());
  s.u32(out.height);
  s.u32(out.width);
  out.fields.resize(r.sequenceLength(13));
  for (auto& f : out.fields) {
    s.str(f.name);
    s.u32(f.offset);
    s.u8(f.datatype);
    s.u32(f.count);
  }
  out.is_bigendian = r.u8() != 0;
  s.u32(out.point_step);
  s.u32(out.row_step);
  uint32_t n = 0;
  out.data = r.bytes(n);
  out.data_size = n;
  r.u8();  // is_dense
}

void decodeView(const uint8_t* data, size_t size, rosmsg::ImageView& out) {
  // The layout of image() above, with the pixels left in place.
  CdrReader r(data, size);
  In s{r};
  out = rosmsg::ImageView{};
  ros::Time stamp;
  std::string frame;
  s.stamp(stamp);
  s.str(frame);
  out.stamp = static_cast<sod_time_ns>(stamp.toNSec());
  s.u32(out.height);
  s.u32(out.width);
  s.str(out.encoding);
  out.is_bigendian = r.u8() != 0;
  s.u32(out.step);
  uint32_t n = 0;
  out.data = r.bytes(n);
  out.size = n;
}

}  // namespace superodom::ros2
