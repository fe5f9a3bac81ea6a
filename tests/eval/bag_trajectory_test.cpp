// Trajectories from bag topics: the BAG:TOPIC / BAG:/tf:PARENT.CHILD names, the TF tree's chain
// composition and interpolation, the pose message types, real bags written by ROS tooling, and
// bad input.
#include "core/eval/bag_trajectory.h"

#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <gtest/gtest.h>
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Imu.h>
#include <tf2_msgs/TFMessage.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/eval/eval_command.h"
#include "core/io/source.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {

std::string dataDir() { return std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data"; }

fs::path scratch(const std::string& name) {
  const fs::path d = fs::path(SUPERODOM_BINARY_DIR) / "test_scratch" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

StampedTransform tf(sod_time_ns t, const std::string& parent, const std::string& child,
                    const Eigen::Vector3d& p, double yaw) {
  StampedTransform s;
  s.t = t;
  s.parent = parent;
  s.child = child;
  s.p = p;
  s.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  return s;
}

Eigen::Isometry3d iso(const Eigen::Vector3d& p, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = p;
  return T;
}

Eigen::Isometry3d iso(const StampedPose& sp) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = sp.q.toRotationMatrix();
  T.translation() = sp.p;
  return T;
}

// map -> odom at 0, 1, 2 s (x = t, yaw 0.1 t), odom -> base at 0.25 s steps from 0.5 s to 2.5 s
// (y = t, yaw -0.2 t), base -> laser static (0.1, 0, 0.3), yaw pi/2.
Eigen::Isometry3d mapOdom(double t) { return iso({t, 0, 0}, 0.1 * t); }
Eigen::Isometry3d odomBase(double t) { return iso({0, t, 0}, -0.2 * t); }
Eigen::Isometry3d baseLaser() { return iso({0.1, 0, 0.3}, M_PI / 2); }
constexpr sod_time_ns kSec = 1000000000LL;

void fillTree(TfTree& tree) {
  for (int k = 0; k <= 2; ++k) {
    tree.add(tf(k * kSec, "map", "odom", {double(k), 0, 0}, 0.1 * k), false);
  }
  for (int k = 2; k <= 10; ++k) {
    const double t = 0.25 * k;
    tree.add(tf(k * kSec / 4, "odom", "base", {0, t, 0}, -0.2 * t), false);
  }
  tree.add(tf(0, "base", "laser", {0.1, 0, 0.3}, M_PI / 2), true);
}

void expectPose(const StampedPose& got, const Eigen::Isometry3d& want, double tol,
                const std::string& what) {
  EXPECT_LT((got.p - want.translation()).norm(), tol) << what;
  EXPECT_LT(Eigen::Quaterniond(want.linear()).angularDistance(got.q), tol) << what;
}

}  // namespace

TEST(BagTrajectorySpec, ParsesTopicsAndTfChains) {
  EXPECT_FALSE(parseBagTrajectorySpec("out/trajectory.tum").has_value());
  EXPECT_FALSE(parseBagTrajectorySpec("gt.csv").has_value());
  auto s = parseBagTrajectorySpec("data/run.bag:/odom");
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->bag, "data/run.bag");
  EXPECT_EQ(s->topic, "/odom");
  EXPECT_FALSE(s->tf);
  s = parseBagTrajectorySpec("ROS_example.bag:S-PTAM");  // evo's topics have no leading slash
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->topic, "S-PTAM");
  s = parseBagTrajectorySpec("a:b.bag:/tf:odom.base_footprint");  // ':' inside the path
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->bag, "a:b.bag");
  EXPECT_TRUE(s->tf);
  EXPECT_EQ(s->topic, "/tf");
  EXPECT_EQ(s->parent, "odom");
  EXPECT_EQ(s->child, "base_footprint");
  EXPECT_EQ(s->static_topic, "");
  s = parseBagTrajectorySpec(
      "r.bag:/tf:map.base_link.front:/my_static");  // frames split at first '.'
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->parent, "map");
  EXPECT_EQ(s->child, "base_link.front");
  EXPECT_EQ(s->static_topic, "/my_static");
  for (const char* bad : {"r.bag", "r.bag:", "r.bag:/tf:odom", "r.bag:/tf:.base", "r.bag:/tf:odom.",
                          "r.bag::odom.base", "r.bag:/tf:odom.base:"}) {
    EXPECT_THROW(parseBagTrajectorySpec(bad), std::invalid_argument) << bad;
  }
}

