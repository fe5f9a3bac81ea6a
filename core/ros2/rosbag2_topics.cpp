#include "core/ros2/rosbag2_topics.h"

#include "core/io/ros_message_convert.h"
#include "core/io/source.h"
#include "core/ros2/ros2_messages.h"
#include "core/ros2/rosbag2_reader.h"

namespace superodom::ros2 {
namespace {

std::unique_ptr<Rosbag2Reader> openBag(const std::string& bag) {
  try {
    return std::make_unique<Rosbag2Reader>(bag);
  } catch (const BagFormatError& e) {
    throw SourceError(e.what());
  }
}

std::string topicList(const Rosbag2Reader& r) {
  std::string s;
  for (const auto& t : r.topics()) s += (s.empty() ? "" : ", ") + t.name + " (" + t.type + ")";
  return s.empty() ? "none" : s;
}

template <typename P>
void setPose(const P& pose, BagPose& out) {
  out.p = {pose.position.x, pose.position.y, pose.position.z};
  const auto& o = pose.orientation;
  out.q = Eigen::Quaterniond(o.w, o.x, o.y, o.z);
}

template <typename H>
void setHeader(const H& h, sod_time_ns log_time, BagPose& out) {
  out.stamp = rosmsg::stampNs(h.stamp);
  out.log_time = log_time;
  out.frame = h.frame_id;
}

}  // namespace

std::vector<BagTopicSummary> listRos2Topics(const std::string& bag) {
  const auto r = openBag(bag);
  std::vector<BagTopicSummary> out;
  for (const auto& t : r->topics()) {
    out.push_back({t.name, t.type, t.messages, t.messages ? t.first_log_time : 0,
                   t.messages ? t.last_log_time : 0});
  }
  return out;
}

void forEachRos2Message(const std::string& bag, const std::vector<std::string>& topics,
                        const std::function<bool(const BagTopicMessage&)>& fn) {
  const auto r = openBag(bag);
  std::vector<size_t> sel;
  for (const auto& name : topics) {
    const int idx = r->topicIndex(name);
    if (idx < 0) {
      throw SourceError(bag + ": topic " + name + " is not in the bag; it has: " + topicList(*r));
    }
    const std::string bad = checkTopicType(r->topics()[idx]);
    if (!bad.empty()) throw SourceError(bag + ": topic " + name + ": " + bad);
    sel.push_back(static_cast<size_t>(idx));
  }
  r->select(sel, INT64_MIN, INT64_MAX);
  StorageMessage m;
  uint64_t index = 0;
  while (true) {
    try {
      if (!r->next(m)) break;
    } catch (const BagFormatError& e) {
      throw SourceError(e.what());
    }
    const StorageTopic& t = r->topics()[m.topic];
    BagTopicMessage out;
    out.topic = t.name;
    out.type = t.type;
    out.log_time = m.log_time;
    try {
      switch (kindOfType(t.type)) {
        case MsgKind::kTFMessage: {
          tf2_msgs::TFMessage msg;
          decode(m.data, m.size, msg);
          for (const auto& ts : msg.transforms) {
            BagTransform bt;
            bt.topic = t.name;
            bt.stamp = rosmsg::stampNs(ts.header.stamp);
            bt.log_time = m.log_time;
            bt.parent = ts.header.frame_id;
            bt.child = ts.child_frame_id;
            const auto& tr = ts.transform.translation;
            const auto& q = ts.transform.rotation;
            bt.translation = {tr.x, tr.y, tr.z};
            bt.rotation = Eigen::Quaterniond(q.w, q.x, q.y, q.z);
            out.transforms.push_back(std::move(bt));
          }
          break;
        }
        case MsgKind::kPoseStamped: {
          geometry_msgs::PoseStamped msg;
          decode(m.data, m.size, msg);
          setHeader(msg.header, m.log_time, out.pose);
          setPose(msg.pose, out.pose);
          out.has_pose = true;
          break;
        }
        case MsgKind::kPoseWithCovarianceStamped: {
          geometry_msgs::PoseWithCovarianceStamped msg;
          decode(m.data, m.size, msg);
          setHeader(msg.header, m.log_time, out.pose);
          setPose(msg.pose.pose, out.pose);
          out.has_pose = true;
          break;
        }
        case MsgKind::kOdometry: {
          nav_msgs::Odometry msg;
          decode(m.data, m.size, msg);
          setHeader(msg.header, m.log_time, out.pose);
          out.pose.child = msg.child_frame_id;
          setPose(msg.pose.pose, out.pose);
          out.has_pose = true;
          break;
        }
        default:
          break;
      }
    } catch (const CdrError& e) {
      throw SourceError(r->lastPosition() + ": message " + std::to_string(index) + " on " + t.name +
                        " (" + t.type + ") does not decode: " + e.what());
    }
    ++index;
    if (!fn(out)) break;
  }
}

std::vector<BagPose> readRos2Poses(const std::string& bag, const std::string& topic) {
  std::vector<BagPose> out;
  forEachRos2Message(bag, {topic}, [&](const BagTopicMessage& m) {
    if (!m.has_pose) {
      throw SourceError(bag + ": topic " + topic + " has type " + m.type +
                        ", not geometry_msgs/msg/PoseStamped, "
                        "geometry_msgs/msg/PoseWithCovarianceStamped or nav_msgs/msg/Odometry");
    }
    out.push_back(m.pose);
    return true;
  });
  return out;
}

std::vector<BagTransform> readRos2Transforms(const std::string& bag,
                                             const std::vector<std::string>& topics) {
  std::vector<std::string> present;
  {
    const auto r = openBag(bag);
    for (const auto& t : topics) {
      const int idx = r->topicIndex(t);
      if (idx < 0) continue;
      if (kindOfType(r->topics()[idx].type) != MsgKind::kTFMessage) {
        throw SourceError(bag + ": topic " + t + " has type " + r->topics()[idx].type +
                          ", not tf2_msgs/msg/TFMessage");
      }
      present.push_back(t);
    }
    if (present.empty()) {
      std::string want;
      for (const auto& t : topics) want += (want.empty() ? "" : ", ") + t;
      throw SourceError(bag + ": none of the TF topics " + want +
                        " is in the bag; it has: " + topicList(*r));
    }
  }
  std::vector<BagTransform> out;
  forEachRos2Message(bag, present, [&](const BagTopicMessage& m) {
    out.insert(out.end(), m.transforms.begin(), m.transforms.end());
    return true;
  });
  return out;
}

namespace {

// Every message of `topic` decoded as Msg (the topic's type must be `kind`).
template <typename Msg, typename Fn>
void forEachDecoded(const std::string& bag, const std::string& topic, Fn fn) {
  const auto r = openBag(bag);
  const int idx = r->topicIndex(topic);
  r->select({static_cast<size_t>(idx)}, INT64_MIN, INT64_MAX);
  StorageMessage m;
  uint64_t index = 0;
  while (true) {
    try {
      if (!r->next(m)) break;
    } catch (const BagFormatError& e) {
      throw SourceError(e.what());
    }
    Msg msg;
    try {
      decode(m.data, m.size, msg);
    } catch (const CdrError& e) {
      throw SourceError(r->lastPosition() + ": message " + std::to_string(index) + " on " + topic +
                        " does not decode: " + e.what());
    }
    fn(msg, index++);
  }
}

// The type of `topic`, checked to be a ROS 2 name; SourceError when the bag does not have it.
std::string topicType(const std::string& bag, const std::string& topic) {
  const auto r = openBag(bag);
  const int idx = r->topicIndex(topic);
  if (idx < 0) {
    throw SourceError(bag + ": topic " + topic + " is not in the bag; it has: " + topicList(*r));
  }
  const std::string& type = r->topics()[idx].type;
  const std::string bad = checkTopicType(r->topics()[idx]);
  if (!bad.empty()) throw SourceError(bag + ": topic " + topic + ": " + bad);
  return type;
}

}  // namespace

std::vector<StampedPose> readPoseTrajectory(const std::string& bag, const std::string& topic) {
  const MsgKind kind = kindOfType(topicType(bag, topic));
  std::vector<StampedPose> out;
  StampedPose sp;
  std::string why;
  auto add = [&](bool ok, uint64_t index) {
    if (!ok) {
      throw SourceError(bag + ": message " + std::to_string(index) + " on " + topic +
                        " is not a usable pose: " + why);
    }
    out.push_back(sp);
  };
  if (kind == MsgKind::kPoseStamped) {
    forEachDecoded<geometry_msgs::PoseStamped>(bag, topic, [&](const auto& m, uint64_t i) {
      add(rosmsg::fromPoseStamped(m, sp, why), i);
    });
  } else if (kind == MsgKind::kPoseWithCovarianceStamped) {
    forEachDecoded<geometry_msgs::PoseWithCovarianceStamped>(
        bag, topic, [&](const auto& m, uint64_t i) {
          add(rosmsg::fromPoseWithCovarianceStamped(m, sp, why), i);
        });
  } else if (kind == MsgKind::kOdometry) {
    forEachDecoded<nav_msgs::Odometry>(bag, topic, [&](const auto& m, uint64_t i) {
      add(rosmsg::fromOdometryPose(m, sp, why), i);
    });
  } else {
    throw SourceError(bag + ": topic " + topic + " has type " + topicType(bag, topic) +
                      "; a trajectory needs geometry_msgs/msg/PoseStamped, "
                      "geometry_msgs/msg/PoseWithCovarianceStamped or nav_msgs/msg/Odometry (or "
                      "a TF chain, TOPIC:PARENT.CHILD)");
  }
  return out;
}

std::vector<StampedTransform> readTransforms(const std::string& bag, const std::string& topic) {
  const std::string type = topicType(bag, topic);
  if (kindOfType(type) != MsgKind::kTFMessage) {
    throw SourceError(bag + ": topic " + topic + " has type " + type +
                      ", expected tf2_msgs/msg/TFMessage");
  }
  std::vector<StampedTransform> out;
  std::string why;
  forEachDecoded<tf2_msgs::TFMessage>(bag, topic, [&](const tf2_msgs::TFMessage& m, uint64_t i) {
    if (!rosmsg::fromTfMessage(m, out, why)) {
      throw SourceError(bag + ": message " + std::to_string(i) + " on " + topic +
                        " is not usable: " + why);
    }
  });
  return out;
}

}  // namespace superodom::ros2
