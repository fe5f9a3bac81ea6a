// Trajectories read from bags for `superodom eval`, named the way evo's `evo_ape bag` / `bag2`
// name them:
//   BAG:TOPIC                         a geometry_msgs/PoseStamped, PoseWithCovarianceStamped or
//                                     nav_msgs/Odometry topic (header.stamp, pose)
//   BAG:TF_TOPIC:PARENT.CHILD[:STATIC] the transform T_PARENT_CHILD composed along the TF tree of
//                                     TF_TOPIC (e.g. /tf) and STATIC (default /tf_static, used
//                                     when the bag has it)
// BAG is a ROS 1 bag (.bag) or a ROS 2 bag: an .mcap or .db3 file, or a rosbag2 directory with
// metadata.yaml (ROS 2 type names: geometry_msgs/msg/PoseStamped, ..., tf2_msgs/msg/TFMessage).
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/io/trajectory_io.h"

namespace superodom {

struct BagTrajectorySpec {
  std::string bag;
  std::string topic;          // the pose topic, or the TF topic
  bool tf = false;            // a TF chain: parent -> child on `topic` (+ static_topic)
  std::string parent, child;  // frame ids
  std::string static_topic;   // "" = "/tf_static" when the bag has it
};

// Recognises a bag trajectory: the text before one of its ':' is a path ending in .bag, .mcap or
// .db3, or an existing rosbag2 directory (with metadata.yaml); the rest is TOPIC, or
// TF_TOPIC:PARENT.CHILD[:STATIC] (the frames split at the first '.'). nullopt for anything else (a
// trajectory file). Throws std::invalid_argument for a bag path followed by a malformed rest (empty
// topic, missing parent or child frame).
std::optional<BagTrajectorySpec> parseBagTrajectorySpec(const std::string& text);

// The trajectory of `spec`. Throws (SourceError, std::invalid_argument) with a message naming
// the bag and what is wrong: missing topic, a type that is not a pose, frames not connected in
// the TF tree, a chain with no transform in time.
std::vector<StampedPose> readBagTrajectory(const BagTrajectorySpec& spec);

// A TF tree built from transforms (T_parent_child), the same way for ROS 1 and ROS 2 bags.
// Dynamic transforms are kept per edge, sorted by stamp (a repeated stamp keeps the first,
// as tf2 does); a static transform holds at every time (the last one given wins). A leading '/'
// of a frame id is dropped, as tf2 does.
class TfTree {
 public:
  // Throws std::invalid_argument when a frame gets a second parent.
  void add(const StampedTransform& tf, bool is_static);
  // T_parent_child at the stamps of the messages of the chain's dynamic edges (all of them,
  // merged), restricted to the span in which every dynamic edge has data; between two messages
  // of an edge its translation is interpolated linearly and its rotation by slerp (tf2's
  // interpolation). Throws std::invalid_argument for unknown or unconnected frames, an all-static
  // chain, or dynamic edges whose spans do not overlap.
  std::vector<StampedPose> chain(const std::string& parent, const std::string& child) const;
  size_t frameCount() const;

 private:
  struct Edge {
    std::string parent;
    bool is_static = false;
    StampedTransform fixed;                 // static
    std::vector<StampedTransform> samples;  // dynamic, sorted by t
  };
  std::map<std::string, Edge> edges_;  // by child frame
};

}  // namespace superodom