// A chain through a common ancestor, with two dynamic edges at different rates and a static one:
// poses at the union of the dynamic stamps inside the common span, each edge interpolated.
TEST(TfTree, ComposesAndInterpolatesAlongTheChain) {
  TfTree tree;
  fillTree(tree);
  EXPECT_EQ(tree.frameCount(), 4u);
  const auto traj = tree.chain("map", "laser");
  // Span [0.5 s, 2 s]: odom->base stamps 0.5, 0.75, ..., 2.0 (7) and map->odom's 1 s and 2 s
  // (both already among them).
  ASSERT_EQ(traj.size(), 7u);
  EXPECT_EQ(traj.front().t, kSec / 2);
  EXPECT_EQ(traj.back().t, 2 * kSec);
  for (const auto& sp : traj) {
    const double t = static_cast<double>(sp.t) * 1e-9;
    // map->odom between its 1 s samples: x linear, yaw by slerp, both linear in t here.
    const Eigen::Isometry3d want = mapOdom(t) * odomBase(t) * baseLaser();
    expectPose(sp, want, 1e-12, "map->laser at " + std::to_string(t));
  }
  // The other way round, and across branches: laser -> odom = (odom -> laser)^-1.
  const auto back = tree.chain("laser", "odom");
  ASSERT_EQ(back.size(), 9u);  // only odom->base is dynamic: 0.5 s ... 2.5 s
  for (const auto& sp : back) {
    const double t = static_cast<double>(sp.t) * 1e-9;
    expectPose(sp, (odomBase(t) * baseLaser()).inverse(), 1e-12, "laser->odom");
  }
}

TEST(TfTree, RefusesWhatIsNotATrajectory) {
  TfTree tree;
  fillTree(tree);
  tree.add(tf(0, "world", "gps", {0, 0, 0}, 0), false);
  auto message = [&](const std::string& p, const std::string& c) {
    try {
      tree.chain(p, c);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("map", "nowhere")
                .find("frame 'nowhere' is not in the TF tree; it has base, "
                      "gps, laser, map, odom, world"),
            std::string::npos);
  EXPECT_NE(message("map", "gps").find("not connected"), std::string::npos);
  EXPECT_EQ(tree.chain("/map", "laser").size(), 7u);  // tf2 drops a leading '/'
  tree.add(tf(3 * kSec, "/odom", "/base", {0, 3, 0}, 0), false);
  EXPECT_EQ(tree.chain("odom", "base").size(), 10u);
  EXPECT_NE(message("map", "map").find("both 'map'"), std::string::npos);
  TfTree statics;
  statics.add(tf(0, "base", "laser", {0, 0, 0}, 0), true);
  EXPECT_THROW(statics.chain("base", "laser"), std::invalid_argument);
  // A frame with two parents, and an edge that is both static and dynamic.
  EXPECT_THROW(tree.add(tf(kSec, "map", "base", {0, 0, 0}, 0), false), std::invalid_argument);
  EXPECT_THROW(tree.add(tf(kSec, "map", "odom", {0, 0, 0}, 0), true), std::invalid_argument);
  // Dynamic edges that never overlap in time.
  TfTree apart;
  apart.add(tf(0, "a", "b", {0, 0, 0}, 0), false);
  apart.add(tf(kSec, "a", "b", {0, 0, 0}, 0), false);
  apart.add(tf(3 * kSec, "b", "c", {0, 0, 0}, 0), false);
  apart.add(tf(4 * kSec, "b", "c", {0, 0, 0}, 0), false);
  EXPECT_THROW(apart.chain("a", "c"), std::invalid_argument);
}

// A stamp given twice keeps the first transform (tf2 ignores repeated data).
TEST(TfTree, RepeatedStampKeepsTheFirst) {
  TfTree tree;
  tree.add(tf(kSec, "odom", "base", {1, 0, 0}, 0), false);
  tree.add(tf(kSec, "odom", "base", {5, 0, 0}, 0), false);
  tree.add(tf(2 * kSec, "odom", "base", {2, 0, 0}, 0), false);
  const auto t = tree.chain("odom", "base");
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].p.x(), 1.0);
}

