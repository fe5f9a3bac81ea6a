// The other side of `superodom ros2` in its tests: a ROS 2 peer over Cyclone DDS (core/dds, no
// rclcpp) on the loopback interface, in the domain the test chose. It replays a ROS 1 bag's
// messages as ROS 2 samples at the bag's pace, and records what the node publishes.
//
//   ros2_peer --domain N --bag BAG --publish /imu/data [--publish /velodyne_points=/points ...]
//             [--stop TOPIC:SECONDS] [--wait-for TOPIC ...] [--rate R] [--duration S]
//             [--reliable] --record DIR [--linger S]
//
//  --publish BAGTOPIC[=TOPIC]  publish the bag topic's messages (as TOPIC); repeatable, a bag
//                              topic may be published under several names
//  --stop TOPIC:S              TOPIC's writer is deleted S seconds into the bag (no publisher)
//  --wait-for TOPIC            before playing, wait (up to 60 s) until TOPIC's writer has
//                              matched a reader; default: every published topic
//  --record DIR                DIR/odometry.csv (stamp_ns,x,y,z,qx,qy,qz,qw,frame,child,
//                              cov_xx,cov_yawyaw), DIR/tf.csv, DIR/tf_static.csv,
//                              DIR/diagnostics.jsonl, DIR/counts.json; the recorder waits for
//                              the node's odometry writer before playing
//  --linger S                  keep recording S seconds after the last message (default 2)
// Prints "playing" when it starts, "done N" with the messages published.
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/dds/dds_transport.h"
#include "core/dds/ros2_convert.h"

namespace {

using namespace superodom::dds;
using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

struct Args {
  uint32_t domain = 0;
  std::string bag;
  std::vector<std::pair<std::string, std::string>> publish;  // bag topic -> published topic
  std::map<std::string, double> stop;                        // published topic -> bag seconds
  std::vector<std::string> wait_for;
  double rate = 1.0;
  double duration = 0.0;  // 0: the whole bag
  std::string record;
  double linger = 2.0;
};

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "ros2_peer: " << why << "\n";
  std::exit(2);
}

Args parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) usage(k + " needs a value");
      return argv[++i];
    };
    if (k == "--domain") {
      a.domain = static_cast<uint32_t>(std::stoul(next()));
    } else if (k == "--bag") {
      a.bag = next();
    } else if (k == "--publish") {
      const std::string v = next();
      const size_t eq = v.find('=');
      a.publish.emplace_back(v.substr(0, eq), eq == std::string::npos ? v : v.substr(eq + 1));
    } else if (k == "--stop") {
      const std::string v = next();
      const size_t c = v.rfind(':');
      if (c == std::string::npos) usage("--stop TOPIC:SECONDS");
      a.stop[v.substr(0, c)] = std::stod(v.substr(c + 1));
    } else if (k == "--wait-for") {
      a.wait_for.push_back(next());
    } else if (k == "--rate") {
      a.rate = std::stod(next());
    } else if (k == "--duration") {
      a.duration = std::stod(next());
    } else if (k == "--record") {
      a.record = next();
    } else if (k == "--linger") {
      a.linger = std::stod(next());
    } else {
      usage("unknown argument " + k);
    }
  }
  if (a.bag.empty() || a.publish.empty()) usage("--bag and --publish are required");
  return a;
}

// A writer of whichever ROS 2 type the bag topic carries. Reliable with a deep history, so that
// the node's reader decides the delivery: a reliable writer serves best-effort and reliable
// readers alike.
struct Out {
  std::string topic;
  std::string type;  // ROS 1 type of the bag topic
  std::unique_ptr<Writer> writer;
  uint64_t written = 0;
};

const dds_topic_descriptor_t* descriptorFor(const std::string& ros1_type) {
  if (ros1_type == "sensor_msgs/Imu") return &sensor_msgs_msg_dds__Imu__desc;
  if (ros1_type == "sensor_msgs/PointCloud2") return &sensor_msgs_msg_dds__PointCloud2__desc;
  if (ros1_type == "sensor_msgs/Image") return &sensor_msgs_msg_dds__Image__desc;
  if (ros1_type == "sensor_msgs/NavSatFix") return &sensor_msgs_msg_dds__NavSatFix__desc;
  if (ros1_type == "nav_msgs/Odometry") return &nav_msgs_msg_dds__Odometry__desc;
  if (ros1_type == "geometry_msgs/TwistStamped") return &geometry_msgs_msg_dds__TwistStamped__desc;
  return nullptr;
}

