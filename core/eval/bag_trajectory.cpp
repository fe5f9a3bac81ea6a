#include "core/eval/bag_trajectory.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <stdexcept>

#include "core/io/rosbag_source.h"
#include "core/ros2/rosbag2_reader.h"
#include "core/ros2/rosbag2_topics.h"

namespace superodom {
namespace {

bool endsWith(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

bool isRos1Bag(const std::string& p) { return endsWith(p, ".bag"); }

// A ROS 1 .bag, a ROS 2 .mcap / .db3 file, or a ROS 2 bag directory (with metadata.yaml). Files
// are recognised by name, so that a missing one is reported by its reader.
bool isBagPath(const std::string& p) {
  if (isRos1Bag(p) || endsWith(p, ".mcap") || endsWith(p, ".db3")) return true;
  std::error_code ec;
  return std::filesystem::is_directory(p, ec) && ros2::isRos2Bag(p);
}

// The pose checks of core/io's ROS 1 conversions (ros_message_convert), for the ROS 2 reader's
// plain poses: finite position, quaternion of norm >= 1e-9, normalised.
bool usablePose(const Eigen::Vector3d& p, const Eigen::Quaterniond& q_in, Eigen::Quaterniond& q,
                std::string& why) {
  if (!p.allFinite()) {
    why = "non-finite position";
    return false;
  }
  const double n = q_in.norm();
  if (!std::isfinite(n) || n < 1e-9) {
    why = "orientation quaternion of norm " + std::to_string(n) + " (zero or non-finite)";
    return false;
  }
  q = Eigen::Quaterniond(q_in.coeffs() / n);
  return true;
}

const std::string kRos2PoseTypes[] = {"geometry_msgs/msg/PoseStamped",
                                      "geometry_msgs/msg/PoseWithCovarianceStamped",
                                      "nav_msgs/msg/Odometry"};

// The type of `topic` in a ROS 2 bag; throws with the bag's topics when it is absent.
std::string ros2TopicType(const std::vector<ros2::BagTopicSummary>& topics, const std::string& bag,
                          const std::string& topic) {
  std::string list;
  for (const auto& t : topics) {
    if (t.topic == topic) return t.type;
    list += (list.empty() ? "" : ", ") + t.topic + " (" + t.type + ")";
  }
  throw SourceError(bag + ": topic " + topic +
                    " is not in the bag; it has: " + (list.empty() ? "none" : list));
}

std::vector<StampedPose> readRos2PoseTopic(const std::string& bag, const std::string& topic) {
  const std::string type = ros2TopicType(ros2::listRos2Topics(bag), bag, topic);
  if (std::find(std::begin(kRos2PoseTypes), std::end(kRos2PoseTypes), type) ==
      std::end(kRos2PoseTypes)) {
    throw SourceError(bag + ": topic " + topic + " has type " + type + "; a trajectory needs " +
                      kRos2PoseTypes[0] + ", " + kRos2PoseTypes[1] + " or " + kRos2PoseTypes[2] +
                      " (or a TF chain, TOPIC:PARENT.CHILD)");
  }
  std::vector<StampedPose> out;
  for (const auto& bp : ros2::readRos2Poses(bag, topic)) {
    StampedPose sp;
    sp.t = bp.stamp;
    sp.p = bp.p;
    std::string why;
    if (!usablePose(bp.p, bp.q, sp.q, why)) {
      throw SourceError(bag + ": message " + std::to_string(out.size()) + " on " + topic +
                        " is not a usable pose: " + why);
    }
    out.push_back(sp);
  }
  return out;
}

// Fills `tree` from the TF topics of a ROS 2 bag (static_topic may be empty).
void addRos2Transforms(const std::string& bag, const std::string& topic,
                       const std::string& static_topic, TfTree& tree) {
  std::vector<std::string> topics{topic};
  if (!static_topic.empty()) topics.push_back(static_topic);
  for (const auto& bt : ros2::readRos2Transforms(bag, topics)) {
    StampedTransform st;
    st.t = bt.stamp;
    st.parent = bt.parent;
    st.child = bt.child;
    st.p = bt.translation;
    std::string why;
    if (st.parent.empty() || st.child.empty()) {
      why = "a transform with an empty frame id ('" + st.parent + "' -> '" + st.child + "')";
    } else if (!usablePose(bt.translation, bt.rotation, st.q, why)) {
      why = st.parent + " -> " + st.child + ": " + why;
    }
    if (!why.empty())
      throw SourceError(bag + ": a transform on " + bt.topic + " is not usable: " + why);
    tree.add(st, bt.topic == static_topic);
  }
}

// tf2 drops a leading '/' of a frame id (ROS 1 tf used "/odom").
std::string stripSlash(const std::string& frame) {
  return !frame.empty() && frame[0] == '/' ? frame.substr(1) : frame;
}

const char* kSyntax = "BAG:TOPIC or BAG:/tf:PARENT.CHILD";

// T_a_b * T_b_c.
StampedPose compose(const StampedPose& ab, const StampedPose& bc) {
  StampedPose ac;
  ac.t = ab.t;
  ac.p = ab.q * bc.p + ab.p;
  ac.q = (ab.q * bc.q).normalized();
  return ac;
}

StampedPose inverse(const StampedPose& ab) {
  StampedPose ba;
  ba.t = ab.t;
  ba.q = ab.q.conjugate();
  ba.p = -(ba.q * ab.p);
  return ba;
}

std::string frameList(const std::set<std::string>& frames) {
  std::string s;
  size_t n = 0;
  for (const auto& f : frames) {
    if (n++ == 20) {
      s += ", ...";
      break;
    }
    s += (s.empty() ? "" : ", ") + f;
  }
  return s.empty() ? "(none)" : s;
}

}  // namespace

std::optional<BagTrajectorySpec> parseBagTrajectorySpec(const std::string& text) {
  for (size_t k = text.find(':'); k != std::string::npos; k = text.find(':', k + 1)) {
    const std::string bag = text.substr(0, k);
    if (!isBagPath(bag)) continue;
    BagTrajectorySpec spec;
    spec.bag = bag;
    const std::string rest = text.substr(k + 1);
    const size_t c = rest.find(':');
    if (c == std::string::npos) {
      spec.topic = rest;
      if (spec.topic.empty()) {
        throw std::invalid_argument("'" + text + "': no topic after the bag (expected " +
                                    std::string(kSyntax) + ")");
      }
      return spec;
    }
    // TF_TOPIC:PARENT.CHILD[:STATIC], as evo's tf_id splits it.
    spec.tf = true;
    spec.topic = rest.substr(0, c);
    std::string frames = rest.substr(c + 1);
    const size_t s = frames.rfind(':');
    if (s != std::string::npos) {
      spec.static_topic = frames.substr(s + 1);
      frames = frames.substr(0, s);
      if (spec.static_topic.empty()) {
        throw std::invalid_argument("'" + text + "': empty static TF topic after the frames");
      }
    }
    const size_t dot = frames.find('.');
    if (dot != std::string::npos) {
      spec.parent = frames.substr(0, dot);
      spec.child = frames.substr(dot + 1);
    }
    if (spec.topic.empty() || spec.parent.empty() || spec.child.empty()) {
      throw std::invalid_argument("'" + text +
                                  "': a TF trajectory is BAG:TF_TOPIC:PARENT.CHILD (e.g. "
                                  "run.bag:/tf:odom.base_link), with an optional :STATIC_TOPIC");
    }
    return spec;
  }
  if (isBagPath(text)) {
    throw std::invalid_argument("'" + text + "' is a bag: name the trajectory in it as " +
                                std::string(kSyntax));
  }
  return std::nullopt;
}

void TfTree::add(const StampedTransform& in, bool is_static) {
  StampedTransform tf = in;
  tf.parent = stripSlash(tf.parent);
  tf.child = stripSlash(tf.child);
  auto [it, inserted] = edges_.try_emplace(tf.child);
  Edge& e = it->second;
  if (inserted) {
    e.parent = tf.parent;
    e.is_static = is_static;
  } else if (e.parent != tf.parent) {
    throw std::invalid_argument("frame '" + tf.child + "' has two parents in the TF tree: '" +
                                e.parent + "' and '" + tf.parent + "'");
  } else if (e.is_static != is_static) {
    throw std::invalid_argument("the transform " + tf.parent + " -> " + tf.child +
                                " is both static and dynamic");
  }
  if (is_static) {
    e.fixed = tf;
    return;
  }
  auto pos = std::lower_bound(e.samples.begin(), e.samples.end(), tf.t,
                              [](const StampedTransform& a, sod_time_ns t) { return a.t < t; });
  if (pos != e.samples.end() && pos->t == tf.t) return;  // repeated stamp: tf2 keeps the first
  e.samples.insert(pos, tf);
}

size_t TfTree::frameCount() const {
  std::set<std::string> frames;
  for (const auto& [child, e] : edges_) {
    frames.insert(child);
    frames.insert(e.parent);
  }
  return frames.size();
}

std::vector<StampedPose> TfTree::chain(const std::string& parent_in,
                                       const std::string& child_in) const {
  const std::string parent = stripSlash(parent_in), child = stripSlash(child_in);
  std::set<std::string> frames;
  for (const auto& [c, e] : edges_) {
    frames.insert(c);
    frames.insert(e.parent);
  }
  for (const auto* f : {&parent, &child}) {
    if (!frames.count(*f)) {
      throw std::invalid_argument("frame '" + *f + "' is not in the TF tree; it has " +
                                  frameList(frames));
    }
  }
  if (parent == child)
    throw std::invalid_argument("parent and child frame are both '" + parent + "'");
  // Frames from f up to its root; a cycle (only possible with bad data) is refused.
  auto up = [&](const std::string& f) {
    std::vector<std::string> path{f};
    for (auto it = edges_.find(f); it != edges_.end(); it = edges_.find(path.back())) {
      path.push_back(it->second.parent);
      if (path.size() > edges_.size() + 1) {
        throw std::invalid_argument("the TF tree has a cycle through '" + f + "'");
      }
    }
    return path;
  };
  const auto up_child = up(child), up_parent = up(parent);
  // The common ancestor A: the first frame above the child that is also above the parent.
  size_t ic = up_child.size(), ip = 0;
  for (size_t a = 0; a < up_child.size() && ic == up_child.size(); ++a) {
    const auto it = std::find(up_parent.begin(), up_parent.end(), up_child[a]);
    if (it != up_parent.end()) {
      ic = a;
      ip = static_cast<size_t>(it - up_parent.begin());
    }
  }
  const bool found = ic < up_child.size();
  if (!found) {
    throw std::invalid_argument("frames '" + parent + "' and '" + child +
                                "' are not connected in the TF tree (their roots are '" +
                                up_parent.back() + "' and '" + up_child.back() + "')");
  }
  // Edges below the common ancestor A: up_child[0..ic) and up_parent[0..ip), each keyed by its
  // child frame.
  std::vector<const Edge*> child_edges, parent_edges, dynamic;
  for (size_t k = 0; k < ic; ++k) child_edges.push_back(&edges_.at(up_child[k]));
  for (size_t k = 0; k < ip; ++k) parent_edges.push_back(&edges_.at(up_parent[k]));
  for (const auto* list : {&child_edges, &parent_edges}) {
    for (const Edge* e : *list) {
      if (!e->is_static) dynamic.push_back(e);
    }
  }
  if (dynamic.empty()) {
    throw std::invalid_argument("the chain " + parent + " -> " + child +
                                " has only static transforms: it is not a trajectory");
  }
  sod_time_ns lo = dynamic.front()->samples.front().t, hi = dynamic.front()->samples.back().t;
  for (const Edge* e : dynamic) {
    lo = std::max(lo, e->samples.front().t);
    hi = std::min(hi, e->samples.back().t);
  }
  if (lo > hi) {
    throw std::invalid_argument("the transforms of the chain " + parent + " -> " + child +
                                " do not overlap in time");
  }
  std::vector<sod_time_ns> stamps;
  for (const Edge* e : dynamic) {
    for (const auto& s : e->samples) {
      if (s.t >= lo && s.t <= hi) stamps.push_back(s.t);
    }
  }
  std::sort(stamps.begin(), stamps.end());
  stamps.erase(std::unique(stamps.begin(), stamps.end()), stamps.end());

  // T_parent_child(t) of one edge.
  auto at = [](const Edge& e, sod_time_ns t) {
    StampedPose T;
    T.t = t;
    if (e.is_static) {
      T.p = e.fixed.p;
      T.q = e.fixed.q;
      return T;
    }
    auto it = std::lower_bound(e.samples.begin(), e.samples.end(), t,
                               [](const StampedTransform& a, sod_time_ns v) { return a.t < v; });
    if (it->t == t) {
      T.p = it->p;
      T.q = it->q;
      return T;
    }
    const auto& b = *it;
    const auto& a = *(it - 1);
    const double r = static_cast<double>(t - a.t) / static_cast<double>(b.t - a.t);
    T.p = a.p + r * (b.p - a.p);
    T.q = a.q.slerp(r, b.q).normalized();
    return T;
  };
  // T_A_f for f = list's first frame: the edges from A down to f, i.e. the list reversed.
  auto fromAncestor = [&](const std::vector<const Edge*>& list, sod_time_ns t) {
    StampedPose T;
    T.t = t;
    for (auto it = list.rbegin(); it != list.rend(); ++it) T = compose(T, at(**it, t));
    return T;
  };
  std::vector<StampedPose> out;
  out.reserve(stamps.size());
  for (sod_time_ns t : stamps) {
    StampedPose T = compose(inverse(fromAncestor(parent_edges, t)), fromAncestor(child_edges, t));
    T.t = t;
    out.push_back(T);
  }
  return out;
}

std::vector<StampedPose> readBagTrajectory(const BagTrajectorySpec& spec) {
  const bool ros1 = isRos1Bag(spec.bag);
  if (!spec.tf) {
    auto poses =
        ros1 ? readPoseTrajectory(spec.bag, spec.topic) : readRos2PoseTopic(spec.bag, spec.topic);
    if (poses.empty()) throw SourceError(spec.bag + ": topic " + spec.topic + " has no messages");
    return poses;
  }
  // The TF topic must be in the bag; the static one too when named, else /tf_static if present.
  std::string static_topic = spec.static_topic;
  bool has_static = false;
  if (ros1) {
    const auto topics = listBagTopics(spec.bag);
    for (const auto& t : topics) has_static |= t.topic == "/tf_static";
  } else {
    const auto topics = ros2::listRos2Topics(spec.bag);
    ros2TopicType(topics, spec.bag, spec.topic);  // throws when absent
    if (!static_topic.empty()) ros2TopicType(topics, spec.bag, static_topic);
    for (const auto& t : topics) has_static |= t.topic == "/tf_static";
  }
  if (static_topic.empty() && has_static) static_topic = "/tf_static";
  TfTree tree;
  try {
    if (ros1) {
      for (const auto& tf : readTransforms(spec.bag, spec.topic)) tree.add(tf, false);
      if (!static_topic.empty()) {
        for (const auto& tf : readTransforms(spec.bag, static_topic)) tree.add(tf, true);
      }
    } else {
      addRos2Transforms(spec.bag, spec.topic, static_topic, tree);
    }
    return tree.chain(spec.parent, spec.child);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(spec.bag + ": " + spec.topic + ": " + e.what());
  }
}

}  // namespace superodom