namespace {

ros::Time rosTime(sod_time_ns t) {
  ros::Time r;
  r.fromNSec(static_cast<uint64_t>(t));
  return r;
}

geometry_msgs::TransformStamped rosTf(const StampedTransform& s) {
  geometry_msgs::TransformStamped m;
  m.header.stamp = rosTime(s.t);
  m.header.frame_id = s.parent;
  m.child_frame_id = s.child;
  m.transform.translation.x = s.p.x();
  m.transform.translation.y = s.p.y();
  m.transform.translation.z = s.p.z();
  m.transform.rotation.x = s.q.x();
  m.transform.rotation.y = s.q.y();
  m.transform.rotation.z = s.q.z();
  m.transform.rotation.w = s.q.w();
  return m;
}

// The tree of fillTree as a ROS 1 bag (the map->odom and odom->base transforms in one /tf
// message when they share a stamp), plus PoseWithCovarianceStamped, Odometry and Imu topics.
std::string writeTestBag(const fs::path& dir, bool zero_quaternion = false) {
  const std::string path = (dir / "test.bag").string();
  rosbag::Bag bag(path, rosbag::bagmode::Write);
  for (int k = 0; k <= 10; ++k) {
    const sod_time_ns t = k * kSec / 4;
    tf2_msgs::TFMessage msg;
    if (k % 4 == 0)
      msg.transforms.push_back(rosTf(tf(t, "map", "odom", {0.25 * k, 0, 0}, 0.025 * k)));
    if (k >= 2) {
      const double s = 0.25 * k;
      msg.transforms.push_back(rosTf(tf(t, "odom", "base", {0, s, 0}, -0.2 * s)));
    }
    if (!msg.transforms.empty()) bag.write("/tf", rosTime(t + 1000), msg);
  }
  tf2_msgs::TFMessage st;
  st.transforms.push_back(rosTf(tf(1, "base", "laser", {0.1, 0, 0.3}, M_PI / 2)));
  bag.write("/tf_static", rosTime(1000), st);
  for (int k = 1; k <= 5; ++k) {
    geometry_msgs::PoseWithCovarianceStamped pc;
    pc.header.stamp = rosTime(k * kSec);
    pc.header.frame_id = "map";
    pc.pose.pose.position.x = k;
    pc.pose.pose.orientation.w = (zero_quaternion && k == 3) ? 0.0 : 2.0;  // normalised on reading
    bag.write("/amcl_pose", rosTime(k * kSec), pc);
    nav_msgs::Odometry od;
    od.header.stamp = rosTime(k * kSec + 5);
    od.header.frame_id = "odom";
    od.child_frame_id = "base";
    od.pose.pose.position.y = -k;
    od.pose.pose.orientation.z = std::sin(0.05 * k);
    od.pose.pose.orientation.w = std::cos(0.05 * k);
    bag.write("/odom", rosTime(k * kSec), od);
    sensor_msgs::Imu imu;
    imu.header.stamp = rosTime(k * kSec);
    bag.write("/imu", rosTime(k * kSec), imu);
  }
  bag.close();
  return path;
}

std::string errorOf(const std::string& spec) {
  try {
    readBagTrajectory(*parseBagTrajectorySpec(spec));
  } catch (const std::exception& e) {
    return e.what();
  }
  return "no error";
}

}  // namespace