bool write(Out& o, const rosbag::MessageInstance& m) {
  const std::string& t = o.type;
  bool ok = false;
  if (t == "sensor_msgs/Imu")
    ok = o.writer->write(ImuView(*m.instantiate<sensor_msgs::Imu>()).sample());
  else if (t == "sensor_msgs/PointCloud2")
    ok = o.writer->write(PointCloud2View(*m.instantiate<sensor_msgs::PointCloud2>()).sample());
  else if (t == "sensor_msgs/Image")
    ok = o.writer->write(ImageView(*m.instantiate<sensor_msgs::Image>()).sample());
  else if (t == "sensor_msgs/NavSatFix")
    ok = o.writer->write(NavSatFixView(*m.instantiate<sensor_msgs::NavSatFix>()).sample());
  else if (t == "nav_msgs/Odometry")
    ok = o.writer->write(OdometryView(*m.instantiate<nav_msgs::Odometry>()).sample());
  else if (t == "geometry_msgs/TwistStamped")
    ok = o.writer->write(TwistStampedView(*m.instantiate<geometry_msgs::TwistStamped>()).sample());
  if (ok) ++o.written;
  return ok;
}

int64_t stampNs(const std_msgs_msg_dds__Header_& h) {
  return static_cast<int64_t>(h.stamp.sec) * 1000000000 + h.stamp.nanosec;
}

// What the node publishes, as the test reads it back.
class Recorder {
 public:
  Recorder(Participant& p, const std::string& dir) : dir_(dir) {
    const QosProfile deep{QosProfile::Reliability::kReliable, QosProfile::Durability::kVolatile,
                          1000};
    odom_ = std::make_unique<Reader>(
        p, &nav_msgs_msg_dds__Odometry__desc, "/odometry", deep,
        [this](const void* s, const dds_sample_info_t&) {
          const auto* o = static_cast<const nav_msgs_msg_dds__Odometry_*>(s);
          std::ostringstream l;
          l.precision(17);
          const auto& P = o->pose.pose;
          l << stampNs(o->header) << "," << P.position.x << "," << P.position.y << ","
            << P.position.z << "," << P.orientation.x << "," << P.orientation.y << ","
            << P.orientation.z << "," << P.orientation.w << "," << o->header.frame_id << ","
            << o->child_frame_id << "," << o->pose.covariance[0] << "," << o->pose.covariance[35];
          std::lock_guard<std::mutex> lk(mu_);
          odom_lines_.push_back(l.str());
        });
    tf_ = std::make_unique<Reader>(
        p, &tf2_msgs_msg_dds__TFMessage__desc, "/tf", QosProfile::tf(),
        [this](const void* s, const dds_sample_info_t&) { tfLines(s, tf_lines_); });
    // Transient local: the static transforms sent before this reader existed still arrive.
    tf_static_ = std::make_unique<Reader>(
        p, &tf2_msgs_msg_dds__TFMessage__desc, "/tf_static", QosProfile::tfStatic(),
        [this](const void* s, const dds_sample_info_t&) { tfLines(s, tf_static_lines_); });
    diag_ = std::make_unique<Reader>(
        p, &diagnostic_msgs_msg_dds__DiagnosticArray__desc, "/diagnostics", deep,
        [this](const void* s, const dds_sample_info_t&) {
          const auto* a = static_cast<const diagnostic_msgs_msg_dds__DiagnosticArray_*>(s);
          json j = json::array();
          for (uint32_t i = 0; i < a->status._length; ++i) {
            const auto& st = a->status._buffer[i];
            json values = json::object();
            for (uint32_t k = 0; k < st.values._length; ++k)
              values[st.values._buffer[k].key] = st.values._buffer[k].value;
            j.push_back({{"name", st.name},
                         {"level", st.level},
                         {"message", st.message},
                         {"values", values}});
          }
          std::lock_guard<std::mutex> lk(mu_);
          diag_lines_.push_back(j.dump());
        });
    path_ = std::make_unique<Reader>(
        p, &nav_msgs_msg_dds__Path__desc, "/superodom/path",
        QosProfile{QosProfile::Reliability::kReliable, QosProfile::Durability::kTransientLocal, 1},
        [this](const void* s, const dds_sample_info_t&) {
          std::lock_guard<std::mutex> lk(mu_);
          ++paths_;
          path_poses_ = static_cast<const nav_msgs_msg_dds__Path_*>(s)->poses._length;
        });
  }
  Reader& odometry() { return *odom_; }

  void write() {
    // Stop the listeners first: nothing is appended while the files are written.
    odom_.reset();
    tf_.reset();
    tf_static_.reset();
    diag_.reset();
    path_.reset();
    auto lines = [&](const std::string& name, const std::vector<std::string>& v) {
      std::ofstream f(dir_ + "/" + name);
      for (const auto& l : v) f << l << "\n";
    };
    lines("odometry.csv", odom_lines_);
    lines("tf.csv", tf_lines_);
    lines("tf_static.csv", tf_static_lines_);
    lines("diagnostics.jsonl", diag_lines_);
    std::ofstream(dir_ + "/counts.json") << json{{"odometry", odom_lines_.size()},
                                                 {"tf", tf_lines_.size()},
                                                 {"tf_static", tf_static_lines_.size()},
                                                 {"diagnostics", diag_lines_.size()},
                                                 {"path", paths_},
                                                 {"path_poses", path_poses_}}
                                                .dump()
                                         << "\n";
  }