TEST(BagTrajectory, Ros1PoseTopicsAndTfChains) {
  const auto dir = scratch("bag_trajectory_ros1");
  const std::string bag = writeTestBag(dir);
  const auto chain = readBagTrajectory(*parseBagTrajectorySpec(bag + ":/tf:map.laser"));
  ASSERT_EQ(chain.size(), 7u);
  for (const auto& sp : chain) {
    const double t = static_cast<double>(sp.t) * 1e-9;
    expectPose(sp, mapOdom(t) * odomBase(t) * baseLaser(), 1e-9, "bag map->laser");
  }
  const auto amcl = readBagTrajectory(*parseBagTrajectorySpec(bag + ":/amcl_pose"));
  ASSERT_EQ(amcl.size(), 5u);
  EXPECT_EQ(amcl[2].t, 3 * kSec);
  EXPECT_EQ(amcl[2].p.x(), 3.0);
  EXPECT_EQ(amcl[2].q.w(), 1.0);
  const auto odom = readBagTrajectory(*parseBagTrajectorySpec(bag + ":/odom"));
  ASSERT_EQ(odom.size(), 5u);
  EXPECT_EQ(odom[4].t, 5 * kSec + 5);
  EXPECT_EQ(odom[4].p.y(), -5.0);
  EXPECT_NEAR(iso(odom[4]).linear().eulerAngles(0, 1, 2).z(), 0.5, 1e-12);

  // Bad input: one message each, naming the bag and what is wrong.
  EXPECT_NE(errorOf(bag + ":/imu").find("topic /imu has type sensor_msgs/Imu; a trajectory needs"),
            std::string::npos)
      << errorOf(bag + ":/imu");
  EXPECT_NE(errorOf(bag + ":/nope").find(bag + ": topic /nope is not in the bag; it has:"),
            std::string::npos)
      << errorOf(bag + ":/nope");
  EXPECT_NE(errorOf(bag + ":/odom:odom.base").find("has type nav_msgs/Odometry, expected tf2_msgs"),
            std::string::npos)
      << errorOf(bag + ":/odom:odom.base");
  EXPECT_NE(errorOf(bag + ":/tf:map.gps").find("frame 'gps' is not in the TF tree"),
            std::string::npos);
  EXPECT_NE(errorOf(bag + ":/tf:base.laser").find("only static transforms"), std::string::npos);
  EXPECT_NE(errorOf((dir / "missing.bag").string() + ":/odom").find("missing.bag"),
            std::string::npos);
  const auto dir2 = scratch("bag_trajectory_ros1_bad");
  const std::string bad = writeTestBag(dir2, true);
  EXPECT_NE(errorOf(bad + ":/amcl_pose")
                .find("message 2 on /amcl_pose is not a usable pose: orientation quaternion of "
                      "norm 0.000000"),
            std::string::npos)
      << errorOf(bad + ":/amcl_pose");
}

// Real bags written by ROS tooling (../shared/data/ros_bags_evo, README): the counts, stamps and
// poses that python3-rosbag reads from them.
TEST(BagTrajectory, RealRos1Bags) {
  const std::string evo = dataDir() + "/ros_bags_evo";
  const auto tf =
      readBagTrajectory(*parseBagTrajectorySpec(evo + "/tf_example.bag:/tf:odom.base_footprint"));
  ASSERT_EQ(tf.size(), 517u);
  EXPECT_EQ(tf.front().t, 1714741164177519307LL);
  EXPECT_EQ(tf.back().t, 1714741215784817334LL);
  EXPECT_EQ(tf.back().p.x(), 0.4409785886185202);
  EXPECT_EQ(tf.back().p.y(), -0.1300152062732442);
  EXPECT_NEAR(tf.back().q.z(), -0.026197894229220066, 1e-16);
  EXPECT_NEAR(tf.back().q.w(), 0.9996567762677121, 1e-16);
  // base_footprint -> base_link on /tf_static is the identity: odom -> base_link is the same.
  const auto link =
      readBagTrajectory(*parseBagTrajectorySpec(evo + "/tf_example.bag:/tf:odom.base_link"));
  ASSERT_EQ(link.size(), tf.size());
  for (size_t i = 0; i < tf.size(); ++i) {
    EXPECT_EQ(link[i].t, tf[i].t);
    EXPECT_LT((link[i].p - tf[i].p).norm(), 1e-15);
  }
  const auto sptam = readBagTrajectory(*parseBagTrajectorySpec(evo + "/ROS_example.bag:S-PTAM"));
  ASSERT_EQ(sptam.size(), 5439u);
  EXPECT_EQ(sptam.front().t, 1502792579887224912LL);
  EXPECT_EQ(sptam.back().t, 1502793310833494186LL);
  EXPECT_EQ(sptam.back().p.x(), -10.953236131345054);
  EXPECT_EQ(sptam.back().p.z(), -24.738699927961928);
  EXPECT_NEAR(sptam.back().q.y(), 0.349293539176307, 1e-15);
  const std::string husky = dataDir() + "/robot_localization_husky_test1/test1.bag";
  const auto wheel =
      readBagTrajectory(*parseBagTrajectorySpec(husky + ":/husky_velocity_controller/odom"));
  ASSERT_EQ(wheel.size(), 3952u);
  EXPECT_EQ(wheel.front().t, 1432235498027976030LL);
  EXPECT_EQ(wheel.front().p.x(), 8.251562792367952);
  EXPECT_EQ(wheel.back().t, 1432235893331706030LL);
  EXPECT_EQ(wheel.back().p.y(), -19.673141872814707);
}

// `superodom eval` with bag topics on both sides: evo's own smoke test pair
// (`evo_ape bag ROS_example.bag groundtruth S-PTAM`), and a TF chain against itself.
TEST(BagTrajectory, EvalAcceptsBagTopics) {
  const std::string evo = dataDir() + "/ros_bags_evo";
  EvalOptions o;
  o.gt = evo + "/ROS_example.bag:groundtruth";
  o.est = evo + "/ROS_example.bag:S-PTAM";
  o.json = true;
  std::ostringstream out, err;
  ASSERT_EQ(runEval(o, out, err), 0) << err.str();
  const auto j = nlohmann::json::parse(out.str());
  EXPECT_EQ(j["poses_est"].get<int>(), 5439);
  EXPECT_EQ(j["poses_gt"].get<int>(), 12765);
  EXPECT_GT(j["matched"].get<int>(), 1500);
  EXPECT_GT(j["rpe"]["pairs"].get<int>(), 100);
  o.gt = o.est = evo + "/tf_example.bag:/tf:odom.base_footprint";
  std::ostringstream out2;
  ASSERT_EQ(runEval(o, out2, err), 0) << err.str();
  const auto j2 = nlohmann::json::parse(out2.str());
  EXPECT_EQ(j2["matched"].get<int>(), 517);
  EXPECT_LT(j2["ate"]["translation_m"]["max"].get<double>(), 1e-12);
  o.est = evo + "/tf_example.bag:/tf:odom.nowhere";
  std::ostringstream out3, err3;
  EXPECT_EQ(runEval(o, out3, err3), 1);
  EXPECT_NE(err3.str().find("eval: " + evo +
                            "/tf_example.bag: /tf: frame 'nowhere' is not in the TF tree"),
            std::string::npos)
      << err3.str();
}

TEST(BagTrajectorySpec, RecognisesRos2Bags) {
  auto s = parseBagTrajectorySpec("run.mcap:/odom");
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->bag, "run.mcap");
  EXPECT_EQ(s->topic, "/odom");
  s = parseBagTrajectorySpec("run_0.db3:/tf:map.base_link");
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->bag, "run_0.db3");
  EXPECT_TRUE(s->tf);
  // A rosbag2 directory is recognised by its metadata.yaml.
  const std::string dir = dataDir() + "/ros_bags_evo/tf_example";
  s = parseBagTrajectorySpec(dir + ":/tf:odom.base_footprint");
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->bag, dir);
  EXPECT_FALSE(parseBagTrajectorySpec(dataDir() + "/ros_bags_evo:/odom").has_value());
}