 private:
  void tfLines(const void* s, std::vector<std::string>& out) {
    const auto* m = static_cast<const tf2_msgs_msg_dds__TFMessage_*>(s);
    std::lock_guard<std::mutex> lk(mu_);
    for (uint32_t i = 0; i < m->transforms._length; ++i) {
      const auto& t = m->transforms._buffer[i];
      std::ostringstream l;
      l.precision(17);
      l << stampNs(t.header) << "," << t.header.frame_id << "," << t.child_frame_id << ","
        << t.transform.translation.x << "," << t.transform.translation.y << ","
        << t.transform.translation.z;
      out.push_back(l.str());
    }
  }

  std::string dir_;
  std::mutex mu_;
  std::vector<std::string> odom_lines_, tf_lines_, tf_static_lines_, diag_lines_;
  uint64_t paths_ = 0, path_poses_ = 0;
  std::unique_ptr<Reader> odom_, tf_, tf_static_, diag_, path_;
};

}  // namespace

int main(int argc, char** argv) {
  const Args a = parse(argc, argv);
  try {
    rosbag::Bag bag(a.bag, rosbag::bagmode::Read);
    Participant p(a.domain);
    std::unique_ptr<Recorder> rec;
    if (!a.record.empty()) rec = std::make_unique<Recorder>(p, a.record);

    // One writer per published name, of the bag topic's type.
    std::map<std::string, std::string> bag_types;
    {
      rosbag::View all(bag);
      for (const auto* c : all.getConnections()) bag_types[c->topic] = c->datatype;
    }
    std::vector<std::unique_ptr<Out>> outs;
    std::multimap<std::string, Out*> by_bag_topic;
    std::vector<std::string> bag_topics;
    for (const auto& [from, to] : a.publish) {
      const auto t = bag_types.find(from);
      if (t == bag_types.end()) usage("the bag has no topic " + from);
      const dds_topic_descriptor_t* desc = descriptorFor(t->second);
      if (!desc) usage(from + ": type " + t->second + " is not supported");
      auto o = std::make_unique<Out>();
      o->topic = to;
      o->type = t->second;
      o->writer = std::make_unique<Writer>(
          p, desc, to,
          QosProfile{QosProfile::Reliability::kReliable, QosProfile::Durability::kVolatile, 2000});
      by_bag_topic.emplace(from, o.get());
      bag_topics.push_back(from);
      outs.push_back(std::move(o));
    }

    // Discovery, bounded: the node's readers, and the node's odometry writer for the recorder.
    const auto deadline = Clock::now() + std::chrono::seconds(60);
    auto matched = [&] {
      for (const auto& o : outs) {
        const bool wanted = a.wait_for.empty() || std::find(a.wait_for.begin(), a.wait_for.end(),
                                                            o->topic) != a.wait_for.end();
        if (wanted && o->writer->matchedReaders() == 0) return false;
      }
      return !rec || rec->odometry().matchedWriters() > 0;
    };
    while (!matched() && Clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (!matched()) {
      std::cerr << "ros2_peer: the node's endpoints did not match within 60 s\n";
      return 3;
    }
    // Discovery is symmetric but not simultaneous: give the readers' side a moment.
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    std::cout << "playing" << std::endl;

    rosbag::View view(bag, rosbag::TopicQuery(bag_topics));
    const ros::Time t0 = view.getBeginTime();
    const auto wall0 = Clock::now();
    uint64_t n = 0;
    for (const rosbag::MessageInstance& m : view) {
      const double bag_s = (m.getTime() - t0).toSec();
      if (a.duration > 0 && bag_s > a.duration) break;
      std::this_thread::sleep_until(wall0 + std::chrono::duration_cast<Clock::duration>(
                                                std::chrono::duration<double>(bag_s / a.rate)));
      const auto range = by_bag_topic.equal_range(m.getTopic());
      for (auto it = range.first; it != range.second; ++it) {
        Out& o = *it->second;
        if (!o.writer) continue;
        const auto s = a.stop.find(o.topic);
        if (s != a.stop.end() && bag_s >= s->second) {
          o.writer.reset();  // the publisher leaves
          continue;
        }
        if (write(o, m)) ++n;
      }
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(a.linger));
    if (rec) rec->write();
    std::cout << "done " << n << std::endl;
    for (const auto& o : outs) std::cout << o->topic << " " << o->written << std::endl;
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "ros2_peer: " << e.what() << "\n";
    return 1;
  }
}