// The must-show of the ROS 2 bag reader for evaluation: the same recording as a ROS 1 bag
// (tf_example.bag) and as a ROS 2 sqlite3 bag (tf_example/, and its .db3 alone) gives the same
// odom -> base_footprint trajectory to the last bit.
TEST(BagTrajectory, TfChainIsIdenticalFromTheRos1AndTheRos2Bag) {
  const std::string evo = dataDir() + "/ros_bags_evo";
  const auto ros1 =
      readBagTrajectory(*parseBagTrajectorySpec(evo + "/tf_example.bag:/tf:odom.base_footprint"));
  for (const std::string& ros2 : {evo + "/tf_example", evo + "/tf_example/tf_example.db3"}) {
    const auto t2 = readBagTrajectory(*parseBagTrajectorySpec(ros2 + ":/tf:odom.base_footprint"));
    ASSERT_EQ(t2.size(), ros1.size()) << ros2;
    ASSERT_EQ(t2.size(), 517u);
    for (size_t i = 0; i < t2.size(); ++i) {
      ASSERT_EQ(t2[i].t, ros1[i].t) << i;
      ASSERT_EQ(t2[i].p, ros1[i].p) << i;
      ASSERT_EQ(t2[i].q.coeffs(), ros1[i].q.coeffs()) << i;
    }
    // Through /tf_static (base_footprint -> base_link) as well.
    const auto l1 =
        readBagTrajectory(*parseBagTrajectorySpec(evo + "/tf_example.bag:/tf:odom.base_link"));
    const auto l2 = readBagTrajectory(*parseBagTrajectorySpec(ros2 + ":/tf:odom.base_link"));
    ASSERT_EQ(l1.size(), l2.size());
    for (size_t i = 0; i < l1.size(); ++i) ASSERT_EQ(l1[i].p, l2[i].p) << i;
  }
}

// nav2_turtlebot.mcap (MCAP, zstd chunk, README): /odom's 2639 nav_msgs/msg/Odometry messages are
// a trajectory for `superodom eval`; /tf's odom -> base_footprint carries the same poses.
TEST(BagTrajectory, Nav2TurtlebotMcapOdomIsATrajectoryForEval) {
  const std::string mcap = dataDir() + "/ros_bags_evo/nav2_turtlebot.mcap";
  const auto odom = readBagTrajectory(*parseBagTrajectorySpec(mcap + ":/odom"));
  ASSERT_EQ(odom.size(), 2639u);
  // header.stamp is the simulation's clock (928.8 s ...), the log times wall-clock time (README).
  EXPECT_EQ(odom.front().t, 928800000000LL);
  EXPECT_EQ(odom.back().t, 1025496000000LL);
  for (size_t i = 1; i < odom.size(); ++i) ASSERT_GT(odom[i].t, odom[i - 1].t) << i;
  const auto amcl = readBagTrajectory(*parseBagTrajectorySpec(mcap + ":/amcl_pose"));
  EXPECT_EQ(amcl.size(), 135u);
  EvalOptions o;
  o.gt = mcap + ":/odom";
  o.est = mcap + ":/tf:odom.base_footprint";
  o.json = true;
  std::ostringstream out, err;
  ASSERT_EQ(runEval(o, out, err), 0) << err.str();
  const auto j = nlohmann::json::parse(out.str());
  EXPECT_EQ(j["poses_gt"].get<int>(), 2639);
  EXPECT_EQ(j["poses_est"].get<int>(), 2639);
  EXPECT_EQ(j["matched"].get<int>(), 2639);
  EXPECT_LT(j["ate"]["translation_m"]["max"].get<double>(), 1e-9);
  EXPECT_GT(j["path_length_gt_m"].get<double>(), 30.0);
  // evo's smoke test pair on this bag: odom -> base_link against map -> base_link.
  o.gt = mcap + ":/tf:map.base_link";
  o.est = mcap + ":/tf:odom.base_link";
  std::ostringstream out2;
  ASSERT_EQ(runEval(o, out2, err), 0) << err.str();
  EXPECT_GT(nlohmann::json::parse(out2.str())["matched"].get<int>(), 2500);
  // Bad input names the bag and the problem.
  EXPECT_NE(errorOf(mcap + ":/tf")
                .find("topic /tf has type tf2_msgs/msg/TFMessage; a trajectory "
                      "needs geometry_msgs/msg/PoseStamped"),
            std::string::npos)
      << errorOf(mcap + ":/tf");
  EXPECT_NE(errorOf(mcap + ":/nope").find(mcap + ": topic /nope is not in the bag; it has: "),
            std::string::npos)
      << errorOf(mcap + ":/nope");
  EXPECT_NE(errorOf(mcap + ":/odom:odom.base_link").find("not tf2_msgs/msg/TFMessage"),
            std::string::npos)
      << errorOf(mcap + ":/odom:odom.base_link");
  EXPECT_NE(errorOf(dataDir() + "/ros_bags_evo/missing.mcap:/odom").find("missing.mcap"),
            std::string::npos);
}
